//! The one error type of the grasp-quality crate.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum QualityError {
    /// An input value is out of its valid range; `field` names it.
    #[error("{field}: expected {expected}, found {found}")]
    InvalidParameter {
        field: &'static str,
        expected: &'static str,
        found: String,
    },
    /// A mesh or cloud cannot be worked on (empty, non-finite, no volume ...).
    #[error("{what}: {message}")]
    InvalidInput { what: String, message: String },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A dataset file exists but does not hold what this crate wrote.
    #[error("{}: line {line}: {message}", path.display())]
    Corrupt {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A run would resume over files written with other settings; `parameter` names the
    /// field (and its flag), the values are JSON.
    #[error(
        "{}: written with {parameter} = {recorded}, but this run has {requested}; \
         rerun with --force to start afresh, or choose another --out",
        path.display()
    )]
    ResumeMismatch {
        path: PathBuf,
        parameter: String,
        recorded: String,
        requested: String,
    },
    /// The convex hull of a wrench set could not be built consistently even
    /// after re-joggling (numerically hopeless input).
    #[error("convex hull of {points} wrenches in {dim}-D failed: {message}")]
    Hull {
        points: usize,
        dim: usize,
        message: String,
    },
    /// An error from the cloud crate (sampling, I/O, parry conversion).
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// An error from the grasp-proposal crate (hand geometry).
    #[error(transparent)]
    Grasp(#[from] grasp_proposal::GraspError),
    /// An error from the PointNetGPD classifier (crop, resampling, checkpoints).
    #[error(transparent)]
    PointNetGpd(#[from] crate::pointnetgpd::PointNetGpdError),
}

pub type Result<T> = std::result::Result<T, QualityError>;

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(QualityError::InvalidParameter {
            field,
            expected: "a finite value > 0",
            found: value.to_string(),
        })
    }
}
