//! `cargo xtask train`: trains a completion network on a dataset directory
//! ([`completion::train`], which documents determinism, resuming and the files of a run), then
//! draws `RUN/loss.png` with `loss.md` (loss, validation EMD and learning rate against steps,
//! and their axis ranges).

use std::path::PathBuf;

use clap::Args;
use completion::train::{Overrides, TrainConfig, best_path, log_path, schedule_warning};
use serde_json::json;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask train --data datasets/proc --config configs/cpu.toml --out runs/cpu\n\n\
Flags override the config file. A killed run continues with the same command plus --resume\n\
(bit-identical to an uninterrupted run); --resume refuses a RUN whose configuration differs\n\
in anything but --max-steps/epochs. Coordinates are the dataset's unit-sphere-normalised ones."
)]
pub struct TrainArgs {
    /// Dataset directory (manifest.json + shards/), from `cargo xtask build-dataset`.
    #[arg(long)]
    data: PathBuf,
    /// Training configuration (TOML), e.g. configs/paper.toml.
    #[arg(long)]
    config: PathBuf,
    /// Architecture: transsc, atlasnet, msn, msn-fusion (the baselines use their own PointNet encoder unless --encoder is given).
    #[arg(long)]
    model: Option<String>,
    /// Encoder: mlp, cmlp, msf, tmlp.
    #[arg(long)]
    encoder: Option<String>,
    /// Decoder seed sampler: flat, spatial, gauss, zero.
    #[arg(long)]
    seeds: Option<String>,
    /// Decoder surfaces.
    #[arg(long)]
    surfaces: Option<usize>,
    /// Stop after this many steps in total.
    #[arg(long)]
    max_steps: Option<u64>,
    /// Run directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    resume: bool,
    /// Validate on this dataset (every sample, both splits) instead of the test split of
    /// --data: e.g. views of objects never trained on, so best.safetensors is the checkpoint
    /// that generalises best.
    #[arg(long, value_name = "DIR")]
    validation_data: Option<PathBuf>,
    /// Print one JSON object (steps, epochs, files written, last validation) at the end
    /// instead of two lines.
    #[arg(long)]
    json: bool,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let overrides = Overrides {
        model: args.model,
        encoder: args.encoder,
        seeds: args.seeds,
        surfaces: args.surfaces,
        max_steps: args.max_steps,
    };
    let config = TrainConfig::load(&args.config, &overrides)?;
    if let Some(steps) = args.max_steps
        && let Some(warning) = schedule_warning(&config.lr_schedule()?, steps)
    {
        eprintln!("warning: {}", warning.describe("--max-steps"));
    }
    let outcome = completion::train::train(
        &config,
        &args.data,
        args.validation_data.as_deref(),
        &args.out,
        args.resume,
        &mut crate::progress::BarProgress::default(),
    )?;
    crate::progress::write_loss_curve(&args.out)?;
    if args.json {
        let summary = json!({
            "steps": outcome.steps,
            "epochs": outcome.epochs_done,
            "checkpoint": outcome.checkpoint,
            "log": log_path(&args.out),
            "loss_png": args.out.join("loss.png"),
            "last_validation": outcome
                .last_validation
                .map(|(emd, cd)| json!({"val_emd": emd, "val_cd": cd})),
            "best_checkpoint": outcome.best.map(|_| best_path(&args.out)),
            "best_validation": outcome
                .best
                .map(|(step, emd)| json!({"step": step, "val_emd": emd})),
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "trained {} steps ({} epochs); checkpoint {}",
        outcome.steps,
        outcome.epochs_done,
        outcome.checkpoint.display()
    );
    if let Some((emd, cd)) = outcome.last_validation {
        println!("last validation: EMD {emd:.5}, CD-L2 {cd:.6} (normalised units)");
    }
    if let Some((step, emd)) = outcome.best {
        println!(
            "best validation: EMD {emd:.5} at step {step}; kept in {}",
            best_path(&args.out).display()
        );
    }
    Ok(())
}
