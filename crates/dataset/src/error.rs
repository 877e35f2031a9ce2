//! The crate's error type: every variant names the file (or parameter) and the
//! field that was wrong, and what was expected.

use std::path::{Path, PathBuf};

use cloud::CloudError;

/// Errors of the dataset crate.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or directory could not be read, written or created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        #[source]
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A PNG that could not be decoded or encoded, or has the wrong pixel format.
    #[error("{}: PNG: {message}", path.display())]
    Png {
        /// The PNG file.
        path: PathBuf,
        /// The decoder's or encoder's message.
        message: String,
    },
    /// A MAT file that could not be parsed or written.
    #[error("{}: MAT file: {message}", path.display())]
    Mat {
        /// The MAT file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A required field (MAT variable, manifest key) is missing.
    #[error("{}: missing field `{field}`", path.display())]
    MissingField {
        /// The file.
        path: PathBuf,
        /// The missing field.
        field: String,
    },
    /// A field is present but has the wrong type, shape or value.
    #[error("{}: field `{field}`: expected {expected}, found {found}", path.display())]
    BadField {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What it should be.
        expected: String,
        /// What it is.
        found: String,
    },
    /// A build would resume in a directory holding a build of other parameters.
    #[error(
        "{}: holds a build with {parameter} = {recorded}, but this run has {parameter} = \
         {requested}; its shards would mix with this run's. Rebuild it from scratch (`force`), \
         or choose another output directory",
        dir.display()
    )]
    ResumeMismatch {
        /// The output directory.
        dir: PathBuf,
        /// The differing parameter, as [`BuildConfig`](crate::build::BuildConfig) names it
        /// (`seed`, `scene.frames`).
        parameter: String,
        /// Its key in `build-params.json`: the flag of `cargo xtask build-dataset` that sets
        /// it (`--seed`), or the library name of a setting without one.
        key: String,
        /// Its value in the existing build.
        recorded: String,
        /// Its value in this run.
        requested: String,
    },
    /// A directory holds shards but nothing records the parameters they were built with.
    #[error(
        "{}: holds shards but no build-params.json or manifest saying how they were built \
         (an older version's interrupted build?), so they cannot be resumed safely; rebuild \
         from scratch (`force`), or choose another output directory",
        dir.display()
    )]
    UnrecordedBuild {
        /// The output directory.
        dir: PathBuf,
    },
    /// Too few views of an object kept enough points (inside the image, where asked) in the
    /// draws allowed (`views::render_object_views`): a property of the object and the scene
    /// settings (a mesh too large for the camera to see whole, too small to yield points),
    /// so an experiment over many objects can leave this one out and go on.
    #[error(
        "{object}: only {kept} of {wanted} views kept {min_points} points{} after {draws} draws{}",
        if *inside_image { " inside the image" } else { "" },
        if *fell_off > 0 { format!(" ({fell_off} of them fell off the table)") } else { String::new() }
    )]
    TooFewViews {
        /// The object's name.
        object: String,
        /// Views that kept enough points.
        kept: usize,
        /// Views asked for.
        wanted: usize,
        /// Fewest visible points a view must keep (`PairConfig::min_visible_points`).
        min_points: usize,
        /// Whether views had to lie wholly inside the image (`PairConfig::skip_off_image`).
        inside_image: bool,
        /// Scenes drawn.
        draws: u32,
        /// Draws in which the object fell off the table ([`DatasetError::FellOffTable`]).
        fell_off: u32,
    },
    /// Every object of a scene fell off the table while it settled
    /// (`synthetic::generate_scene_from`): an object too large for the table, or dropped so
    /// that it rolls off.
    #[error(
        "every object fell off the {:.2} × {:.2} m table while settling: {}",
        table_size_m.0,
        table_size_m.1,
        objects.join(", ")
    )]
    FellOffTable {
        /// The table's size, metres.
        table_size_m: (f32, f32),
        /// The objects dropped.
        objects: Vec<String>,
    },
    /// A caller-supplied parameter is out of range.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// An error of the geometry crate (filters, FPS, normalisation, I/O).
    #[error(transparent)]
    Cloud(#[from] CloudError),
}

/// Result alias for the dataset crate.
pub type Result<T, E = DatasetError> = std::result::Result<T, E>;

impl DatasetError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn bad_field(
        path: &Path,
        field: &str,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        DatasetError::BadField {
            path: path.to_path_buf(),
            field: field.to_string(),
            expected: expected.into(),
            found: found.into(),
        }
    }

    pub(crate) fn invalid(name: &'static str, message: impl Into<String>) -> Self {
        DatasetError::InvalidParameter {
            name,
            message: message.into(),
        }
    }
}
