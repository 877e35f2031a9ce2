//! The one error type of the grasp-sim crate. Every variant about a file
//! names it, and every variant about a URDF names the element (`link
//! \`finger\``, `joint \`j1\``, `link \`palm\` collision 0`).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A URDF that is not well-formed URDF XML (urdf-rs's message).
    #[error("{}: not a readable URDF: {message}", path.display())]
    UrdfParse { path: PathBuf, message: String },
    /// A xacro file: urdf-rs reads those as empty robots, and expanding
    /// xacro needs ROS, so they are refused.
    #[error(
        "{}: xacro files are not read (expand it first, e.g. `xacro {} > robot.urdf`)",
        path.display(),
        path.display()
    )]
    Xacro { path: PathBuf },
    /// A URDF element is inconsistent or unusable (a joint naming a missing
    /// link, a second root, an unknown package, a bad limit ...).
    #[error("{}: {element}: {message}", path.display())]
    Urdf {
        path: PathBuf,
        element: String,
        message: String,
    },
    /// A mesh a URDF link refers to is missing, unreadable or empty.
    #[error("{}: {element}: mesh {}: {message}", urdf.display(), mesh.display())]
    Mesh {
        urdf: PathBuf,
        element: String,
        mesh: PathBuf,
        message: String,
    },
    /// An object mesh that cannot be simulated (empty, flat, non-finite).
    #[error("object mesh: {0}")]
    InvalidObject(String),
    /// A configuration value or grasp out of its range.
    #[error("{field}: {message}")]
    InvalidInput {
        field: &'static str,
        message: String,
    },
    /// Writing a recording failed (the MCAP writer's or the encoder's message).
    #[error("{}: writing the MCAP recording: {message}", path.display())]
    Recording { path: PathBuf, message: String },
    /// An error of the cloud crate (mesh I/O).
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
}

impl SimError {
    pub(crate) fn invalid(field: &'static str, message: impl Into<String>) -> SimError {
        SimError::InvalidInput {
            field,
            message: message.into(),
        }
    }
}

impl SimError {
    pub(crate) fn recording(path: &std::path::Path, error: mcap::McapError) -> SimError {
        // mcap's own text for an I/O error ("I/O error from writing, or reading a compression
        // stream") hides the cause, e.g. a full disk.
        let message = match error {
            mcap::McapError::Io(e) => format!("writing the recording failed: {e}"),
            e => e.to_string(),
        };
        SimError::Recording {
            path: path.to_path_buf(),
            message,
        }
    }
}

pub type Result<T> = std::result::Result<T, SimError>;
