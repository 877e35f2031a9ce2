//! `cargo xtask dataset-stats DIR`: what a built dataset holds — sample counts
//! per object, split and frame variant, an occlusion histogram and point
//! quantiles — and PNG previews of a frame and of a few pairs
//! ([`dataset::stats::dataset_stats`] gathers them; this prints them).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use dataset::stats::{SplitCounts, VISIBLE_BINS, dataset_stats};
use serde_json::json;

use crate::output::MarkdownTable;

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

/// A visible-fraction bin's label, e.g. `0.3–0.4`.
fn bin_name(i: usize) -> String {
    format!(
        "{:.1}–{:.1}",
        i as f64 / VISIBLE_BINS as f64,
        (i + 1) as f64 / VISIBLE_BINS as f64
    )
}

fn count_table(first: &str, rows: &SplitCounts, cols: &[String]) -> String {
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

fn counts_json(rows: &SplitCounts, cols: &[String]) -> serde_json::Value {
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
    let stats = dataset_stats(&args.dir, args.previews)?;
    let (manifest, previews) = (&stats.manifest, &stats.previews);
    let cols = stats.split_columns();
    let mut text = String::new();
    let quantiles = stats.kept_point_quantiles();
    if args.json {
        let mut histogram: Vec<serde_json::Value> = (0..VISIBLE_BINS)
            .map(|i| {
                json!({
                    "bin": format!("{:.1}-{:.1}", i as f64 / 10.0, (i + 1) as f64 / 10.0),
                    "lower": i as f64 / VISIBLE_BINS as f64,
                    "upper": (i + 1) as f64 / VISIBLE_BINS as f64,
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
        for p in previews {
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
