//! `cargo xtask <command>`: the transsc-rs driver.
//!
//! Like ripgrep's binary crate, this only parses flags, calls the library crates
//! and prints; the science lives in `crates/`. Errors carry context (anyhow) and
//! end the process with a non-zero status; results go to stdout, progress and
//! diagnostics to stderr.

mod cmd_bench_completion;
mod cmd_build_dataset;
mod cmd_demo;
mod cmd_metrics;
mod output;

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
    /// Build a dataset of partial/complete pairs from procedural scenes.
    BuildDataset(cmd_build_dataset::BuildDatasetArgs),
    /// Run the main job end to end on procedural objects and print what it measured.
    Demo(cmd_demo::DemoArgs),
    /// Compare two point-cloud files: Chamfer (L2 and L1), EMD and F-score.
    Metrics(cmd_metrics::MetricsArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::BenchCompletion(args) => cmd_bench_completion::run(args),
        Command::BuildDataset(args) => cmd_build_dataset::run(args),
        Command::Demo(args) => cmd_demo::run(args),
        Command::Metrics(args) => cmd_metrics::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
