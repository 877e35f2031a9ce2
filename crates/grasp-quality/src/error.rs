//! The one error type of the grasp-quality crate.

use std::path::PathBuf;

/// Errors from contacts, quality metrics, labels, datasets and the classifier.
#[derive(Debug, thiserror::Error)]
pub enum QualityError {
    /// An input value is out of its valid range; `field` names it.
    #[error("{field}: expected {expected}, found {found}")]
    InvalidParameter {
        /// Name of the field or argument.
        field: &'static str,
        /// The valid range, in words.
        expected: &'static str,
        /// The value given.
        found: String,
    },
    /// A mesh or cloud cannot be worked on (empty, non-finite, no volume ...).
    #[error("{what}: {message}")]
    InvalidInput {
        /// Which input.
        what: String,
        /// What is wrong with it.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A dataset file exists but does not hold what this crate wrote.
    #[error("{}: line {line}: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Line (1-based) where the problem is.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A run would resume over files written with other settings; `parameter` names the
    /// field (a dotted path, `config.seed`), the values are JSON.
    #[error(
        "{}: written with {parameter} = {recorded}, but this run has {requested}; \
         remove the old files to start afresh, or choose another output directory",
        path.display()
    )]
    ResumeMismatch {
        /// The file holding the recorded settings.
        path: PathBuf,
        /// The differing field, as a dotted path.
        parameter: String,
        /// Its value in the existing files, as JSON.
        recorded: String,
        /// Its value in this run, as JSON.
        requested: String,
    },
    /// The convex hull of a wrench set could not be built consistently even
    /// after re-joggling (numerically hopeless input).
    #[error("convex hull of {points} wrenches in {dim}-D failed: {message}")]
    Hull {
        /// Number of wrenches.
        points: usize,
        /// Dimension of the wrench space.
        dim: usize,
        /// The hull builder's message.
        message: String,
    },
    /// A step of a longer job failed; `step` says which ("scoring grasps on the mesh").
    #[error("{step}: {source}")]
    Step {
        /// The step, in words.
        step: &'static str,
        #[source]
        /// Why it failed.
        source: Box<QualityError>,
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

impl QualityError {
    /// `source`, as the failure of `step`.
    pub(crate) fn step(step: &'static str, source: impl Into<QualityError>) -> QualityError {
        QualityError::Step {
            step,
            source: Box::new(source.into()),
        }
    }
}

/// Result alias for the grasp-quality crate.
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
