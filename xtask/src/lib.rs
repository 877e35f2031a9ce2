//! The transsc-rs driver behind `cargo xtask <command>`, as a library so that
//! workspace tests (`tests/demo.rs`) can run a command in-process.
//!
//! Like ripgrep's binary crate, this only parses flags, calls the library crates
//! and prints; the science lives in `crates/`. It is not an API for other
//! programs: use the crates. Errors carry context (anyhow); results go to
//! stdout, progress and diagnostics to stderr. All lengths are metres and all
//! angles radians.

pub mod cmd_ablation;
pub mod cmd_bench_completion;
pub mod cmd_bench_pipeline;
pub mod cmd_build_dataset;
pub mod cmd_compare_runs;
pub mod cmd_complete;
pub mod cmd_dataset_stats;
pub mod cmd_demo;
pub mod cmd_eval_completion;
pub mod cmd_eval_grasp;
pub mod cmd_export_model;
pub mod cmd_grasp_dataset;
pub mod cmd_grasps;
pub mod cmd_metrics;
pub mod cmd_pool_demos;
pub mod cmd_sim_grasp;
pub mod cmd_train;
pub mod cmd_train_grasp;
pub mod flag_errors;
pub mod input;
pub mod output;
pub mod progress;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "cargo xtask",
    about = "transsc-rs: shape completion and grasp evaluation on the CPU",
    long_about = "transsc-rs: shape completion and grasp evaluation on the CPU.\n\n\
                  All lengths are metres and all angles radians, in files and in output.",
    version
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Time a TransSC training step and inference and measure peak memory (paper sizes).
    BenchCompletion(cmd_bench_completion::BenchCompletionArgs),
    /// Time one partial cloud → completion → 1000 ranked grasps, per stage (goal ≤ 0.5 s).
    BenchPipeline(cmd_bench_pipeline::BenchPipelineArgs),
    /// Build a dataset of partial/complete pairs from procedural, mesh-model or YCB-Video scenes.
    BuildDataset(cmd_build_dataset::BuildDatasetArgs),
    /// Summarise a built dataset (counts, occlusion, point quantiles) and draw PNG previews.
    DatasetStats(cmd_dataset_stats::DatasetStatsArgs),
    /// Merge the pieces of a build split with --shard-index/--num-shards into one manifest.
    MergeDataset(cmd_build_dataset::MergeDatasetArgs),
    /// The main job end to end: dataset, completion, grasps, simulated trials, report + MCAP.
    Demo(cmd_demo::DemoArgs),
    /// Pool several `demo` runs (one per seed): trials, the completion's gain and its interval.
    PoolDemos(cmd_pool_demos::PoolDemosArgs),
    /// Compare two point-cloud files: Chamfer (L2 and L1), EMD and F-score.
    Metrics(cmd_metrics::MetricsArgs),
    /// Train a completion network on a dataset directory (resumable).
    Train(cmd_train::TrainArgs),
    /// Validation curves of training runs side by side (PNG + markdown table).
    CompareRuns(cmd_compare_runs::CompareRunsArgs),
    /// Per-object EMD and CD of checkpoints on the test split, beside the Oracle.
    EvalCompletion(cmd_eval_completion::EvalArgs),
    /// Write a training checkpoint's weights alone (no optimiser state): the file to ship.
    ExportModel(cmd_export_model::ExportModelArgs),
    /// Complete a partial cloud (file or ROS 2 MCAP bag, metres) with a trained checkpoint.
    Complete(cmd_complete::CompleteArgs),
    /// Train and evaluate the paper's encoder, seed or surface ablation.
    Ablation(cmd_ablation::AblationArgs),
    /// Label sampled grasps on meshes analytically and store the points between the fingers.
    GraspDataset(cmd_grasp_dataset::GraspDatasetArgs),
    /// Train the PointNetGPD grasp classifier on a grasp dataset (resumable).
    TrainGrasp(cmd_train_grasp::TrainGraspArgs),
    /// Propose grasps on a cloud with GPG, score them and print or write the top K.
    Grasps(cmd_grasps::GraspsArgs),
    /// Physical grasp trials of one object in rapier: approach, close, lift, shake.
    SimGrasp(cmd_sim_grasp::SimGraspArgs),
    /// The paper's grasp experiments in simulation: GraspIt!-style errors and success with/without completion.
    EvalGrasp(cmd_eval_grasp::EvalGraspArgs),
}

/// Runs one parsed command.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::BenchCompletion(args) => cmd_bench_completion::run(args),
        Command::BenchPipeline(args) => cmd_bench_pipeline::run(args),
        Command::BuildDataset(args) => cmd_build_dataset::run(args),
        Command::DatasetStats(args) => cmd_dataset_stats::run(args),
        Command::MergeDataset(args) => cmd_build_dataset::run_merge(args),
        Command::Demo(args) => cmd_demo::run(args),
        Command::PoolDemos(args) => cmd_pool_demos::run(args),
        Command::Metrics(args) => cmd_metrics::run(args),
        Command::Train(args) => cmd_train::run(args),
        Command::CompareRuns(args) => cmd_compare_runs::run(args),
        Command::EvalCompletion(args) => cmd_eval_completion::run(args),
        Command::ExportModel(args) => cmd_export_model::run(args),
        Command::Complete(args) => cmd_complete::run(args),
        Command::Ablation(args) => cmd_ablation::run(args),
        Command::GraspDataset(args) => cmd_grasp_dataset::run(args),
        Command::TrainGrasp(args) => cmd_train_grasp::run(args),
        Command::Grasps(args) => cmd_grasps::run(args),
        Command::SimGrasp(args) => cmd_sim_grasp::run(args),
        Command::EvalGrasp(args) => cmd_eval_grasp::run(args),
    }
}

/// Parses `args` (the first is the program name) and runs the command; what
/// `cargo xtask ...` does, minus printing the error.
pub fn run_from_args<I, T>(args: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::try_parse_from(args)?;
    dispatch(cli.command)
}
