//! `manifest.json` and the shard records (`shards/NNNN.json`) of a dataset
//! directory, as written by [`crate::build`] and [`crate::merge`].
//!
//! The manifest holds the build parameters, the splits, every sample's
//! [`SampleRecord`], the skipped inputs ([`SkipRecord`]) and the counts of
//! objects rejected by the pair thresholds. A piece of a split build
//! (`--shard-index I --num-shards K`) writes the same document, limited to
//! its scenes and with a `piece` entry, as `manifest.piece-I-of-K.json`.

use std::path::{Path, PathBuf};

use cloud::io::write_file_atomically;
use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};
use crate::skips::{RejectedCounts, SkipRecord};

/// One sample's record in a shard's JSON and the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Model name.
    pub object: String,
    /// Class index of the object.
    pub class_index: u32,
    /// `train` or `test`.
    pub split: String,
    /// Scene name.
    pub scene: String,
    /// YCB-Video frame number (file `XXXXXX`).
    pub frame: u32,
    /// `canonical` or `camera`.
    pub frame_variant: String,
    /// Shard name: files `shards/<shard>-{partial,complete}.npy`.
    pub shard: String,
    /// Row in the shard arrays.
    pub index: usize,
    /// Normalisation: metres = stored · scale + center.
    pub center: [f32; 3],
    /// Normalisation scale, metres per stored unit.
    pub scale: f32,
    /// `camera_from_object`, row-major 3×4.
    pub camera_from_object: [[f64; 4]; 3],
    /// Labelled pixels / pixels the object covers with nothing in front;
    /// known for rendered scenes only (`null` for real frames).
    pub visible_fraction: Option<f64>,
    /// Pixels labelled with the object.
    pub mask_pixels: usize,
    /// Of those, pixels with a depth measurement.
    pub depth_points: usize,
    /// Points left after radius outlier removal (before resampling).
    pub kept_points: usize,
    /// Seed of the resampling step.
    pub seed: u64,
    /// Version of the sample layout.
    pub schema_version: u32,
}

/// `shards/<shard>.json`: one scene's samples, skips and rejections. Written
/// after the shard's arrays, so its presence marks the shard complete.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    /// Shard name (the scene's).
    pub shard: String,
    /// The shard's samples, in array-row order.
    pub samples: Vec<SampleRecord>,
    #[serde(default)]
    /// Objects without a pair although their input was fine.
    pub rejected: RejectedCounts,
    #[serde(default)]
    /// Bad inputs skipped.
    pub skipped: Vec<SkipRecord>,
    /// Size and CRC-32 of each array file as written, checked before a resumed build counts
    /// the shard complete. Absent in records written before checksums were kept; those are
    /// checked against the size their header and sample count imply.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<ShardFile>,
}

/// One array file of a shard as written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardFile {
    /// File name in `shards/`, e.g. `0003-partial.npy`.
    pub file: String,
    /// File size, bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) as 8 lower-case hex digits.
    pub crc32: String,
}

impl ShardRecord {
    /// `shards_dir/<shard>.json`.
    pub fn path(shards_dir: &Path, shard: &str) -> PathBuf {
        shards_dir.join(format!("{shard}.json"))
    }

    /// Reads a shard record.
    pub fn read(path: &Path) -> Result<ShardRecord> {
        read_json(path, "shard record")
    }

    /// Writes the record as JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_json(path, self, "shard record")
    }
}

/// Which piece of a split build a manifest describes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PieceInfo {
    /// `I` of `--shard-index I`: the piece builds scenes `s` with `s % count == index`.
    pub index: usize,
    /// `K` of `--num-shards K`.
    pub count: usize,
    /// Names of all scenes of the whole build, in scene-index order.
    pub all_scenes: Vec<String>,
}

/// The contents of `manifest.json` (or of a piece manifest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Version of the sample layout.
    pub schema_version: u32,
    /// Program and version that wrote it, `transsc-dataset X.Y.Z`.
    pub generator: String,
    /// The source's name ([`crate::build::Source::name`]).
    pub source: String,
    /// Object names the build was restricted to (`--objects`); empty: all.
    #[serde(default)]
    pub objects: Vec<String>,
    /// Dataset seed.
    pub seed: u64,
    /// Number of scenes.
    pub scenes: usize,
    /// Trajectory length of procedural scenes; `null` for real data.
    pub frames_per_scene: Option<u32>,
    /// Every `every`-th frame was used.
    pub every: u32,
    /// Frames the pairs are stored in (`canonical`, `camera`).
    pub variants: Vec<String>,
    /// Points per cloud.
    pub points: usize,
    /// Radius outlier removal: neighbours required within the radius.
    pub outlier_nb_points: usize,
    /// Radius of the outlier removal, metres.
    pub outlier_radius_m: f32,
    /// Fewest points a partial needed after filtering.
    pub min_visible_points: usize,
    /// Objects running off the image were skipped (`PairConfig::skip_off_image`); absent
    /// (false) in manifests built without the rule.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub skip_off_image: bool,
    /// Names of the training scenes.
    pub train_scenes: Vec<String>,
    /// Names of the test scenes.
    pub test_scenes: Vec<String>,
    /// Present in piece manifests only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piece: Option<PieceInfo>,
    /// Shard names, in scene order.
    pub shards: Vec<String>,
    /// Objects without a pair although their input was fine, summed over shards.
    pub rejected: RejectedCounts,
    /// Bad inputs skipped: models (`scene: null`) first, then by scene and frame.
    pub skipped: Vec<SkipRecord>,
    /// Inputs used with a caveat: an open or non-manifold scan, an object that gave no
    /// pair in any view. Absent when there is none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<BuildWarning>,
    /// Every sample, in shard order.
    pub samples: Vec<SampleRecord>,
}

/// A model the build used, or meant to use, with a caveat.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BuildWarning {
    /// Name of the model.
    pub object: String,
    /// The model's mesh file.
    pub file: PathBuf,
    /// `open_surface` or `no_pairs`.
    pub kind: String,
    /// What the caveat is.
    pub message: String,
}

impl std::fmt::Display for BuildWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}): {}",
            self.object,
            self.file.display(),
            self.message
        )
    }
}

/// File name of the one-shot (or merged) manifest.
pub const MANIFEST_FILE: &str = "manifest.json";

/// File name of piece `index` of `count`.
pub fn piece_manifest_name(index: usize, count: usize) -> String {
    format!("manifest.piece-{index}-of-{count}.json")
}

impl Manifest {
    /// Reads a manifest.
    pub fn read(path: &Path) -> Result<Manifest> {
        read_json(path, "manifest")
    }

    /// Writes the manifest as JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_json(path, self, "manifest")
    }

    /// Fills `shards`, `samples`, `skipped` and `rejected` from the shard
    /// records (in scene order) after `model_skips`.
    pub fn set_contents(&mut self, model_skips: Vec<SkipRecord>, records: Vec<ShardRecord>) {
        self.shards = records.iter().map(|r| r.shard.clone()).collect();
        self.rejected = RejectedCounts::default();
        self.skipped = model_skips;
        self.samples = Vec::with_capacity(records.iter().map(|r| r.samples.len()).sum());
        for r in records {
            self.rejected.add(&r.rejected);
            self.skipped.extend(r.skipped);
            self.samples.extend(r.samples);
        }
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| {
        DatasetError::bad_field(path, what, "the JSON this builder writes", e.to_string())
    })
}

fn write_json<T: Serialize>(path: &Path, value: &T, what: &'static str) -> Result<()> {
    let json =
        serde_json::to_vec_pretty(value).map_err(|e| DatasetError::invalid(what, e.to_string()))?;
    write_file_atomically(path, |out| out.write_all(&json))?;
    Ok(())
}
