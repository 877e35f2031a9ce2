//! The one error type of the grasp-sim crate. Every variant about a file
//! names it, and every variant about a URDF names the element (`link
//! \`finger\``, `joint \`j1\``, `link \`palm\` collision 0`).

use std::path::PathBuf;

/// Errors from loading grippers and objects, running trials and recording them.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A URDF that is not well-formed URDF XML (urdf-rs's message).
    #[error("{}: not a readable URDF: {message}", path.display())]
    UrdfParse {
        /// The URDF file.
        path: PathBuf,
        /// urdf-rs's message.
        message: String,
    },
    /// A xacro file: urdf-rs reads those as empty robots, and expanding
    /// xacro needs ROS, so they are refused.
    #[error(
        "{}: xacro files are not read (expand it first, e.g. `xacro {} > robot.urdf`)",
        path.display(),
        path.display()
    )]
    Xacro {
        /// The xacro file.
        path: PathBuf,
    },
    /// A URDF element is inconsistent or unusable (a joint naming a missing
    /// link, a second root, an unknown package, a bad limit ...).
    #[error("{}: {element}: {message}", path.display())]
    Urdf {
        /// The URDF file.
        path: PathBuf,
        /// The element, e.g. ``joint `j1` ``.
        element: String,
        /// What is wrong with it.
        message: String,
    },
    /// A mesh a URDF link refers to is missing, unreadable or empty.
    #[error("{}: {element}: mesh {}: {message}", urdf.display(), mesh.display())]
    Mesh {
        /// The URDF file.
        urdf: PathBuf,
        /// The element referring to the mesh, e.g. ``link `palm` collision 0``.
        element: String,
        /// The mesh file, as resolved.
        mesh: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An object mesh that cannot be simulated (empty, flat, non-finite).
    #[error("object mesh: {0}")]
    InvalidObject(String),
    /// A configuration value or grasp out of its range.
    #[error("{field}: {message}")]
    InvalidInput {
        /// Name of the field or argument.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// Writing a recording failed (the MCAP writer's or the encoder's message).
    #[error("{}: writing the MCAP recording: {message}", path.display())]
    Recording {
        /// The MCAP file being written.
        path: PathBuf,
        /// The writer's or encoder's message.
        message: String,
    },
    /// Trial `index` of a batch failed.
    #[error("trial {index}: {source}")]
    Trial {
        /// The trial's index in the batch (its grasp's).
        index: usize,
        #[source]
        /// Why it failed.
        source: Box<SimError>,
    },
    /// The antipodal sampler refused to plan grasps on the object.
    #[error("sampling antipodal grasps: {0}")]
    Sampling(#[source] grasp_proposal::GraspError),
    /// Grasps could not be turned into ROS 2 messages (`grasp_proposal::ros2`).
    #[error("grasp message: {0}")]
    GraspMessage(#[source] grasp_proposal::GraspError),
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

/// Result alias for the grasp-sim crate.
pub type Result<T> = std::result::Result<T, SimError>;
