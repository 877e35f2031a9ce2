//! `cargo xtask export-model`: a training checkpoint (weights + Adam's moments, resumable)
//! → a weights-only model file, about a third of the size, that `complete`, `eval-*`,
//! `demo` and `bench-pipeline` load the same way. The header keeps the network
//! configuration, the inference settings and the training metadata (`train.*`), and adds
//! `export.source` and `export.training_step`; the optimiser's step count is dropped with
//! its moments, so the file cannot be resumed from by mistake, and so is the path of the
//! run's validation set (`train.validation_data`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use completion::CompletionNet;
use nn::Par;

/// Metadata key of the optimiser step in training checkpoints.
const OPTIMIZER_STEP_KEY: &str = "optimizer.step";

#[derive(Args)]
#[command(after_help = "Example:\n  \
cargo xtask export-model --checkpoint runs/cpu/checkpoint.safetensors --out models/transsc-cpu.safetensors\n\n\
Reads the checkpoint, checks it loads as the network its header describes, and writes the\n\
weights alone (temp file, then rename). Prints the output's size in bytes.")]
pub struct ExportModelArgs {
    /// Training checkpoint (`train --out DIR` writes DIR/checkpoint.safetensors).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Model file to write.
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    json: bool,
}

pub fn run(args: ExportModelArgs) -> anyhow::Result<()> {
    // Through any spelling or link, not only the same string.
    crate::output::refuse_overwriting_input(&args.checkpoint, &args.out)
        .context("--out is the --checkpoint itself; write the model elsewhere")?;
    let (net, mut meta) = CompletionNet::load(&args.checkpoint, Par::Seq)
        .with_context(|| format!("loading checkpoint {}", args.checkpoint.display()))?;
    let step = meta.remove(OPTIMIZER_STEP_KEY);
    // Where the run's validation set lay matters to --resume only, and would tie the model's
    // bytes to that path.
    meta.remove(completion::train::VALIDATION_DATA_KEY);
    meta.insert(
        "export.source".into(),
        args.checkpoint.display().to_string(),
    );
    if let Some(step) = &step {
        meta.insert("export.training_step".into(), step.clone());
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    net.save(&args.out, Some(meta))
        .with_context(|| format!("writing {}", args.out.display()))?;
    let bytes = std::fs::metadata(&args.out)
        .with_context(|| format!("reading back {}", args.out.display()))?
        .len();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "out": args.out,
                "bytes": bytes,
                "parameters": net.store().num_params(),
                "training_step": step,
            })
        );
    } else {
        println!(
            "{}: {bytes} bytes, {} parameters (training step {})",
            args.out.display(),
            net.store().num_params(),
            step.as_deref().unwrap_or("unknown")
        );
    }
    Ok(())
}
