//! `cargo xtask eval-completion`: the paper's Tables I and II (per-object EMD and CD on the test
//! split) for several checkpoints side by side, plus the Oracle row; the science is
//! `eval::completion_eval`, whose module docs give the conventions.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;
use eval::completion_eval::{
    CompletionEvalConfig, ObjectScores, evaluate_completion, render_tables,
};

use crate::output::worker_pool;
use crate::progress::StageBars;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask eval-completion --data datasets/proc --checkpoint runs/a/checkpoint.safetensors runs/b/checkpoint.safetensors\n\n\
EMD: mean unsquared matched distance (auction); CD: CD-L2 (sum of both mean squared\n\
nearest distances). Normalised units (each complete object in the unit ball): metres =\n\
EMD × scale, m² = CD × scale². The table shows EMD ×10² and CD ×10³; --json is unscaled:\n\
{\"models\": {NAME: {OBJECT: {\"emd\", \"cd\", \"n\"}}}}."
)]
pub struct EvalArgs {
    /// Dataset directory; its `test` split is evaluated.
    #[arg(long)]
    data: PathBuf,
    /// Checkpoints to compare.
    #[arg(long, num_args = 1.., required = true)]
    checkpoint: Vec<PathBuf>,
    /// Model names, one per checkpoint (default: the checkpoint's parent directory name, or its
    /// file stem).
    #[arg(long, num_args = 1..)]
    name: Vec<String>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
    /// EMD auction accuracy, normalised units.
    #[arg(long, default_value_t = 1e-3)]
    epsilon: f32,
    /// Evaluate only the first N test samples (0: all).
    #[arg(long, default_value_t = 0)]
    max_samples: usize,
    /// Write PNG renders (input | output | ground truth) of the first --render-count samples
    /// of each model here.
    #[arg(long)]
    renders: Option<PathBuf>,
    #[arg(long, default_value_t = 4)]
    render_count: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Score every row at the dataset's cloud size (2048), densifying a smaller network
    /// output with further decoder draws, as the paper reports.
    #[arg(long)]
    dense: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let config = CompletionEvalConfig {
        data: args.data.clone(),
        checkpoints: args.checkpoint.clone(),
        names: args.name.clone(),
        epsilon: args.epsilon,
        max_samples: args.max_samples,
        renders: args.renders.clone().map(|d| (d, args.render_count)),
        threads: args.threads,
        dense: args.dense,
    };
    config.check()?;
    let pool = worker_pool(args.threads)?;
    let bars = StageBars::evaluation().shown(!args.json);
    let result = pool.install(|| evaluate_completion(&config, &bars))?;
    if args.json {
        let map: BTreeMap<&str, &ObjectScores> =
            result.models.iter().map(|(n, s)| (n.as_str(), s)).collect();
        println!("{}", serde_json::json!({ "models": map }));
    } else {
        println!(
            "{} test samples of {}\n",
            result.samples,
            args.data.display()
        );
        print!("{}", render_tables(&result.models, result.mean_scale_m));
    }
    Ok(())
}
