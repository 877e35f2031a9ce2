//! `cargo xtask build-dataset`: a shape-completion dataset of partial/complete
//! pairs from procedural table-top scenes or real YCB-Video or BOP scenes, in the layout of
//! `dataset::build` (shards + `manifest.json`), resumable, optionally one piece of a
//! build split across machines; and `cargo xtask merge-dataset`, which joins the pieces.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use dataset::build::{BuildConfig, BuildOptions, Piece, Source, build_dataset_with};
use dataset::merge::merge_pieces;
use dataset::pairs::{PairConfig, PairFrame};
use dataset::skips::{RejectedCounts, SkipPolicy, SkipRecord, count_by_kind};
use dataset::synthetic::{SceneConfig, SensorModel};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Clone, Copy, ValueEnum)]
enum FrameArg {
    Canonical,
    Camera,
    Both,
}

#[derive(Args)]
#[command(
    group(clap::ArgGroup::new("source").required(true).multiple(false)),
    after_help = "Example:\n  cargo xtask build-dataset --out data/synth --procedural --scenes 20 --frames 50\n\n\
Each scene: 3–6 objects (procedural, or --models meshes) dropped with rapier onto a table\n\
until they settle, a camera arc of --frames frames rendered\n\
with a structured-light sensor model (YCB-Video intrinsics, 640×480); every --every-th\n\
frame is written in the YCB-Video layout under DIR/frames and cut into 2048-point pairs.\n\
With --ycb-video ROOT instead, real frames 1, 1+K, ... of ROOT/data/NNNN are cut; with\n\
--bop SPLIT_DIR (e.g. ycbv/test), every K-th annotated image of its first --scenes scenes,\n\
one pair per instance, with the models of SPLIT_DIR/../models (or --bop-models DIR).\n\
Killed builds resume: run the same command again (same flags) and completed shards are kept\n\
(each checked against the size and CRC-32 recorded when it was written; a damaged one is built\n\
again). DIR/build-params.json records the flags; a run with others is refused (--force rebuilds).\n\n\
Bad input (a missing or corrupt frame file, a MAT file without an expected field, a label\n\
image of another size than the depth image, a model that fails to load, a BOP image with a\n\
missing or corrupt depth or mask PNG, a BOP JSON file that does not parse or lacks a field)\n\
is skipped, listed\n\
in manifest.json's \"skipped\" and summarised at the end; --strict makes it an error.\n\n\
On a cluster, job I of a K-job array runs with --shard-index I --num-shards K: it builds\n\
scenes s with s % K == I and writes DIR/manifest.piece-I-of-K.json; then\n\
`cargo xtask merge-dataset --out DIR [PIECE_DIR...]` writes the manifest.json of the whole build."
)]
pub struct BuildDatasetArgs {
    /// Output directory (created if needed).
    #[arg(long)]
    out: PathBuf,
    /// Source: procedural table-top scenes rendered with the sensor model.
    #[arg(long, group = "source")]
    procedural: bool,
    /// Source: synthetic scenes of the meshes in DIR (one subdirectory per object holding
    /// `textured.obj` or another OBJ/PLY/STL, metres; `textured_vhacd.stl` if present is the
    /// collision shape), e.g. ../shared/data/ycb. Class index = 1 + position in name order.
    #[arg(long, value_name = "DIR", group = "source")]
    models: Option<PathBuf>,
    /// Source: a YCB-Video root (ROOT/data/NNNN/ frames, ROOT/models/<class>/points.xyz);
    /// the first --scenes scene directories in name order are used.
    #[arg(long, value_name = "ROOT", group = "source")]
    ycb_video: Option<PathBuf>,
    /// Source: a BOP split directory (e.g. ycbv/test: SPLIT_DIR/NNNNNN/scene_gt.json,
    /// depth/, mask_visib/); the first --scenes scene directories in name order are used,
    /// and every --every-th annotated image id of each. Samples are named obj_XXXXXX
    /// (class index = obj_id) and carry BOP's visib_fract.
    #[arg(long, value_name = "SPLIT_DIR", group = "source")]
    bop: Option<PathBuf>,
    /// BOP models directory (obj_XXXXXX.ply in mm, models_info.json); default
    /// SPLIT_DIR/../models, where BOP puts it.
    #[arg(long, value_name = "DIR", requires = "bop")]
    bop_models: Option<PathBuf>,
    /// Number of scenes (one shard each).
    #[arg(long)]
    scenes: usize,
    /// Frames of each procedural scene's camera trajectory.
    #[arg(long, default_value_t = 50)]
    frames: u32,
    /// Use every K-th frame (the paper: 5).
    #[arg(long, default_value_t = 5)]
    every: u32,
    /// Frame of the stored pairs: object frame, camera frame, or both.
    #[arg(long, value_enum, default_value_t = FrameArg::Both)]
    frame: FrameArg,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scenes built in parallel (the output does not depend on it); `--threads` is the same
    /// flag, by the name the other commands use.
    #[arg(long, visible_alias = "threads", default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    jobs: usize,
    /// Only these objects (comma-separated names: procedural families, model subdirectory
    /// names, YCB-Video class names, or BOP obj_XXXXXX).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    objects: Vec<String>,
    /// Skip objects whose mask touches the image border (counted in the manifest's
    /// "rejected" as off_image): the camera saw only the piece inside its frame.
    #[arg(long)]
    skip_off_image: bool,
    /// Stop at the first bad input (exit non-zero) instead of skipping it.
    #[arg(long)]
    strict: bool,
    /// Remove a build of other parameters found in --out (its shards, frames, manifests and
    /// build-params.json; nothing else) and build afresh, instead of refusing to resume it.
    #[arg(long)]
    force: bool,
    /// Build only piece I of --num-shards K: scenes s with s % K == I.
    #[arg(long, value_name = "I", requires = "num_shards")]
    shard_index: Option<usize>,
    /// Number of pieces the build is split into (cluster jobs).
    #[arg(long, value_name = "K", requires = "shard_index")]
    num_shards: Option<usize>,
    /// Print one JSON object (manifest path, counts, skips, rejections, timing) instead of
    /// the manifest path.
    #[arg(long)]
    json: bool,
}

pub fn run(args: BuildDatasetArgs) -> anyhow::Result<()> {
    // clap's `requires` does not see through the `source` group, so check here.
    if args.bop_models.is_some() && args.bop.is_none() {
        anyhow::bail!(
            "--bop-models DIR needs --bop SPLIT_DIR (it names the models of a BOP split)"
        );
    }
    let max_jobs = crate::output::MAX_THREADS;
    if args.jobs == 0 || args.jobs > max_jobs {
        anyhow::bail!(
            "--jobs {}: expected 1 to {max_jobs} worker threads",
            args.jobs
        );
    }
    // The split and the scene list are allocated up front: a mistyped count must not
    // exhaust memory before the first scene.
    for (flag, value, limit) in [
        ("--scenes", args.scenes as u64, 100_000u64),
        ("--frames", u64::from(args.frames), 10_000),
        ("--every", u64::from(args.every), 10_000),
    ] {
        if value > limit {
            anyhow::bail!("{flag} {value}: expected at most {limit}");
        }
    }
    let variants = match args.frame {
        FrameArg::Canonical => vec![PairFrame::Canonical],
        FrameArg::Camera => vec![PairFrame::Camera],
        FrameArg::Both => vec![PairFrame::Canonical, PairFrame::Camera],
    };
    let config = BuildConfig {
        out: args.out.clone(),
        source: match (&args.ycb_video, &args.models, &args.bop) {
            (Some(root), _, _) => Source::YcbVideo { root: root.clone() },
            (None, Some(dir), _) => Source::Models { dir: dir.clone() },
            (None, None, Some(split_dir)) => Source::Bop {
                split_dir: split_dir.clone(),
                models_dir: args
                    .bop_models
                    .clone()
                    .unwrap_or_else(|| split_dir.join("..").join("models")),
            },
            (None, None, None) => Source::Procedural,
        },
        scenes: args.scenes,
        every: args.every,
        variants,
        seed: args.seed,
        pair: PairConfig {
            skip_off_image: args.skip_off_image,
            ..PairConfig::default()
        },
        scene: SceneConfig {
            frames: args.frames,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        objects: args.objects.clone(),
        jobs: args.jobs,
    };
    let piece = match (args.shard_index, args.num_shards) {
        (Some(i), Some(k)) => {
            Some(Piece::new(i, k).with_context(|| format!("--shard-index {i} --num-shards {k}"))?)
        }
        _ => None,
    };
    let options = BuildOptions {
        skip_policy: if args.strict {
            SkipPolicy::Strict
        } else {
            SkipPolicy::Skip
        },
        piece,
        force: args.force,
    };
    let scenes_here = (0..args.scenes)
        .filter(|&s| piece.is_none_or(|p| p.contains(s)))
        .count();
    let bar = ProgressBar::new(scenes_here as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} scenes {elapsed_precise}")
            .expect("static progress template is valid"),
    );
    bar.set_prefix("build-dataset");
    let start = Instant::now();
    let report = build_dataset_with(&config, &options, &|| bar.inc(1))
        .with_context(|| format!("building the dataset in {}", args.out.display()))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "{} samples in {} shards ({} built, {} already complete) in {secs:.1} s; \
         {:.1} pairs/s built{}",
        report.samples,
        report.shards_built + report.shards_skipped,
        report.shards_built,
        report.shards_skipped,
        report.samples_built as f64 / secs.max(1e-9),
        peak_rss_text(),
    );
    print_skips(&report.skipped, &report.rejected);
    for r in &report.repaired {
        eprintln!(
            "warning: shard {} did not match its record ({}); built it again",
            r.shard, r.reason
        );
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if args.json {
        let summary = serde_json::json!({
            "manifest": report.manifest,
            "samples": report.samples,
            "samples_built": report.samples_built,
            "shards": report.shards_built + report.shards_skipped,
            "shards_built": report.shards_built,
            "shards_already_complete": report.shards_skipped,
            "shards_repaired": report.repaired,
            "seconds": secs,
            "pairs_per_s": report.samples_built as f64 / secs.max(1e-9),
            "peak_rss_mb": peak_rss_mib(),
            "skipped": skips_json(&report.skipped),
            "rejected": report.rejected,
            "warnings": report.warnings,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{}", report.manifest.display());
    }
    Ok(())
}

/// `{count, by_kind: {KIND: n}, first: [record...]}` of the skipped inputs; the full list is
/// in the manifest.
fn skips_json(skipped: &[SkipRecord]) -> serde_json::Value {
    let by_kind: serde_json::Map<String, serde_json::Value> = count_by_kind(skipped)
        .into_iter()
        .map(|(kind, n)| (kind.name().to_owned(), n.into()))
        .collect();
    serde_json::json!({
        "count": skipped.len(),
        "by_kind": by_kind,
        "first": &skipped[..skipped.len().min(SKIPS_SHOWN)],
    })
}

#[derive(Args)]
#[command(after_help = "Examples:\n  \
  cargo xtask merge-dataset --out data/synth             # jobs shared one --out\n  \
  cargo xtask merge-dataset --out data/synth job0 job1 job2  # one --out per job\n\n\
Checks that the pieces are all K pieces of one build (same parameters, each scene once),\n\
copies their shards and frames into --out, and writes the manifest.json that one\n\
uninterrupted build would have written, byte for byte.")]
pub struct MergeDatasetArgs {
    /// Dataset directory to write manifest.json (and copied shards) into.
    #[arg(long)]
    out: PathBuf,
    /// Directories holding manifest.piece-I-of-K.json files; default: --out itself.
    #[arg(value_name = "PIECE_DIR")]
    pieces: Vec<PathBuf>,
    /// Print one JSON object (manifest path, counts, skips) instead of the manifest path.
    #[arg(long)]
    json: bool,
}

pub fn run_merge(args: MergeDatasetArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let report = merge_pieces(&args.out, &args.pieces)
        .with_context(|| format!("merging dataset pieces into {}", args.out.display()))?;
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "{} pieces merged: {} samples in {} shards, {} files copied in {secs:.1} s",
        report.pieces, report.samples, report.shards, report.files_copied,
    );
    let manifest = dataset::manifest::Manifest::read(&report.manifest)?;
    print_skips(&manifest.skipped, &manifest.rejected);
    if args.json {
        let summary = serde_json::json!({
            "manifest": report.manifest,
            "pieces": report.pieces,
            "samples": report.samples,
            "shards": report.shards,
            "files_copied": report.files_copied,
            "seconds": secs,
            "skipped": skips_json(&manifest.skipped),
            "rejected": manifest.rejected,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{}", report.manifest.display());
    }
    Ok(())
}

/// How many first skips are printed in full.
const SKIPS_SHOWN: usize = 5;

fn print_skips(skipped: &[SkipRecord], rejected: &RejectedCounts) {
    if !skipped.is_empty() {
        let kinds: Vec<String> = count_by_kind(skipped)
            .into_iter()
            .map(|(kind, n)| format!("{} {n}", kind.name()))
            .collect();
        eprintln!(
            "skipped {} bad inputs ({}); listed in the manifest's \"skipped\":",
            skipped.len(),
            kinds.join(", ")
        );
        for s in skipped.iter().take(SKIPS_SHOWN) {
            eprintln!("  {}", s.describe());
        }
        if skipped.len() > SKIPS_SHOWN {
            eprintln!("  ... and {} more", skipped.len() - SKIPS_SHOWN);
        }
    }
    if rejected.total() > 0 {
        eprintln!(
            "rejected {} objects by the pair thresholds (too few points {}, no model {}, off \
             the image {}); not errors, counted in the manifest's \"rejected\"",
            rejected.total(),
            rejected.too_few_points,
            rejected.no_model,
            rejected.off_image
        );
    }
}

/// The kernel's high-water mark of this process's resident memory, MiB; `None` where it
/// does not say (not Linux).
fn peak_rss_mib() -> Option<f64> {
    crate::output::vm_hwm_mb().ok()
}

/// `; peak RSS N MiB`, or nothing where the kernel does not say.
fn peak_rss_text() -> String {
    peak_rss_mib().map_or(String::new(), |mib| format!("; peak RSS {mib:.1} MiB"))
}
