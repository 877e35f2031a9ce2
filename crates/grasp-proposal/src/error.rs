//! The one error type of the grasp-proposal crate.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum GraspError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A hand-geometry file is not the JSON object expected, or lacks a field.
    #[error("{}: {message}", path.display())]
    HandFile { path: PathBuf, message: String },
    /// A grasps JSON file is malformed; the message names the element.
    #[error("{}: {message}", path.display())]
    GraspsFile { path: PathBuf, message: String },
    /// A hand-geometry value is out of its valid range.
    #[error("hand geometry field `{field}`: expected {expected}, found {found}")]
    InvalidHand {
        field: &'static str,
        expected: &'static str,
        found: String,
    },
    /// A proposer's configuration value is out of its valid range.
    #[error("{config} field `{field}`: expected {expected}, found {found}")]
    InvalidConfig {
        config: &'static str,
        field: &'static str,
        expected: &'static str,
        found: String,
    },
    /// An input cloud or mesh cannot be worked on (empty, non-finite, ...).
    #[error("{what}: {message}")]
    InvalidInput { what: &'static str, message: String },
    /// An error from the cloud crate (normals, kd-tree, I/O).
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
}

pub type Result<T> = std::result::Result<T, GraspError>;
