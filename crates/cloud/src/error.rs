//! The one error type of the cloud crate.
//!
//! Every variant that concerns a file carries its path, and parse errors carry the
//! line (text formats) or byte offset (binary formats) where reading stopped, so a
//! user can open the file and look.

use std::path::PathBuf;

/// Where in a file a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line number in a text file or text header.
    Line(usize),
    /// 0-based byte offset in a binary file or binary body.
    Byte(u64),
    /// Index of the element (vertex, point, face) being read.
    Element(usize),
    /// Nowhere more specific than the whole file.
    File,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Byte(b) => write!(f, "byte {b}"),
            Location::Element(i) => write!(f, "element {i}"),
            Location::File => write!(f, "file"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
/// Errors from cloud and mesh I/O, geometry and procedural objects.
pub enum CloudError {
    /// The file could not be opened, read, written or renamed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The file was read but its contents do not follow the format.
    #[error("{}: {location}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where reading stopped.
        location: Location,
        /// What was expected or found there.
        message: String,
    },
    /// The file is well formed but uses a feature this crate does not read
    /// (e.g. a PCD with no x/y/z fields, a big-endian NPY of complex numbers).
    #[error("{}: unsupported: {message}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The unsupported feature.
        message: String,
    },
    /// The file extension names no format this crate knows.
    #[error("{}: unknown extension; expected one of {expected}", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// The extensions that are known.
        expected: &'static str,
    },
    /// A per-point attribute does not have one entry per point.
    #[error("{attribute} has {found} entries but the cloud has {expected} points")]
    AttributeLength {
        /// Name of the attribute (normals, colours, ...).
        attribute: &'static str,
        /// Number of points in the cloud.
        expected: usize,
        /// Number of entries of the attribute.
        found: usize,
    },
    /// A coordinate (or normal, or colour) is NaN or infinite.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// What is not finite (point, normal, colour, ...).
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// A value from a file is outside the range the caller needs, e.g. a cloud
    /// too large or too small to be in metres ([`crate::check_metric_extent`]).
    /// `value` is the offending number (NaN for a non-finite coordinate).
    #[error("{}: {what}; expected {expected}", path.display())]
    OutOfRange {
        /// The file.
        path: PathBuf,
        /// What is out of range, in words.
        what: String,
        /// The offending number (NaN for a non-finite coordinate).
        value: f64,
        /// The range needed, in words.
        expected: String,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "triangle {triangle} refers to vertex {vertex} but the mesh has {vertex_count} vertices"
    )]
    BadTriangle {
        /// Index of the triangle.
        triangle: usize,
        /// The vertex index it holds.
        vertex: u32,
        /// Number of vertices of the mesh.
        vertex_count: usize,
    },
    /// An operation that needs points (or triangles) got none.
    #[error("{operation} needs a non-empty input")]
    Empty {
        /// The operation that was called.
        operation: &'static str,
    },
    /// A parameter is out of its documented range.
    #[error("invalid {name}: {message}")]
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// An MCAP file has no channel of the requested schema (`sensor_msgs/msg/PointCloud2`,
    /// `geometry_msgs/msg/PoseArray`, ...) with the requested topic. `available` describes
    /// every topic of the file (`/name (type, N messages)`).
    #[error(
        "{}: no {schema} topic `{topic}`; topics in the file: {}",
        path.display(),
        if available.is_empty() { "none".to_owned() } else { available.join(", ") }
    )]
    TopicNotFound {
        /// The MCAP file.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The schema name the topic was asked to carry.
        schema: String,
        /// Every topic of the file, `/name (type, N messages)`.
        available: Vec<String>,
    },
    /// A message index past the last message of a topic.
    #[error(
        "{}: topic `{topic}` has {count} messages, so there is no message {index} (0-based)",
        path.display()
    )]
    MessageIndex {
        /// The MCAP file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message index asked for, 0-based.
        index: usize,
        /// Number of messages on the topic.
        count: usize,
    },
    /// A ROS 2 message does not decode, or its point layout cannot be read. The file, topic
    /// and 0-based message index are given when it came from an MCAP file; `byte` is the
    /// offset in the message's CDR bytes (encapsulation header included) for decoding errors.
    #[error("{}{message}", ros2_origin(path.as_deref(), topic.as_deref(), *index, *byte))]
    Ros2Message {
        /// The MCAP file, when the message came from one.
        path: Option<PathBuf>,
        /// Its topic, when known.
        topic: Option<String>,
        /// Its 0-based message index, when known.
        index: Option<usize>,
        /// Offset in the message's CDR bytes, for decoding errors.
        byte: Option<usize>,
        /// What went wrong.
        message: String,
    },
}

fn ros2_origin(
    path: Option<&std::path::Path>,
    topic: Option<&str>,
    index: Option<usize>,
    byte: Option<usize>,
) -> String {
    let mut s = String::new();
    if let Some(p) = path {
        s += &format!("{}: ", p.display());
    }
    match (topic, index) {
        (Some(t), Some(i)) => s += &format!("topic `{t}` message {i}: "),
        (Some(t), None) => s += &format!("topic `{t}`: "),
        (None, Some(i)) => s += &format!("message {i}: "),
        (None, None) => {}
    }
    if let Some(b) = byte {
        s += &format!("byte {b}: ");
    }
    s
}

/// Result alias for the cloud crate.
pub type Result<T, E = CloudError> = std::result::Result<T, E>;

impl CloudError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CloudError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn parse(
        path: impl Into<PathBuf>,
        location: Location,
        message: impl Into<String>,
    ) -> Self {
        CloudError::Parse {
            path: path.into(),
            location,
            message: message.into(),
        }
    }

    pub(crate) fn invalid(name: &'static str, message: impl Into<String>) -> Self {
        CloudError::InvalidParameter {
            name,
            message: message.into(),
        }
    }
}
