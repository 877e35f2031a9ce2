//! `cargo xtask complete`: completes one partial cloud file (metres) with a trained checkpoint
//! and writes the completion (metres), through `completion::complete_cloud`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use completion::{CompletionNet, InferenceSettings, complete_cloud};
use nn::Par;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask complete --checkpoint runs/cpu/checkpoint.safetensors --input partial.ply --output full.ply\n\n\
The partial cloud is in metres (PLY, PCD, NPY, XYZ, ...). Its normalisation is estimated from\n\
the partial with the complete/partial scale ratio and offset measured on the training set\n\
(stored in the checkpoint), and the completion is mapped back to metres with it."
)]
pub struct CompleteArgs {
    /// Trained checkpoint (`RUN/checkpoint.safetensors`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Partial cloud, metres.
    #[arg(long)]
    input: PathBuf,
    /// Output cloud, metres (format from the extension).
    #[arg(long)]
    output: PathBuf,
    /// Seeds the input resampling and the decoder's seed points.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

pub fn run(args: CompleteArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let (net, meta) = CompletionNet::load(&args.checkpoint, Par::rayon(args.threads))
        .with_context(|| format!("loading checkpoint {}", args.checkpoint.display()))?;
    let settings = InferenceSettings::from_metadata(&meta, &args.checkpoint)?;
    let partial = cloud::io::read_point_cloud(&args.input)
        .with_context(|| format!("reading {}", args.input.display()))?;
    if let Some(i) = partial
        .points()
        .iter()
        .position(|p| p.coords.iter().any(|c| !c.is_finite()))
    {
        bail!(
            "{}: point {i} has a non-finite coordinate ({:?}); completion needs finite points",
            args.input.display(),
            partial.points()[i]
        );
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the worker threads")?;
    let completed = pool
        .install(|| complete_cloud(&net, &settings, &partial, args.seed))
        .with_context(|| format!("completing {}", args.input.display()))?;
    cloud::io::write_point_cloud(&args.output, &completed)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{} points ({}) → {} points ({}), metres",
        partial.len(),
        args.input.display(),
        completed.len(),
        args.output.display()
    );
    Ok(())
}
