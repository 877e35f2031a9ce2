//! `cargo xtask compare-runs`: the validation curves of several training runs side by side.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use eval::plot_runs::{RunCurve, write_run_comparison};

#[derive(Args)]
#[command(after_help = "Example:\n  \
cargo xtask compare-runs --run ours=runs/cmp-ours --run pytorch=runs/cmp-torch \\\n    \
--out docs/figures/learning-ours-vs-pytorch\n\n\
Each RUN directory holds a log.jsonl with {step, val_emd} lines (`cargo xtask train`,\n\
tools/train_pytorch.py). Writes OUT.png (validation EMD against the step, one colour per run)\n\
and OUT.md (the colours, the axis ranges and every validation in a table).")]
pub struct CompareRunsArgs {
    /// A run: NAME=DIR (DIR/log.jsonl); 1 to 6 of them.
    #[arg(long = "run", value_name = "NAME=DIR", required = true)]
    runs: Vec<String>,
    /// Output path without extension: OUT.png and OUT.md are written.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: CompareRunsArgs) -> anyhow::Result<()> {
    let mut curves = Vec::new();
    for spec in &args.runs {
        let Some((name, dir)) = spec.split_once('=') else {
            bail!("--run {spec}: expected NAME=DIR");
        };
        if name.is_empty() || name.contains('|') {
            bail!("--run {spec}: the name must be non-empty and hold no `|`");
        }
        curves.push(RunCurve::read(name, &PathBuf::from(dir).join("log.jsonl"))?);
    }
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let png = args.out.with_extension("png");
    let md = args.out.with_extension("md");
    write_run_comparison(&curves, &png, &md)?;
    for c in &curves {
        let (step, emd) = c
            .points
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .copied()
            .unwrap_or_default();
        let last = c.points.last().copied().unwrap_or_default();
        println!(
            "{}: best validation EMD {emd:.4} at step {step}; last {:.4} at step {}",
            c.name, last.1, last.0
        );
    }
    println!("wrote {} and {}", png.display(), md.display());
    Ok(())
}
