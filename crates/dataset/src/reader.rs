//! Streaming reader of a dataset directory written by [`crate::build`]: `manifest.json` plus
//! `shards/<shard>-{partial,complete}.npy` (float32 `[S, N, 3]`, normalised coordinates).
//!
//! The manifest is read once; shard rows are read on demand by seeking to the row, so memory
//! holds one batch, never the dataset. A small bounded cache keeps the parsed headers and open
//! handles of the most recently used shard files (least recently used is dropped first).
//!
//! Order: [`epoch_order`] shuffles a list of samples with a seed and the epoch number only, so
//! a training run that stops and resumes at (epoch, position) sees the same samples in the
//! same order as one that never stopped.
//!
//! Errors are [`DatasetError`]s naming the file and the field (or row) at fault: a missing or
//! malformed manifest key, a shard whose header is not float32 `[S, N, 3]` in C order, a row
//! past the end, a file shorter than its header says, a non-finite coordinate.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::build::SampleRecord;
use crate::error::{DatasetError, Result};
pub use crate::shards::Half;
use crate::shards::{shard_array_path, shards_dir, short};

/// Shard files kept open (header parsed) at once.
pub const DEFAULT_OPEN_SHARDS: usize = 8;

/// A batch of pairs, `[batch, points, 3]` row-major, normalised coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct PairBatch {
    /// Partial clouds.
    pub partial: Vec<f32>,
    /// Complete clouds.
    pub complete: Vec<f32>,
    /// Clouds in the batch.
    pub batch: usize,
    /// Points per cloud (same for both halves).
    pub points: usize,
    /// Index into [`DatasetReader::samples`] of each cloud, in batch order.
    pub samples: Vec<usize>,
}

#[derive(Debug)]
struct OpenShard {
    path: PathBuf,
    file: File,
    data_start: u64,
    rows: usize,
    points: usize,
}

/// A dataset directory opened for streaming.
#[derive(Debug)]
pub struct DatasetReader {
    dir: PathBuf,
    samples: Vec<SampleRecord>,
    points: usize,
    open: VecDeque<OpenShard>,
    capacity: usize,
}

impl DatasetReader {
    /// Opens `dir/manifest.json`, keeping at most [`DEFAULT_OPEN_SHARDS`] shard files open.
    pub fn open(dir: &Path) -> Result<Self> {
        Self::with_capacity(dir, DEFAULT_OPEN_SHARDS)
    }

    /// Opens `dir/manifest.json`, keeping at most `open_shards` (≥ 1) shard files open.
    pub fn with_capacity(dir: &Path, open_shards: usize) -> Result<Self> {
        if open_shards == 0 {
            return Err(DatasetError::invalid("open_shards", "must be at least 1"));
        }
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
        let mut value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            DatasetError::bad_field(&path, "(document)", "a JSON object", e.to_string())
        })?;
        let points = match value.get("points") {
            None => {
                return Err(DatasetError::MissingField {
                    path,
                    field: "points".into(),
                });
            }
            Some(v) => v
                .as_u64()
                .filter(|&n| n > 0)
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| {
                    DatasetError::bad_field(&path, "points", "a positive integer", v.to_string())
                })?,
        };
        let Some(raw) = value.get_mut("samples").map(serde_json::Value::take) else {
            return Err(DatasetError::MissingField {
                path,
                field: "samples".into(),
            });
        };
        let serde_json::Value::Array(raw) = raw else {
            return Err(DatasetError::bad_field(
                &path,
                "samples",
                "an array of sample records",
                short(&raw.to_string()),
            ));
        };
        let mut samples = Vec::with_capacity(raw.len());
        for (i, r) in raw.into_iter().enumerate() {
            let field = format!("samples[{i}]");
            let record: SampleRecord = serde_json::from_value(r).map_err(|e| {
                DatasetError::bad_field(&path, &field, "a sample record", e.to_string())
            })?;
            if !valid_shard_name(&record.shard) {
                return Err(DatasetError::bad_field(
                    &path,
                    &format!("{field}.shard"),
                    "a shard file stem (no path separators)",
                    format!("{:?}", record.shard),
                ));
            }
            if !(record.scale.is_finite() && record.scale > 0.0)
                || record.center.iter().any(|c| !c.is_finite())
            {
                return Err(DatasetError::bad_field(
                    &path,
                    &format!("{field}.scale"),
                    "a finite positive scale and a finite center",
                    format!("scale {} center {:?}", record.scale, record.center),
                ));
            }
            samples.push(record);
        }
        Ok(DatasetReader {
            dir: dir.to_path_buf(),
            samples,
            points,
            open: VecDeque::new(),
            capacity: open_shards,
        })
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Every sample's record, in manifest order.
    pub fn samples(&self) -> &[SampleRecord] {
        &self.samples
    }

    /// Points per cloud (the manifest's `points`).
    pub fn points(&self) -> usize {
        self.points
    }

    /// Indices of the samples of `split` (`train` or `test`), in manifest order.
    pub fn split(&self, split: &str) -> Vec<usize> {
        self.indices_where(|r| r.split == split)
    }

    /// Indices of the samples of `split` showing `object`, in manifest order.
    pub fn split_object(&self, split: &str, object: &str) -> Vec<usize> {
        self.indices_where(|r| r.split == split && r.object == object)
    }

    /// The distinct object names of `split`, sorted.
    pub fn objects(&self, split: &str) -> Vec<String> {
        let mut names: Vec<String> = self
            .samples
            .iter()
            .filter(|r| r.split == split)
            .map(|r| r.object.clone())
            .collect();
        names.sort();
        names.dedup();
        names
    }

    fn indices_where(&self, keep: impl Fn(&SampleRecord) -> bool) -> Vec<usize> {
        (0..self.samples.len())
            .filter(|&i| keep(&self.samples[i]))
            .collect()
    }

    /// One half of sample `i`, `points · 3` values.
    pub fn read_cloud(&mut self, i: usize, half: Half) -> Result<Vec<f32>> {
        let record = self.samples.get(i).ok_or_else(|| {
            DatasetError::invalid(
                "sample",
                format!("index {i}, the dataset has {}", self.samples.len()),
            )
        })?;
        let (shard, row) = (record.shard.clone(), record.index);
        let points = self.points;
        let open = self.shard(&shard, half)?;
        if open.points != points {
            return Err(DatasetError::bad_field(
                &open.path,
                "shape",
                format!("{points} points per cloud (manifest `points`)"),
                open.points.to_string(),
            ));
        }
        if row >= open.rows {
            return Err(DatasetError::bad_field(
                &open.path,
                &format!("row {row}"),
                format!("a row below {} (the shard's first axis)", open.rows),
                format!("index {row} (sample {i})"),
            ));
        }
        let row_bytes = points * 12;
        let mut bytes = vec![0u8; row_bytes];
        let at = open.data_start + (row * row_bytes) as u64;
        let path = open.path.clone();
        open.file
            .seek(SeekFrom::Start(at))
            .and_then(|_| open.file.read_exact(&mut bytes))
            .map_err(|e| DatasetError::io(&path, e))?;
        let values: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(DatasetError::bad_field(
                &path,
                &format!("row {row}, point {}", k / 3),
                "finite coordinates",
                values[k].to_string(),
            ));
        }
        Ok(values)
    }

    /// The pairs of `indices`, stacked in that order.
    pub fn batch(&mut self, indices: &[usize]) -> Result<PairBatch> {
        let n = self.points;
        let mut partial = Vec::with_capacity(indices.len() * n * 3);
        let mut complete = Vec::with_capacity(indices.len() * n * 3);
        for &i in indices {
            partial.extend(self.read_cloud(i, Half::Partial)?);
            complete.extend(self.read_cloud(i, Half::Complete)?);
        }
        Ok(PairBatch {
            partial,
            complete,
            batch: indices.len(),
            points: n,
            samples: indices.to_vec(),
        })
    }

    /// The open shard file, opening it (and dropping the least recently used) if needed.
    fn shard(&mut self, shard: &str, half: Half) -> Result<&mut OpenShard> {
        let path = shard_array_path(&shards_dir(&self.dir), shard, half);
        if let Some(pos) = self.open.iter().position(|s| s.path == path) {
            let hit = self.open.remove(pos).ok_or_else(|| {
                DatasetError::invalid("shard cache", "entry vanished between find and remove")
            })?;
            self.open.push_front(hit);
        } else {
            let opened = open_shard(&path)?;
            if self.open.len() >= self.capacity {
                self.open.pop_back();
            }
            self.open.push_front(opened);
        }
        self.open
            .front_mut()
            .ok_or_else(|| DatasetError::invalid("shard cache", "empty after insertion"))
    }

    /// Shard files open now (at most the capacity).
    pub fn open_shards(&self) -> usize {
        self.open.len()
    }
}

/// `indices` shuffled for `epoch` of a run seeded with `seed`: a pure function of the three,
/// so a resumed run replays the same order.
pub fn epoch_order(indices: &[usize], seed: u64, epoch: u64) -> Vec<usize> {
    let mut order = indices.to_vec();
    // Mixing the epoch through a multiply keeps (seed, epoch) and (seed + 1, epoch - 1) apart.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    order.shuffle(&mut rng);
    order
}

fn valid_shard_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\'])
        && !name.contains('\0')
}

fn open_shard(path: &Path) -> Result<OpenShard> {
    let (file, header) = crate::shards::open_cloud_batch_npy(path)?;
    Ok(OpenShard {
        path: path.to_path_buf(),
        file,
        data_start: header.data_start,
        rows: header.rows,
        points: header.points,
    })
}
