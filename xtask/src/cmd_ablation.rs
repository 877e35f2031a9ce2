//! `cargo xtask ablation encoder|seeds|surfaces` (`eval::ablation`): trains each variant of one of the paper's
//! ablations briefly from the same config and data, evaluates it on the test split, and prints
//! our numbers beside the paper's (Tables III, IV, V of TransSC.tex).
//!
//! Our rows are measured on whatever dataset is given (procedural objects unless YCB-Video is
//! used) after a short run, so they show the direction of an effect, not the paper's values.
//! Mug and bleach cleanser are matched by name (`mug`; `bleach` or the procedural `bottle`).

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use eval::ablation::{AblationConfig, Study as StudyKind, render, run_ablation};

use crate::progress::{BarProgress, StageBars};

#[derive(Clone, Copy, ValueEnum)]
pub enum Study {
    /// Table III: MLP, CMLP, MSF, TMLP encoders.
    Encoder,
    /// Table IV: seed samplers.
    Seeds,
    /// Table V: 4, 8, 16, 32 surfaces.
    Surfaces,
}

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask ablation surfaces --data datasets/proc --config configs/cpu.toml --out runs/ablation --max-steps 2000\n\n\
Each variant trains into OUT/<study>-<variant>/ (resumed if already there) and is\n\
evaluated on the test split. Variants this build does not know are listed as skipped."
)]
pub struct AblationArgs {
    #[arg(value_enum)]
    study: Study,
    #[arg(long)]
    data: PathBuf,
    #[arg(long)]
    config: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Steps per variant (overrides the config).
    #[arg(long)]
    max_steps: Option<u64>,
    /// Evaluate only the first N test samples (0: all).
    #[arg(long, default_value_t = 0)]
    max_samples: usize,
    /// Print one JSON object instead of the table: `{"study", "variants": {NAME: {OBJECT:
    /// {"emd", "cd", "n"}} or null when skipped}}`, normalised units, unscaled.
    #[arg(long)]
    json: bool,
}

pub fn run(args: AblationArgs) -> anyhow::Result<()> {
    let study = match args.study {
        Study::Encoder => StudyKind::Encoder,
        Study::Seeds => StudyKind::Seeds,
        Study::Surfaces => StudyKind::Surfaces,
    };
    let config = AblationConfig {
        study,
        data: args.data.clone(),
        config: args.config.clone(),
        out: args.out.clone(),
        max_steps: args.max_steps,
        max_samples: args.max_samples,
    };
    let results = run_ablation(
        &config,
        &mut BarProgress::default(),
        &StageBars::evaluation(),
    )?;
    if args.json {
        let variants: serde_json::Map<String, serde_json::Value> = results
            .iter()
            .map(|(name, scores)| Ok((name.clone(), serde_json::to_value(scores)?)))
            .collect::<anyhow::Result<_>>()?;
        println!(
            "{}",
            serde_json::json!({ "study": study.name(), "variants": variants })
        );
    } else {
        print!("{}", render(study, &results));
    }
    Ok(())
}
