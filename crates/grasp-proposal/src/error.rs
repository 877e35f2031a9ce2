//! The one error type of the grasp-proposal crate.

use std::path::PathBuf;

/// Errors from grasp proposal, hand geometry and grasp files.
#[derive(Debug, thiserror::Error)]
pub enum GraspError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A hand-geometry file is not the JSON object expected, or lacks a field.
    #[error("{}: {message}", path.display())]
    HandFile {
        /// The hand-geometry file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A grasps JSON file is malformed; the message names the element.
    #[error("{}: {message}", path.display())]
    GraspsFile {
        /// The grasps file.
        path: PathBuf,
        /// What is wrong, naming the element.
        message: String,
    },
    /// A hand-geometry value is out of its valid range.
    #[error("hand geometry field `{field}`: expected {expected}, found {found}")]
    InvalidHand {
        /// Name of the hand-geometry field.
        field: &'static str,
        /// The valid range, in words.
        expected: &'static str,
        /// The value given.
        found: String,
    },
    /// A proposer's configuration value is out of its valid range.
    #[error("{config} field `{field}`: expected {expected}, found {found}")]
    InvalidConfig {
        /// Name of the configuration type.
        config: &'static str,
        /// Name of the field.
        field: &'static str,
        /// The valid range, in words.
        expected: &'static str,
        /// The value given.
        found: String,
    },
    /// An input cloud or mesh cannot be worked on (empty, non-finite, ...).
    #[error("{what}: {message}")]
    InvalidInput {
        /// Which input (argument name).
        what: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// An error from the cloud crate (normals, kd-tree, I/O).
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
}

/// Result alias for the grasp-proposal crate.
pub type Result<T> = std::result::Result<T, GraspError>;
