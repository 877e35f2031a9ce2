//! `cargo xtask build-dataset`: a shape-completion dataset of partial/complete
//! pairs from procedural table-top scenes or real YCB-Video scenes, in the layout of
//! `dataset::build` (shards + `manifest.json`), resumable.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use dataset::build::{BuildConfig, Source, build_dataset};
use dataset::pairs::{PairConfig, PairFrame};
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
    after_help = "Example:\n  cargo xtask build-dataset --out data/synth --procedural --scenes 20 --frames 50\n\n\
Each scene: 3–6 procedural objects on a table, a camera arc of --frames frames rendered\n\
with a structured-light sensor model (YCB-Video intrinsics, 640×480); every --every-th\n\
frame is written in the YCB-Video layout under DIR/frames and cut into 2048-point pairs.\n\
With --ycb-video ROOT instead, real frames 1, 1+K, ... of ROOT/data/NNNN are cut.\n\
Killed builds resume: run the same command again (same flags) and completed shards are kept."
)]
pub struct BuildDatasetArgs {
    /// Output directory (created if needed).
    #[arg(long)]
    out: PathBuf,
    /// Source: procedural table-top scenes rendered with the sensor model.
    #[arg(
        long,
        required_unless_present = "ycb_video",
        conflicts_with = "ycb_video"
    )]
    procedural: bool,
    /// Source: a YCB-Video root (ROOT/data/NNNN/ frames, ROOT/models/<class>/points.xyz);
    /// the first --scenes scene directories in name order are used.
    #[arg(long, value_name = "ROOT")]
    ycb_video: Option<PathBuf>,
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
    /// Scenes built in parallel (the output does not depend on it).
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    jobs: usize,
}

pub fn run(args: BuildDatasetArgs) -> anyhow::Result<()> {
    let variants = match args.frame {
        FrameArg::Canonical => vec![PairFrame::Canonical],
        FrameArg::Camera => vec![PairFrame::Camera],
        FrameArg::Both => vec![PairFrame::Canonical, PairFrame::Camera],
    };
    let config = BuildConfig {
        out: args.out.clone(),
        source: match &args.ycb_video {
            Some(root) => Source::YcbVideo { root: root.clone() },
            None => Source::Procedural,
        },
        scenes: args.scenes,
        every: args.every,
        variants,
        seed: args.seed,
        pair: PairConfig::default(),
        scene: SceneConfig {
            frames: args.frames,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        jobs: args.jobs,
    };
    let bar = ProgressBar::new(args.scenes as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} scenes {elapsed_precise}")
            .expect("static progress template is valid"),
    );
    bar.set_prefix("build-dataset");
    let start = Instant::now();
    let report = build_dataset(&config, &|| bar.inc(1))
        .with_context(|| format!("building the dataset in {}", args.out.display()))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "{} samples in {} shards ({} built, {} already complete) in {secs:.1} s",
        report.samples,
        report.shards_built + report.shards_skipped,
        report.shards_built,
        report.shards_skipped
    );
    println!("{}", args.out.join("manifest.json").display());
    Ok(())
}
