//! `cargo xtask <command>`: the transsc-rs driver.
//!
//! Like ripgrep's binary crate, this only parses flags, calls the library crates
//! and prints; the science lives in `crates/`. Errors carry context (anyhow) and
//! end the process with a non-zero status; results go to stdout, progress and
//! diagnostics to stderr.

mod cmd_ablation;
mod cmd_bench_completion;
mod cmd_bench_pipeline;
mod cmd_build_dataset;
mod cmd_complete;
mod cmd_dataset_stats;
mod cmd_demo;
mod cmd_eval_completion;
mod cmd_eval_grasp;
mod cmd_grasp_dataset;
mod cmd_grasps;
mod cmd_metrics;
mod cmd_sim_grasp;
mod cmd_train;
mod cmd_train_grasp;
mod grasp_eval;
mod grasp_eval_report;
mod grasp_scoring;
mod output;
mod plot;
mod plot_grasps;
mod train_config;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "cargo xtask",
    about = "transsc-rs: shape completion and grasp evaluation on the CPU",
    long_about = "transsc-rs: shape completion and grasp evaluation on the CPU.\n\n\
                  All lengths are metres and all angles radians, in files and in output.",
    version
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
    /// Run the main job end to end on procedural objects and print what it measured.
    Demo(cmd_demo::DemoArgs),
    /// Compare two point-cloud files: Chamfer (L2 and L1), EMD and F-score.
    Metrics(cmd_metrics::MetricsArgs),
    /// Train a completion network on a dataset directory (resumable).
    Train(cmd_train::TrainArgs),
    /// Per-object EMD and CD of checkpoints on the test split, beside the Oracle.
    EvalCompletion(cmd_eval_completion::EvalArgs),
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

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::BenchCompletion(args) => cmd_bench_completion::run(args),
        Command::BenchPipeline(args) => cmd_bench_pipeline::run(args),
        Command::BuildDataset(args) => cmd_build_dataset::run(args),
        Command::DatasetStats(args) => cmd_dataset_stats::run(args),
        Command::MergeDataset(args) => cmd_build_dataset::run_merge(args),
        Command::Demo(args) => cmd_demo::run(args),
        Command::Metrics(args) => cmd_metrics::run(args),
        Command::Train(args) => cmd_train::run(args),
        Command::EvalCompletion(args) => cmd_eval_completion::run(args),
        Command::Complete(args) => cmd_complete::run(args),
        Command::Ablation(args) => cmd_ablation::run(args),
        Command::GraspDataset(args) => cmd_grasp_dataset::run(args),
        Command::TrainGrasp(args) => cmd_train_grasp::run(args),
        Command::Grasps(args) => cmd_grasps::run(args),
        Command::SimGrasp(args) => cmd_sim_grasp::run(args),
        Command::EvalGrasp(args) => cmd_eval_grasp::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
