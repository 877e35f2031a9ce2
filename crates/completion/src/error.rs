//! The crate's error type: shape and configuration mistakes name the buffer or setting at fault
//! and what was expected; errors of the layer engine, metrics and geometry crates pass through.

use thiserror::Error;

/// Errors from building, running and training the completion networks.
#[derive(Debug, Error)]
pub enum CompletionError {
    /// A layer call failed (a buffer/shape mismatch inside the network, an invalid setting).
    #[error(transparent)]
    Nn(#[from] nn::NnError),
    /// A loss could not be evaluated (empty or non-finite clouds, unequal sizes for EMD).
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// A geometry step failed (normalisation, sampling, rendering).
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// A caller's buffer does not match the shape given with it.
    #[error("{what}: {got} values, expected {expected} for {shape}")]
    Shape {
        /// The argument, e.g. `input`.
        what: &'static str,
        /// Values the shape implies.
        expected: usize,
        /// Values given.
        got: usize,
        /// The shape in words, e.g. `[batch=2, points=32, 3]`.
        shape: String,
    },
    /// A configuration field is out of range.
    #[error("invalid configuration `{field}`: {message}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// What was expected.
        message: String,
    },
    /// A checkpoint file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint file is malformed or does not fit the model.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, naming the tensor.
        message: String,
    },
    /// `backward` was called without a matching `forward` before it.
    #[error("{what}: backward called before a forward pass")]
    NoForward {
        /// The module whose backward was called.
        what: &'static str,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, CompletionError>;

pub(crate) fn check_shape(
    what: &'static str,
    got: usize,
    expected: usize,
    shape: impl FnOnce() -> String,
) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(CompletionError::Shape {
            what,
            expected,
            got,
            shape: shape(),
        })
    }
}

pub(crate) fn invalid(field: &'static str, message: impl Into<String>) -> CompletionError {
    CompletionError::InvalidConfig {
        field,
        message: message.into(),
    }
}
