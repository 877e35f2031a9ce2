//! `cargo xtask dataset-stats DIR`: what a built dataset holds — sample counts
//! per object, split and frame variant, an occlusion histogram and point
//! quantiles — and PNG previews of a frame and of a few pairs.
//!
//! The manifest is streamed: its `samples` array is deserialised one record
//! at a time and only counters (plus a handful of records kept for previews)
//! stay in memory. Shards are opened only to check their `.npy` headers
//! against the records and to read the preview rows (by seeking, not loading).

use dataset::shards::CloudBatchHeader as ShardHeader;
use dataset::shards::{Half, shard_array_path, shards_dir};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::{self, Write as _};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use dataset::build::SampleRecord;
use dataset::preview::{self, PAIR_VIEWS};
use dataset::ycb::YcbFrame;
use nalgebra::Point3;
use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde_json::json;

use crate::output::{MarkdownTable, write_text_atomically};

/// Side of one view of a pair preview, pixels.
const PAIR_CELL: u32 = 256;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask dataset-stats data/synth --previews 8\n\n\
Prints markdown tables (or one JSON object with --json) and writes DIR/previews/:\n\
depth.png and label.png (one rendered frame, when DIR/frames holds it), pair-NN.png\n\
(partial orange, complete blue, two orthographic views) and README.md with captions."
)]
pub struct DatasetStatsArgs {
    /// Dataset directory (holds manifest.json and shards/).
    dir: PathBuf,
    /// Print one JSON object instead of markdown tables.
    #[arg(long)]
    json: bool,
    /// Number of pair previews to draw (0: no previews at all).
    #[arg(long, default_value_t = 4)]
    previews: usize,
}

/// Visible-fraction bins: `[i/10, (i+1)/10)`, the last one closed at 1.
const BINS: usize = 10;

/// Counts gathered while streaming the manifest.
#[derive(Default)]
struct Stats {
    samples: usize,
    points: Option<usize>,
    source: Option<String>,
    splits: BTreeSet<String>,
    per_object: BTreeMap<String, BTreeMap<String, usize>>,
    per_variant: BTreeMap<String, BTreeMap<String, usize>>,
    visible: [usize; BINS],
    visible_unknown: usize,
    kept_points: Vec<usize>,
    /// Rows each shard must have: largest record index + 1.
    shard_rows: BTreeMap<String, usize>,
    /// Preview candidates: the first records, and the first of each object.
    first: Vec<SampleRecord>,
    first_per_object: Vec<SampleRecord>,
    wanted: usize,
    /// A record that breaks the schema's ranges (reported after streaming).
    bad: Option<String>,
}

impl Stats {
    fn add(&mut self, r: SampleRecord) {
        self.samples += 1;
        self.splits.insert(r.split.clone());
        *self
            .per_object
            .entry(r.object.clone())
            .or_default()
            .entry(r.split.clone())
            .or_default() += 1;
        *self
            .per_variant
            .entry(r.frame_variant.clone())
            .or_default()
            .entry(r.split.clone())
            .or_default() += 1;
        match r.visible_fraction {
            None => self.visible_unknown += 1,
            Some(v) if (0.0..=1.0).contains(&v) => {
                self.visible[((v * BINS as f64) as usize).min(BINS - 1)] += 1;
            }
            Some(v) => {
                self.bad.get_or_insert_with(|| {
                    format!(
                        "sample {} of shard {}: visible_fraction {v} is outside [0, 1]",
                        r.index, r.shard
                    )
                });
            }
        }
        self.kept_points.push(r.kept_points);
        let rows = self.shard_rows.entry(r.shard.clone()).or_default();
        *rows = (*rows).max(r.index + 1);
        if self.first_per_object.len() < self.wanted
            && !self.first_per_object.iter().any(|s| s.object == r.object)
        {
            self.first_per_object.push(r.clone());
        }
        if self.first.len() < self.wanted {
            self.first.push(r);
        }
    }

    /// Up to `wanted` records for previews: one per object first (in manifest
    /// order), then the earliest others.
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

    /// Split columns: train and test always, then any other split names.
    fn split_columns(&self) -> Vec<String> {
        let mut cols = vec!["train".to_string(), "test".to_string()];
        cols.extend(
            self.splits
                .iter()
                .filter(|s| !cols.contains(s))
                .cloned()
                .collect::<Vec<_>>(),
        );
        cols
    }
}

struct ManifestSeed<'a>(&'a mut Stats);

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
                "points" => self.0.points = Some(map.next_value()?),
                "source" => self.0.source = Some(map.next_value()?),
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

struct SamplesSeed<'a>(&'a mut Stats);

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
fn read_manifest(path: &Path, previews: usize) -> anyhow::Result<Stats> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut stats = Stats {
        wanted: previews,
        ..Stats::default()
    };
    let mut de = serde_json::Deserializer::from_reader(BufReader::new(file));
    ManifestSeed(&mut stats)
        .deserialize(&mut de)
        .and_then(|()| de.end())
        .with_context(|| format!("{}: not a dataset manifest", path.display()))?;
    if let Some(bad) = &stats.bad {
        bail!("{}: {bad}", path.display());
    }
    Ok(stats)
}

/// Opens and checks a shard's `.npy` header (format, dtype, order, shape, length) with the
/// dataset crate's parser, the one the training reader uses.
/// Stats also refuses trailing bytes after the data, which a reader would ignore.
fn read_shard_header(path: &Path) -> anyhow::Result<ShardHeader> {
    let (file, h) = dataset::shards::open_cloud_batch_npy(path)?;
    let len = file
        .metadata()
        .with_context(|| format!("reading shard {}", path.display()))?
        .len();
    let expected = h.data_start + (h.rows * h.points * 12) as u64;
    if len != expected {
        bail!(
            "{}: {len} bytes, but shape ({}, {}, 3) needs {expected}",
            path.display(),
            h.rows,
            h.points
        );
    }
    Ok(h)
}

/// Row `index` of a shard: one cloud of `header.points` points.
fn read_shard_row(
    path: &Path,
    header: &ShardHeader,
    index: usize,
) -> anyhow::Result<Vec<Point3<f32>>> {
    if index >= header.rows {
        bail!(
            "{}: row {index} requested, the shard has {}",
            path.display(),
            header.rows
        );
    }
    let ctx = || format!("reading shard {}", path.display());
    let mut file = File::open(path).with_context(ctx)?;
    let row_bytes = header.points * 12;
    file.seek(SeekFrom::Start(
        header.data_start + (index * row_bytes) as u64,
    ))
    .with_context(ctx)?;
    let mut buf = vec![0u8; row_bytes];
    file.read_exact(&mut buf).with_context(ctx)?;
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
fn check_shards(dir: &Path, stats: &Stats) -> anyhow::Result<BTreeMap<String, [ShardHeader; 2]>> {
    let mut out = BTreeMap::new();
    for (shard, &rows) in &stats.shard_rows {
        let mut headers = Vec::with_capacity(2);
        for half in Half::ALL {
            let path = shard_path(dir, shard, half);
            let h = read_shard_header(&path)?;
            if h.rows < rows {
                bail!(
                    "{}: {} rows, but the manifest has a sample at row {}",
                    path.display(),
                    h.rows,
                    rows - 1
                );
            }
            if let Some(points) = stats.points
                && h.points != points
            {
                bail!(
                    "{}: {} points per cloud, the manifest says {points}",
                    path.display(),
                    h.points
                );
            }
            headers.push(h);
        }
        out.insert(shard.clone(), [headers[0], headers[1]]);
    }
    Ok(out)
}

/// Nearest-rank quantile of sorted values: the smallest value with at least
/// `q · n` values at or below it.
fn quantile(sorted: &[usize], q: f64) -> Option<usize> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted.get(rank - 1).copied()
}

const QUANTILES: [(&str, f64); 7] = [
    ("min", 0.0),
    ("p10", 0.1),
    ("p25", 0.25),
    ("median", 0.5),
    ("p75", 0.75),
    ("p90", 0.9),
    ("max", 1.0),
];

fn bin_name(i: usize) -> String {
    format!(
        "{:.1}–{:.1}",
        i as f64 / BINS as f64,
        (i + 1) as f64 / BINS as f64
    )
}

/// A written preview and what it shows.
struct Preview {
    file: String,
    caption: String,
}

/// Writes `dir/previews/`: a frame's depth and labels (when the dataset has
/// rendered frames) and the pairs of `records`.
fn write_previews(
    dir: &Path,
    stats: &Stats,
    shards: &BTreeMap<String, [ShardHeader; 2]>,
) -> anyhow::Result<Vec<Preview>> {
    let records = stats.preview_records();
    let Some(first) = records.first() else {
        return Ok(Vec::new());
    };
    let out_dir = dir.join("previews");
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    // Pair files of an earlier run with more previews would be stale.
    for entry in
        std::fs::read_dir(&out_dir).with_context(|| format!("listing {}", out_dir.display()))?
    {
        let path = entry
            .with_context(|| format!("listing {}", out_dir.display()))?
            .path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("pair-") && name.ends_with(".png") {
            std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    let mut written = Vec::new();
    let scene_dir = dir.join("frames").join("data").join(&first.scene);
    if scene_dir
        .join(format!("{:06}-meta.mat", first.frame))
        .exists()
    {
        let frame = YcbFrame::read(&scene_dir, first.frame)
            .with_context(|| format!("reading frame {} of {}", first.frame, scene_dir.display()))?;
        let (depth, range) = preview::depth_preview(&frame);
        let path = out_dir.join("depth.png");
        depth.write_png(&path)?;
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
        let path = out_dir.join("label.png");
        preview::label_preview(&frame.label).write_png(&path)?;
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
        let headers = shards
            .get(&r.shard)
            .with_context(|| format!("shard {} of sample {} was not checked", r.shard, r.index))?;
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
                "{} ({} split), scene {} frame {}, {} frame, shard {} row {}: visible fraction {visible}, \
                 {} points kept; partial orange, complete blue; left {}, right {}",
                r.object, r.split, r.scene, r.frame, r.frame_variant, r.shard, r.index,
                r.kept_points, PAIR_VIEWS[0], PAIR_VIEWS[1]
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
    write_text_atomically(&out_dir.join("README.md"), &readme)?;
    Ok(written)
}

fn count_table(
    first: &str,
    rows: &BTreeMap<String, BTreeMap<String, usize>>,
    cols: &[String],
) -> String {
    let mut header = vec![first.to_string()];
    header.extend(cols.iter().cloned());
    header.push("total".into());
    let mut table = MarkdownTable::new(header);
    let mut sums = vec![0usize; cols.len()];
    for (name, counts) in rows {
        let mut row = vec![name.clone()];
        for (c, sum) in cols.iter().zip(&mut sums) {
            let n = counts.get(c).copied().unwrap_or(0);
            *sum += n;
            row.push(n.to_string());
        }
        row.push(counts.values().sum::<usize>().to_string());
        table.push(row);
    }
    let mut row = vec!["**total**".to_string()];
    row.extend(sums.iter().map(usize::to_string));
    row.push(sums.iter().sum::<usize>().to_string());
    table.push(row);
    table.render()
}

fn counts_json(
    rows: &BTreeMap<String, BTreeMap<String, usize>>,
    cols: &[String],
) -> serde_json::Value {
    let map: serde_json::Map<String, serde_json::Value> = rows
        .iter()
        .map(|(name, counts)| {
            let mut m: serde_json::Map<String, serde_json::Value> = cols
                .iter()
                .map(|c| (c.clone(), json!(counts.get(c).copied().unwrap_or(0))))
                .collect();
            m.insert("total".into(), json!(counts.values().sum::<usize>()));
            (name.clone(), serde_json::Value::Object(m))
        })
        .collect();
    serde_json::Value::Object(map)
}

pub fn run(args: DatasetStatsArgs) -> anyhow::Result<()> {
    let manifest = args.dir.join("manifest.json");
    let mut stats = read_manifest(&manifest, args.previews)?;
    let shards = check_shards(&args.dir, &stats)?;
    let previews = if args.previews > 0 {
        write_previews(&args.dir, &stats, &shards)?
    } else {
        Vec::new()
    };
    stats.kept_points.sort_unstable();
    let cols = stats.split_columns();
    let mut text = String::new();
    let quantiles: Vec<(&str, Option<usize>)> = QUANTILES
        .iter()
        .map(|&(name, q)| (name, quantile(&stats.kept_points, q)))
        .collect();
    if args.json {
        let mut histogram: Vec<serde_json::Value> = (0..BINS)
            .map(|i| {
                json!({
                    "bin": format!("{:.1}-{:.1}", i as f64 / 10.0, (i + 1) as f64 / 10.0),
                    "lower": i as f64 / BINS as f64,
                    "upper": (i + 1) as f64 / BINS as f64,
                    "count": stats.visible[i],
                })
            })
            .collect();
        histogram.push(json!({"bin": "unknown", "count": stats.visible_unknown}));
        let kept: serde_json::Map<String, serde_json::Value> = quantiles
            .iter()
            .map(|&(name, v)| (name.to_string(), json!(v)))
            .collect();
        let out = json!({
            "manifest": manifest.display().to_string(),
            "source": stats.source,
            "samples": stats.samples,
            "shards": stats.shard_rows.len(),
            "per_object": counts_json(&stats.per_object, &cols),
            "per_frame_variant": counts_json(&stats.per_variant, &cols),
            "visible_fraction_histogram": histogram,
            "kept_points": kept,
            "previews": previews
                .iter()
                .map(|p| json!({"file": args.dir.join("previews").join(&p.file).display().to_string(), "caption": p.caption}))
                .collect::<Vec<_>>(),
        });
        return emit(&(serde_json::to_string_pretty(&out)? + "\n"));
    }
    writeln!(
        text,
        "# {}\n\n{} samples in {} shards (source: {})\n",
        manifest.display(),
        stats.samples,
        stats.shard_rows.len(),
        stats.source.as_deref().unwrap_or("unknown")
    )?;
    writeln!(
        text,
        "## Samples per object\n\n{}",
        count_table("object", &stats.per_object, &cols)
    )?;
    writeln!(
        text,
        "## Samples per frame variant\n\n{}",
        count_table("frame variant", &stats.per_variant, &cols)
    )?;
    let mut hist = MarkdownTable::new(["visible fraction", "samples", "share"]);
    let share = |n: usize| {
        if stats.samples == 0 {
            "–".to_string()
        } else {
            format!("{:.1} %", 100.0 * n as f64 / stats.samples as f64)
        }
    };
    for (i, &n) in stats.visible.iter().enumerate() {
        hist.push([bin_name(i), n.to_string(), share(n)]);
    }
    hist.push([
        "unknown".to_string(),
        stats.visible_unknown.to_string(),
        share(stats.visible_unknown),
    ]);
    writeln!(
        text,
        "## Occlusion (visible fraction; bins [a, b), the last closed)\n\n{}",
        hist.render()
    )?;
    let mut kept = MarkdownTable::new(quantiles.iter().map(|(n, _)| n.to_string()));
    kept.push(
        quantiles
            .iter()
            .map(|(_, v)| v.map_or("–".into(), |v| v.to_string())),
    );
    writeln!(
        text,
        "## Points kept after outlier removal (nearest-rank quantiles)\n\n{}",
        kept.render()
    )?;
    if !previews.is_empty() {
        writeln!(
            text,
            "## Previews ({})\n",
            args.dir.join("previews").display()
        )?;
        for p in &previews {
            writeln!(text, "- `{}`: {}", p.file, p.caption)?;
        }
    }
    emit(&text)
}

/// Writes the report to stdout; a closed pipe (`| head`) is not an error.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        dataset::shards::write_cloud_batch_npy(&path, &refs).unwrap();
        let h = read_shard_header(&path).unwrap();
        assert_eq!((h.rows, h.points), (3, 5));
        assert_eq!(read_shard_row(&path, &h, 2).unwrap(), clouds[2]);
        let e = read_shard_row(&path, &h, 3).unwrap_err().to_string();
        assert!(e.contains("row 3 requested, the shard has 3"), "{e}");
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
        assert!(
            read_shard_header(&path)
                .unwrap_err()
                .to_string()
                .contains("float32")
        );
    }
}
