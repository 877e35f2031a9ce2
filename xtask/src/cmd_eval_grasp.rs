//! `cargo xtask eval-grasp`: the paper's grasp experiments in the simulator, on held-out
//! single-object views (`dataset::views`): the GraspIt!-style joint/pose errors of grasps
//! planned on Partial, Mirror, Ours (canonical and camera frame) and ground-truth meshes, and
//! grasp success with vs without completion for each gripper, with 95 % Wilson intervals.
//! See `grasp_eval` for the protocol.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;

use eval::grasp_experiments::{GraspExperiments, run_grasp_experiments};
use eval::grasp_report::write_report;

use crate::output::worker_pool;
use crate::progress::StageBars;

#[derive(Args, Clone)]
#[command(after_help = "Examples:\n  \
cargo xtask eval-grasp --checkpoint models/transsc-cpu.safetensors --views 2 --out datasets/eval-grasp\n  \
cargo xtask eval-grasp --models ../shared/data/ycb --objects 004_sugar_box,006_mustard_bottle --checkpoint CKPT\n\n\
GraspIt!-style (the paper's Table V): each method's cloud is meshed (alpha hull), antipodal\n\
grasps are planned on the mesh, and each is closed (approach + close, no lift) on that mesh and\n\
on the true one; joint error = mean |dq| of the driven joints (degrees), pose error = |d| of\n\
where the approach stopped (mm). With vs without completion: GPG grasps on the partial, the\n\
completed and the true cloud, ranked by the analytic score, the top K run through the full\n\
trial (lift, shake, hold) on the true object with each gripper; success rates with 95 % Wilson\n\
intervals. Writes OUT/eval.json, graspit.{md,csv}, success.{md,csv}, success.png and\n\
graspit_errors.png. Lengths in metres unless a column says mm.")]
pub struct EvalGraspArgs {
    /// Completion checkpoint for the Ours rows; without it only Partial, Mirror and the ground truth run.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Objects: the procedural families (the default).
    #[arg(long, conflicts_with = "models")]
    pub procedural: bool,
    /// Objects: the meshes in DIR (one subdirectory per object, as `build-dataset --models`).
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Only these objects (comma-separated names).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub objects: Vec<String>,
    /// Held-out views per object.
    #[arg(long, default_value_t = 2)]
    pub views: usize,
    /// GraspIt!-style: grasps planned per object (split over its views; the paper: 100).
    #[arg(long, default_value_t = 100)]
    pub grasps: usize,
    /// With/without completion: top-ranked grasps tried per view and source.
    #[arg(long, default_value_t = 10)]
    pub top: usize,
    /// Gripper of the GraspIt!-style experiment (the paper: a Barrett hand).
    #[arg(long, default_value = "barrett", value_parser = ["parallel", "three-finger", "barrett"])]
    pub graspit_gripper: String,
    /// Grippers of the with/without-completion experiment.
    #[arg(long, value_delimiter = ',', default_value = "parallel,three-finger")]
    pub grippers: Vec<String>,
    /// Which experiments to run.
    #[arg(long, value_delimiter = ',', default_value = "graspit,success", value_parser = ["graspit", "success"])]
    pub experiments: Vec<String>,
    /// With/without completion: also try views where the object, as it came to rest, cannot
    /// fit the gripper (the antipodal sampler finds no grasp on the true mesh within the
    /// opening that clears the table); by default they are counted apart, with the reason,
    /// and not tried.
    #[arg(long)]
    pub include_unfit: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Output directory.
    #[arg(long, default_value = "datasets/eval-grasp")]
    pub out: PathBuf,
    /// Print the report as one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: EvalGraspArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.views == 0 {
        bail!("--views must be at least 1");
    }
    let pool = worker_pool(args.threads)?;
    let config = GraspExperiments {
        checkpoint: args.checkpoint.clone(),
        models: args.models.clone(),
        objects: args.objects.clone(),
        views: args.views,
        grasps: args.grasps,
        top: args.top,
        graspit_gripper: args.graspit_gripper.clone(),
        grippers: args.grippers.clone(),
        experiments: args.experiments.clone(),
        include_unfit: args.include_unfit,
        seed: args.seed,
        threads: args.threads,
    };
    let bars =
        StageBars::new(|_| "{spinner} eval-grasp [{bar:20}] {pos}/{len} views {msg} {eta}".into());
    let report = pool.install(|| run_grasp_experiments(&config, &bars))?;
    write_report(&report, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json())?);
    } else {
        print!("{}", report.markdown());
        eprintln!(
            "wrote {}/{{eval.json,graspit.md,graspit.csv,success.md,success.csv,success.png,graspit_errors.png}}",
            args.out.display()
        );
    }
    Ok(())
}
