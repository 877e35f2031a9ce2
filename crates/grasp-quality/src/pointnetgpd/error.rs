//! The error type of the PointNetGPD classifier: bad input names the sample, buffer, field or
//! file at fault and what was expected.

use std::path::PathBuf;

use thiserror::Error;

/// Errors from cropping, resampling, building, training, running and saving the classifier.
#[derive(Debug, Error)]
pub enum PointNetGpdError {
    /// A layer call failed (a shape mismatch inside the network, an invalid setting).
    #[error(transparent)]
    Nn(#[from] nn::NnError),
    /// An input cannot be used (an empty cloud, a non-finite coordinate, a class out of range).
    #[error("{what}: {message}")]
    InvalidInput {
        /// The argument or sample, e.g. `sample 17`.
        what: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A configuration field is out of range.
    #[error("invalid configuration `{field}`: {message}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// What was expected.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint is malformed, truncated, or of another configuration or format version.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the tensor or header key.
        message: String,
    },
    /// A checkpoint to resume from was trained with other settings or samples; `parameter`
    /// names the field (a dotted path), the values are JSON.
    #[error(
        "checkpoint {}: was written with {parameter} = {recorded}, but this run has \
         {requested}; remove it to start afresh, or choose another output directory",
        path.display()
    )]
    ResumeMismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The differing field, as a dotted path.
        parameter: String,
        /// Its value in the checkpoint, as JSON.
        recorded: String,
        /// Its value in this run, as JSON.
        requested: String,
    },
    /// Writing a file atomically failed.
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// `backward` was called without a training-mode forward pass before it.
    #[error("PointNetGpd::backward called before a forward pass")]
    NoForward,
}

/// The module's result type.
pub type Result<T> = std::result::Result<T, PointNetGpdError>;

pub(crate) fn invalid_input(
    what: impl Into<String>,
    message: impl Into<String>,
) -> PointNetGpdError {
    PointNetGpdError::InvalidInput {
        what: what.into(),
        message: message.into(),
    }
}

pub(crate) fn invalid_config(field: &'static str, message: impl Into<String>) -> PointNetGpdError {
    PointNetGpdError::InvalidConfig {
        field,
        message: message.into(),
    }
}
