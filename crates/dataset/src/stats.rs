//! What a built dataset holds ([`dataset_stats`]): sample counts per object, split and
//! frame variant, an occlusion histogram, nearest-rank quantiles of the points kept, and
//! PNG previews of a frame and of a few pairs.
//!
//! The manifest is streamed: its `samples` array is deserialised one record at a time and
//! only counters (plus a handful of records kept for previews) stay in memory. Shards are
//! opened only to check their `.npy` headers against the records and to read the preview
//! rows (by seeking, not loading).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use nalgebra::Point3;
use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};

use crate::build::SampleRecord;
use crate::error::{DatasetError, Result};
use crate::manifest::MANIFEST_FILE;
use crate::preview::{self, PAIR_VIEWS};
use crate::shards::{CloudBatchHeader, Half, shard_array_path, shards_dir};
use crate::ycb::YcbFrame;

/// Visible-fraction bins: `[i/10, (i+1)/10)`, the last one closed at 1.
pub const VISIBLE_BINS: usize = 10;

/// The quantiles of [`DatasetStats::kept_point_quantiles`], with their names.
pub const KEPT_POINT_QUANTILES: [(&str, f64); 7] = [
    ("min", 0.0),
    ("p10", 0.1),
    ("p25", 0.25),
    ("median", 0.5),
    ("p75", 0.75),
    ("p90", 0.9),
    ("max", 1.0),
];

/// Side of one view of a pair preview, pixels.
pub const PAIR_CELL: u32 = 256;

/// Sample counts keyed by a row name (object, frame variant), then by split.
pub type SplitCounts = BTreeMap<String, BTreeMap<String, usize>>;

/// What [`dataset_stats`] found in a dataset directory.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetStats {
    /// The manifest read (`DIR/manifest.json`).
    pub manifest: PathBuf,
    /// Sample records in the manifest.
    pub samples: usize,
    /// The manifest's points per cloud, if it records them.
    pub points: Option<usize>,
    /// The manifest's `source`, if it records one.
    pub source: Option<String>,
    /// Every split a sample names.
    pub splits: BTreeSet<String>,
    /// Samples per object and split.
    pub per_object: SplitCounts,
    /// Samples per frame variant and split.
    pub per_variant: SplitCounts,
    /// Samples per visible-fraction bin ([`VISIBLE_BINS`]).
    pub visible: [usize; VISIBLE_BINS],
    /// Samples without a visible fraction.
    pub visible_unknown: usize,
    /// Every sample's points kept after outlier removal, ascending.
    pub kept_points: Vec<usize>,
    /// Rows each shard must have (largest record index + 1), by shard name.
    pub shard_rows: BTreeMap<String, usize>,
    /// The previews written to `DIR/previews/`, in order.
    pub previews: Vec<Preview>,
}

impl DatasetStats {
    /// Split columns for tables: train and test always, then any other split names.
    pub fn split_columns(&self) -> Vec<String> {
        let mut cols = vec!["train".to_string(), "test".to_string()];
        let others: Vec<String> = self
            .splits
            .iter()
            .filter(|s| !cols.contains(s))
            .cloned()
            .collect();
        cols.extend(others);
        cols
    }

    /// [`KEPT_POINT_QUANTILES`] of the kept points; `None` without samples.
    pub fn kept_point_quantiles(&self) -> Vec<(&'static str, Option<usize>)> {
        KEPT_POINT_QUANTILES
            .iter()
            .map(|&(name, q)| (name, quantile(&self.kept_points, q)))
            .collect()
    }
}

/// A written preview (a file of `DIR/previews/`) and what it shows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Preview {
    /// The file name, e.g. `pair-00.png`.
    pub file: String,
    /// What it shows.
    pub caption: String,
}

/// Reads `dir/manifest.json` and checks every shard it names; with `previews > 0` also
/// writes `dir/previews/`: one rendered frame's depth and labels (when `dir/frames` holds
/// it), up to `previews` pair images (one per object first, then the earliest others) and
/// a README with captions. Errors name the file: a manifest that is not one, a record out
/// of the schema's ranges, a shard whose header or size disagrees with the records.
pub fn dataset_stats(dir: &Path, previews: usize) -> Result<DatasetStats> {
    let manifest = dir.join(MANIFEST_FILE);
    let tally = read_manifest(&manifest, previews)?;
    let shards = check_shards(dir, &tally)?;
    let written = if previews > 0 {
        write_previews(dir, &tally, &shards)?
    } else {
        Vec::new()
    };
    let Tally { mut stats, .. } = tally;
    stats.manifest = manifest;
    stats.kept_points.sort_unstable();
    stats.previews = written;
    Ok(stats)
}

/// Nearest-rank quantile of ascending values: the smallest value with at least `q · n`
/// values at or below it; `None` when there are none.
pub fn quantile(sorted: &[usize], q: f64) -> Option<usize> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted.get(rank - 1).copied()
}

/// Counts gathered while streaming the manifest, and the records kept for previews.
struct Tally {
    stats: DatasetStats,
    /// Preview candidates: the first records, and the first of each object.
    first: Vec<SampleRecord>,
    first_per_object: Vec<SampleRecord>,
    wanted: usize,
    /// A record that breaks the schema's ranges, as (field, value): reported after
    /// streaming, with the manifest's path.
    bad: Option<(String, f64)>,
}

impl Tally {
    fn add(&mut self, r: SampleRecord) {
        let s = &mut self.stats;
        s.samples += 1;
        s.splits.insert(r.split.clone());
        for (rows, key) in [
            (&mut s.per_object, &r.object),
            (&mut s.per_variant, &r.frame_variant),
        ] {
            *rows
                .entry(key.clone())
                .or_default()
                .entry(r.split.clone())
                .or_default() += 1;
        }
        match r.visible_fraction {
            None => s.visible_unknown += 1,
            Some(v) if (0.0..=1.0).contains(&v) => {
                s.visible[((v * VISIBLE_BINS as f64) as usize).min(VISIBLE_BINS - 1)] += 1;
            }
            Some(v) => {
                self.bad.get_or_insert_with(|| {
                    let field = format!(
                        "visible_fraction of sample {} of shard {}",
                        r.index, r.shard
                    );
                    (field, v)
                });
            }
        }
        s.kept_points.push(r.kept_points);
        let rows = s.shard_rows.entry(r.shard.clone()).or_default();
        *rows = (*rows).max(r.index + 1);
        if self.first_per_object.len() < self.wanted
            && !self.first_per_object.iter().any(|f| f.object == r.object)
        {
            self.first_per_object.push(r.clone());
        }
        if self.first.len() < self.wanted {
            self.first.push(r);
        }
    }

    /// Up to `wanted` records for previews: one per object first (in manifest order), then
    /// the earliest others.
    fn preview_records(&self) -> Vec<&SampleRecord> {
        let mut out: Vec<&SampleRecord> = self.first_per_object.iter().collect();
        for r in &self.first {
            if out.len() >= self.wanted {
                break;
            }
            if !out.iter().any(|o| o.shard == r.shard && o.index == r.index) {
                out.push(r);
            }
        }
        out
    }
}

struct ManifestSeed<'a>(&'a mut Tally);

impl<'de> DeserializeSeed<'de> for ManifestSeed<'_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for ManifestSeed<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a dataset manifest object")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let mut samples = false;
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "samples" => {
                    map.next_value_seed(SamplesSeed(self.0))?;
                    samples = true;
                }
                "points" => self.0.stats.points = Some(map.next_value()?),
                "source" => self.0.stats.source = Some(map.next_value()?),
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        if !samples {
            return Err(de::Error::missing_field("samples"));
        }
        Ok(())
    }
}

struct SamplesSeed<'a>(&'a mut Tally);

impl<'de> DeserializeSeed<'de> for SamplesSeed<'_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for SamplesSeed<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of sample records")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while let Some(record) = seq.next_element::<SampleRecord>()? {
            self.0.add(record);
        }
        Ok(())
    }
}

/// Streams `manifest.json` into counters.
fn read_manifest(path: &Path, previews: usize) -> Result<Tally> {
    let file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let mut tally = Tally {
        stats: DatasetStats {
            manifest: path.to_path_buf(),
            samples: 0,
            points: None,
            source: None,
            splits: BTreeSet::new(),
            per_object: BTreeMap::new(),
            per_variant: BTreeMap::new(),
            visible: [0; VISIBLE_BINS],
            visible_unknown: 0,
            kept_points: Vec::new(),
            shard_rows: BTreeMap::new(),
            previews: Vec::new(),
        },
        first: Vec::new(),
        first_per_object: Vec::new(),
        wanted: previews,
        bad: None,
    };
    let mut de = serde_json::Deserializer::from_reader(BufReader::new(file));
    ManifestSeed(&mut tally)
        .deserialize(&mut de)
        .and_then(|()| de.end())
        .map_err(|e| {
            DatasetError::bad_field(path, "samples", "a dataset manifest", e.to_string())
        })?;
    if let Some((field, v)) = &tally.bad {
        return Err(DatasetError::bad_field(
            path,
            field,
            "a value in [0, 1]",
            v.to_string(),
        ));
    }
    Ok(tally)
}

/// Opens and checks a shard's `.npy` header (format, dtype, order, shape, length) with the
/// parser the training reader uses, and also refuses trailing bytes after the data, which
/// a reader would ignore.
fn read_shard_header(path: &Path) -> Result<CloudBatchHeader> {
    let (file, h) = crate::shards::open_cloud_batch_npy(path)?;
    let len = file
        .metadata()
        .map_err(|e| DatasetError::io(path, e))?
        .len();
    let expected = h.data_start + (h.rows * h.points * 12) as u64;
    if len != expected {
        return Err(DatasetError::bad_field(
            path,
            "length",
            format!("{expected} bytes for shape ({}, {}, 3)", h.rows, h.points),
            format!("{len} bytes"),
        ));
    }
    Ok(h)
}

/// Row `index` of a shard: one cloud of `header.points` points.
fn read_shard_row(
    path: &Path,
    header: &CloudBatchHeader,
    index: usize,
) -> Result<Vec<Point3<f32>>> {
    if index >= header.rows {
        return Err(DatasetError::bad_field(
            path,
            "rows",
            format!("a row {index}"),
            format!("{} rows", header.rows),
        ));
    }
    let io = |e| DatasetError::io(path, e);
    let mut file = File::open(path).map_err(io)?;
    let row_bytes = header.points * 12;
    file.seek(SeekFrom::Start(
        header.data_start + (index * row_bytes) as u64,
    ))
    .map_err(io)?;
    let mut buf = vec![0u8; row_bytes];
    file.read_exact(&mut buf).map_err(io)?;
    Ok(buf
        .chunks_exact(12)
        .map(|p| {
            let c = |i: usize| f32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
            Point3::new(c(0), c(4), c(8))
        })
        .collect())
}

fn shard_path(dir: &Path, shard: &str, half: Half) -> PathBuf {
    shard_array_path(&shards_dir(dir), shard, half)
}

/// Checks both arrays of every shard the records name against the records.
fn check_shards(dir: &Path, tally: &Tally) -> Result<BTreeMap<String, [CloudBatchHeader; 2]>> {
    let mut out = BTreeMap::new();
    for (shard, &rows) in &tally.stats.shard_rows {
        let mut headers = Vec::with_capacity(2);
        for half in Half::ALL {
            let path = shard_path(dir, shard, half);
            let h = read_shard_header(&path)?;
            if h.rows < rows {
                return Err(DatasetError::bad_field(
                    &path,
                    "rows",
                    format!(
                        "at least {rows} (the manifest has a sample at row {})",
                        rows - 1
                    ),
                    h.rows.to_string(),
                ));
            }
            if let Some(points) = tally.stats.points
                && h.points != points
            {
                return Err(DatasetError::bad_field(
                    &path,
                    "points per cloud",
                    format!("{points} (the manifest's)"),
                    h.points.to_string(),
                ));
            }
            headers.push(h);
        }
        out.insert(shard.clone(), [headers[0], headers[1]]);
    }
    Ok(out)
}

/// Writes `dir/previews/`: a frame's depth and labels (when the dataset has rendered
/// frames) and the pairs of the preview records.
fn write_previews(
    dir: &Path,
    tally: &Tally,
    shards: &BTreeMap<String, [CloudBatchHeader; 2]>,
) -> Result<Vec<Preview>> {
    let records = tally.preview_records();
    let Some(first) = records.first() else {
        return Ok(Vec::new());
    };
    let out_dir = dir.join("previews");
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |e: std::io::Error| DatasetError::io(&path, e)
    };
    std::fs::create_dir_all(&out_dir).map_err(io(&out_dir))?;
    // Pair files of an earlier run with more previews would be stale.
    for entry in std::fs::read_dir(&out_dir).map_err(io(&out_dir))? {
        let path = entry.map_err(io(&out_dir))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("pair-") && name.ends_with(".png") {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    let mut written = Vec::new();
    let scene_dir = dir.join("frames").join("data").join(&first.scene);
    if scene_dir
        .join(format!("{:06}-meta.mat", first.frame))
        .exists()
    {
        let frame = YcbFrame::read(&scene_dir, first.frame)?;
        let (depth, range) = preview::depth_preview(&frame);
        depth.write_png(&out_dir.join("depth.png"))?;
        let range = range.map_or("no valid depth".into(), |(lo, hi)| {
            format!("viridis from {lo:.3} m (dark) to {hi:.3} m (bright)")
        });
        written.push(Preview {
            file: "depth.png".into(),
            caption: format!(
                "depth of scene {} frame {} ({}×{}): {range}; black = no measurement",
                first.scene, first.frame, frame.depth.width, frame.depth.height
            ),
        });
        preview::label_preview(&frame.label).write_png(&out_dir.join("label.png"))?;
        let classes: Vec<String> = frame.meta.cls_indexes.iter().map(u32::to_string).collect();
        written.push(Preview {
            file: "label.png".into(),
            caption: format!(
                "labels of the same frame: one colour per class index ({}), black = background",
                classes.join(", ")
            ),
        });
    }
    for (i, r) in records.iter().enumerate() {
        // Every record's shard was checked; a miss would be a bug here, reported as data.
        let headers = shards
            .get(&r.shard)
            .ok_or_else(|| DatasetError::MissingField {
                path: shards_dir(dir),
                field: format!("shard {} of sample {}", r.shard, r.index),
            })?;
        let partial = read_shard_row(
            &shard_path(dir, &r.shard, Half::Partial),
            &headers[0],
            r.index,
        )?;
        let complete = read_shard_row(
            &shard_path(dir, &r.shard, Half::Complete),
            &headers[1],
            r.index,
        )?;
        let file = format!("pair-{i:02}.png");
        preview::pair_preview(&partial, &complete, PAIR_CELL).write_png(&out_dir.join(&file))?;
        let visible = r
            .visible_fraction
            .map_or("unknown".into(), |v| format!("{v:.2}"));
        written.push(Preview {
            file,
            caption: format!(
                "{} ({} split), scene {} frame {}, {} frame, shard {} row {}: visible fraction \
                 {visible}, {} points kept; partial orange, complete blue; left {}, right {}",
                r.object,
                r.split,
                r.scene,
                r.frame,
                r.frame_variant,
                r.shard,
                r.index,
                r.kept_points,
                PAIR_VIEWS[0],
                PAIR_VIEWS[1]
            ),
        });
    }
    let mut readme = String::from(
        "# Dataset previews\n\nWritten by `cargo xtask dataset-stats`; normalised coordinates \
         (the complete cloud fills the unit ball), orthographic views of ±1.1.\n\n",
    );
    for p in &written {
        readme.push_str(&format!("- `{}`: {}\n", p.file, p.caption));
    }
    let path = out_dir.join("README.md");
    cloud::io::write_file_atomically(&path, |w| w.write_all(readme.as_bytes()))?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition itself: the smallest value `x` of the data with
    /// `#{v ≤ x} ≥ q · n`, found by trying every value.
    fn brute_force_quantile(values: &[usize], q: f64) -> Option<usize> {
        let n = values.len() as f64;
        values
            .iter()
            .copied()
            .filter(|&x| values.iter().filter(|&&v| v <= x).count() as f64 >= q * n)
            .min()
    }

    #[test]
    fn nearest_rank_quantiles_match_the_definition() {
        let v: Vec<usize> = (1..=10).collect();
        assert_eq!(quantile(&v, 0.0), Some(1));
        assert_eq!(quantile(&v, 0.1), Some(1));
        assert_eq!(quantile(&v, 0.25), Some(3));
        assert_eq!(quantile(&v, 0.5), Some(5));
        assert_eq!(quantile(&v, 0.9), Some(9));
        assert_eq!(quantile(&v, 1.0), Some(10));
        assert_eq!(quantile(&[], 0.5), None);
        // Ties and odd lengths against the definition.
        let mut state = 7u64;
        for n in 1..40 {
            let mut values: Vec<usize> = (0..n)
                .map(|_| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                    (state >> 59) as usize
                })
                .collect();
            values.sort_unstable();
            for (name, q) in KEPT_POINT_QUANTILES {
                let expected = brute_force_quantile(&values, q);
                assert_eq!(quantile(&values, q), expected, "{name} of {values:?}");
            }
        }
    }

    #[test]
    fn shard_rows_read_back_what_the_builder_wrote() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.npy");
        let clouds: Vec<Vec<Point3<f32>>> = (0..3)
            .map(|s| {
                (0..5)
                    .map(|i| Point3::new(s as f32, i as f32, -0.5 * i as f32))
                    .collect()
            })
            .collect();
        let refs: Vec<&[Point3<f32>]> = clouds.iter().map(|c| c.as_slice()).collect();
        crate::shards::write_cloud_batch_npy(&path, &refs).unwrap();
        let h = read_shard_header(&path).unwrap();
        assert_eq!((h.rows, h.points), (3, 5));
        assert_eq!(read_shard_row(&path, &h, 2).unwrap(), clouds[2]);
        let e = read_shard_row(&path, &h, 3).unwrap_err();
        assert!(
            matches!(&e, DatasetError::BadField { found, .. } if found == "3 rows"),
            "{e}"
        );
        // A truncated file is refused, naming it.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        let e = read_shard_header(&path).unwrap_err().to_string();
        assert!(e.contains("s.npy") && e.contains("truncated"), "{e}");
        // So is another dtype.
        let mut f8 = bytes.clone();
        let at = f8.windows(3).position(|w| w == b"<f4").unwrap();
        f8[at + 2] = b'8';
        std::fs::write(&path, &f8).unwrap();
        let e = read_shard_header(&path).unwrap_err().to_string();
        assert!(e.contains("float32"), "{e}");
    }
}
