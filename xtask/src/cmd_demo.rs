//! `cargo xtask demo`: the main job end to end, with the shipped checkpoint, on real scans
//! (`eval::demo`, whose module docs give the stages, frames and determinism): by default the
//! simplified YCB validation objects the repository ships (`datasets/ycb-val`, never trained
//! on), or the meshes in `--models DIR`; `--procedural` runs on the procedural objects.

use std::path::PathBuf;

use clap::Args;
use eval::demo::{DemoConfig, run_demo};
use eval::demo_report::{DemoReport, write_demo_report};

use crate::output::worker_pool;
use crate::progress::StageBars;

#[derive(Args, Clone)]
#[command(after_help = "Examples:\n  \
cargo xtask demo                              # the shipped real scans (datasets/ycb-val)\n  \
cargo xtask demo --procedural                 # the procedural objects\n  \
cargo xtask demo --quick                      # the smoke version (2 objects, 1 view)\n  \
cargo xtask demo --models ../shared/data/ycb --objects 004_sugar_box,006_mustard_bottle\n\n\
Builds a small held-out dataset, completes it with the checkpoint, proposes and scores GPG\n\
grasps on the partial, completed and true clouds of held-out views, runs the top K of each in\n\
the simulator with the parallel-jaw and the 3-finger gripper, and writes OUT/report.md (tables,\n\
PNG figures), OUT/demo.json and OUT/demo.mcap (open in Foxglove). Lengths in metres; EMD and\n\
CD of the dataset table in normalised units (complete object in the unit ball).")]
pub struct DemoArgs {
    /// Completion checkpoint (default: the shipped models/transsc-cpu.safetensors).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Objects: the meshes in DIR (one subdirectory per object, as `build-dataset --models`);
    /// default the simplified YCB validation scans in datasets/ycb-val.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Run on the procedural families instead of real scans.
    #[arg(long, conflicts_with = "models")]
    pub procedural: bool,
    /// Only these objects (comma-separated names; --quick defaults to the first two).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub objects: Vec<String>,
    /// The smoke version: two objects, one scene, one view, the top 4 grasps.
    #[arg(long)]
    pub quick: bool,
    /// Held-out grasp views per object (default 4; --quick 1).
    #[arg(long)]
    pub views: Option<usize>,
    /// Top-ranked grasps tried per view, source and gripper (default 10; --quick 4).
    #[arg(long)]
    pub top: Option<usize>,
    /// Scenes of the held-out dataset (default 4; --quick 1).
    #[arg(long)]
    pub scenes: Option<usize>,
    /// Seeds scenes, views, completion and grasps (training used 0; keep this apart).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Output directory.
    #[arg(long, default_value = "datasets/demo")]
    pub out: PathBuf,
    /// Print the results as one JSON object (demo.json) instead of the summary.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let pool = worker_pool(args.threads)?;
    let report = pool.install(|| demo(&args))?;
    let files = write_demo_report(&report, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json(&files))?);
    } else {
        print!("{}", report.summary());
        println!("\nreport: {}", args.out.join("report.md").display());
        println!("figures: {}", args.out.join("figures").display());
        println!("recording: {} (open in Foxglove)", report.mcap.display());
    }
    Ok(())
}

/// Runs every stage with progress bars; the report is written by the caller.
pub fn demo(args: &DemoArgs) -> anyhow::Result<DemoReport> {
    let config = DemoConfig {
        checkpoint: args.checkpoint.clone(),
        models: args.models.clone(),
        procedural: args.procedural,
        objects: args.objects.clone(),
        quick: args.quick,
        views: args.views,
        top: args.top,
        scenes: args.scenes,
        seed: args.seed,
        threads: args.threads,
        out: args.out.clone(),
    };
    let bars = StageBars::new(|what| {
        if what == "dataset" || what == "grasps" {
            format!("{{spinner}} demo: {what} [{{bar:20}}] {{pos}}/{{len}} {{msg}} {{elapsed}}")
        } else {
            format!("{what} {{bar:30}} {{pos}}/{{len}} [{{eta}}]")
        }
    });
    Ok(run_demo(&config, &bars)?)
}
