//! Shape-completion training data for transsc-rs: partial/complete point-cloud
//! pairs cut from RGB-D frames in the YCB-Video layout, as the TransSC paper
//! builds its dataset (every 5th frame, each object's label mask back-projected,
//! radius outlier removal, 2048 points; ground truth = 2048 FPS points of the
//! object model).
//!
//! What it is for: reading and writing the YCB-Video frame layout ([`ycb`]),
//! turning a frame plus object models into training pairs ([`pairs`]), and
//! synthetic table-top scenes rendered with a depth-sensor model into that
//! same layout ([`synthetic`]), reading and writing the BOP layout ([`bop`]),
//! and building a sharded, resumable dataset
//! directory with a `manifest.json` from them ([`build`]); held-out single-object
//! views with their true mesh and poses for grasp experiments ([`views`]).
//!
//! What it is not for: geometry primitives (filters, FPS, normalisation, camera
//! model live in the `cloud` crate), metrics, networks or training loops.
//!
//! Units: metres, radians. Camera frame: OpenCV (x right, y down, z forward).
//! Poses are named `a_from_b`: applied to a point in frame `b` they give it in
//! frame `a`; YCB-Video's `poses` are `camera_from_object`.
//!
//! ```
//! use dataset::build::{BuildConfig, Source, build_dataset};
//! use dataset::pairs::{PairConfig, PairFrame};
//! use dataset::reader::DatasetReader;
//! use dataset::synthetic::{SceneConfig, SensorModel};
//!
//! // Two procedural table-top scenes of three frames, every frame's objects cut into
//! // partial/complete pairs of 256 points, then a batch of them read back.
//! let out = tempfile::tempdir()?;
//! let config = BuildConfig {
//!     out: out.path().to_path_buf(),
//!     source: Source::Procedural,
//!     scenes: 2,
//!     every: 1,
//!     variants: vec![PairFrame::Canonical],
//!     seed: 1,
//!     pair: PairConfig { points: 256, ..PairConfig::default() },
//!     scene: SceneConfig { frames: 3, ..SceneConfig::default() },
//!     sensor: SensorModel::default(),
//!     objects: Vec::new(),
//!     jobs: 1,
//! };
//! let report = build_dataset(&config, &|| {})?;
//! let mut reader = DatasetReader::open(out.path())?;
//! assert_eq!(reader.samples().len(), report.samples);
//! let batch = reader.batch(&[0, 1])?;
//! assert_eq!(batch.partial.len(), 2 * 256 * 3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

/// Asserts that `result` is an `Err` matching `pattern`, and says what it was otherwise
/// (unit tests).
#[cfg(test)]
macro_rules! assert_err {
    ($result:expr, $pattern:pat $(,)?) => {
        match $result {
            Err($pattern) => {}
            Err(other) => panic!("expected {}, got {other:?}", stringify!($pattern)),
            Ok(_) => panic!("expected {}, got Ok", stringify!($pattern)),
        }
    };
}

pub mod augment;
pub mod bop;
pub mod build;
pub mod error;
pub mod manifest;
pub mod merge;
pub mod pairs;
pub mod preview;
pub mod reader;
pub mod shards;
pub mod skips;
pub mod stats;
pub mod synthetic;
pub mod views;
pub mod ycb;

pub use error::{DatasetError, Result};
