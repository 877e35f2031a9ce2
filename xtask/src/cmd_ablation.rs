//! `cargo xtask ablation encoder|seeds|surfaces`: trains each variant of one of the paper's
//! ablations briefly from the same config and data, evaluates it on the test split, and prints
//! our numbers beside the paper's (Tables III, IV, V of TransSC.tex).
//!
//! Our rows are measured on whatever dataset is given (procedural objects unless YCB-Video is
//! used) after a short run, so they show the direction of an effect, not the paper's values.
//! Mug and bleach cleanser are matched by name (`mug`; `bleach` or the procedural `bottle`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use completion::train::{Overrides, TrainConfig};
use dataset::reader::DatasetReader;

use crate::output::{MarkdownTable, worker_pool};
use eval::completion_eval::{CD_SCALE, EMD_SCALE, ObjectScores, average, evaluate_checkpoint};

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

/// A paper value: (row label, EMD, CD) as printed (EMD ×10², CD ×10³).
type PaperCell = (&'static str, f64, f64);

// TransSC.tex, Table III ("Comparison of EMD and CD from different encoder structures"):
// (variant, mug EMD, mug CD, bleach cleanser EMD, bleach cleanser CD).
const PAPER_ENCODERS: [(&str, f64, f64, f64, f64); 4] = [
    ("mlp", 6.01, 2.15, 10.51, 6.88),
    ("cmlp", 3.69, 0.65, 8.10, 2.63),
    ("msf", 9.45, 13.80, 11.70, 13.89),
    ("tmlp", 3.69, 0.66, 6.70, 1.50),
];

// TransSC.tex, Table V ("Influence of different surface numbers in the decoder"), same layout.
// The paper's mug CD row (9.01 … 6.69) is copied as printed, though it is ten times its
// Table II value.
const PAPER_SURFACES: [(usize, f64, f64, f64, f64); 4] = [
    (4, 4.71, 9.01, 10.10, 3.69),
    (8, 3.94, 6.70, 7.82, 1.70),
    (16, 3.70, 6.61, 6.69, 1.51),
    (32, 3.61, 6.69, 5.94, 1.53),
];

// TransSC.tex, Table IV ("comparison of average EMD and CD from different point
// generators"): average EMD and CD. Our samplers: flat = U(0,1)², spatial = U(-1,1)³,
// gauss = N(0, 0.5²)³, zero.
const PAPER_SEEDS: [(&str, PaperCell); 4] = [
    ("flat", ("uniform 0:1", 5.94, 1.89)),
    ("spatial", ("uniform -1:1", 6.50, 2.42)),
    ("gauss", ("gaussian 0, 0.5", 6.15, 2.38)),
    ("zero", ("zero", 9.88, 6.17)),
];

fn find(
    scores: &ObjectScores,
    pred: impl Fn(&str) -> bool,
) -> Option<&eval::completion_eval::Score> {
    scores
        .iter()
        .find(|(k, _)| pred(&k.to_lowercase()))
        .map(|(_, v)| v)
}

fn cell(v: Option<f64>, scale: f64) -> String {
    v.map(|v| format!("{:.2}", v * scale))
        .unwrap_or_else(|| "–".into())
}

pub fn run(args: AblationArgs) -> anyhow::Result<()> {
    let base = TrainConfig::load(
        &args.config,
        &Overrides {
            max_steps: args.max_steps,
            ..Overrides::default()
        },
    )?;
    let variants: Vec<(String, Overrides)> = match args.study {
        Study::Encoder => PAPER_ENCODERS
            .iter()
            .map(|r| {
                let o = Overrides {
                    encoder: Some(r.0.into()),
                    ..Overrides::default()
                };
                (r.0.to_string(), o)
            })
            .collect(),
        Study::Seeds => PAPER_SEEDS
            .iter()
            .map(|r| {
                let o = Overrides {
                    seeds: Some(r.0.into()),
                    ..Overrides::default()
                };
                (r.0.to_string(), o)
            })
            .collect(),
        Study::Surfaces => PAPER_SURFACES
            .iter()
            .map(|r| {
                let o = Overrides {
                    surfaces: Some(r.0),
                    ..Overrides::default()
                };
                (r.0.to_string(), o)
            })
            .collect(),
    };
    let study = match args.study {
        Study::Encoder => "encoder",
        Study::Seeds => "seeds",
        Study::Surfaces => "surfaces",
    };
    let mut reader = DatasetReader::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let mut test = reader.split("test");
    if args.max_samples > 0 {
        test.truncate(args.max_samples);
    }
    if test.is_empty() {
        bail!("dataset {} has no `test` samples", args.data.display());
    }
    let mut results: Vec<(String, Option<ObjectScores>)> = Vec::new();
    for (name, o) in variants {
        let mut config = base.clone();
        if let Some(e) = o.encoder {
            config.model.encoder = e;
        }
        if let Some(s) = o.seeds {
            config.model.seeds = s;
        }
        if let Some(n) = o.surfaces {
            config.model.surfaces = n;
        }
        if let Err(e) = config.net_config() {
            eprintln!("{study} {name}: skipped ({:#})", anyhow::Error::from(e));
            results.push((name, None));
            continue;
        }
        let run_dir = args.out.join(format!("{study}-{name}"));
        let resume = completion::train::checkpoint_path(&run_dir).exists();
        eprintln!("{study} {name}: training into {}", run_dir.display());
        let outcome = completion::train::train(
            &config,
            &args.data,
            None,
            &run_dir,
            resume,
            &mut crate::progress::BarProgress::default(),
        )?;
        crate::progress::write_loss_curve(&run_dir)?;
        let pool = worker_pool(config.threads)?;
        let scores = pool.install(|| {
            evaluate_checkpoint(
                &outcome.checkpoint,
                &mut reader,
                &test,
                config.loss.epsilon,
                (config.threads, None),
                None,
                &crate::progress::StageBars::evaluation(),
            )
        })?;
        results.push((name, Some(scores)));
    }
    if args.json {
        let variants: serde_json::Map<String, serde_json::Value> = results
            .iter()
            .map(|(name, scores)| Ok((name.clone(), serde_json::to_value(scores)?)))
            .collect::<anyhow::Result<_>>()?;
        let study = match args.study {
            Study::Encoder => "encoder",
            Study::Seeds => "seeds",
            Study::Surfaces => "surfaces",
        };
        println!(
            "{}",
            serde_json::json!({ "study": study, "variants": variants })
        );
    } else {
        print!("{}", render(args.study, &results));
    }
    Ok(())
}

fn render(study: Study, results: &[(String, Option<ObjectScores>)]) -> String {
    let mug = |s: &ObjectScores| find(s, |k| k.contains("mug")).copied();
    let bleach = |s: &ObjectScores| find(s, |k| k.contains("bleach") || k == "bottle").copied();
    let mut out = String::from(
        "EMD ×10², CD ×10³, normalised units; paper: TransSC.tex; ours: this dataset, short runs\n\n",
    );
    match study {
        Study::Encoder | Study::Surfaces => {
            let mut t = MarkdownTable::new([
                "variant",
                "mug EMD paper",
                "mug EMD ours",
                "bleach EMD paper",
                "bleach EMD ours",
                "mug CD paper",
                "mug CD ours",
                "bleach CD paper",
                "bleach CD ours",
                "avg EMD ours",
                "avg CD ours",
            ]);
            for (name, scores) in results {
                let paper = match study {
                    Study::Encoder => PAPER_ENCODERS
                        .iter()
                        .find(|r| r.0 == name)
                        .map(|r| (r.1, r.2, r.3, r.4)),
                    _ => PAPER_SURFACES
                        .iter()
                        .find(|r| r.0.to_string() == *name)
                        .map(|r| (r.1, r.2, r.3, r.4)),
                };
                let p = |f: fn(&(f64, f64, f64, f64)) -> f64| {
                    paper
                        .as_ref()
                        .map(|r| format!("{:.2}", f(r)))
                        .unwrap_or_default()
                };
                let (m, b) = match scores {
                    Some(s) => (mug(s), bleach(s)),
                    None => (None, None),
                };
                let avg = scores.as_ref().map(average);
                t.push([
                    name.clone(),
                    p(|r| r.0),
                    cell(m.map(|s| s.emd), EMD_SCALE),
                    p(|r| r.2),
                    cell(b.map(|s| s.emd), EMD_SCALE),
                    p(|r| r.1),
                    cell(m.map(|s| s.cd), CD_SCALE),
                    p(|r| r.3),
                    cell(b.map(|s| s.cd), CD_SCALE),
                    if scores.is_some() {
                        cell(avg.map(|a| a.0), EMD_SCALE)
                    } else {
                        "skipped".into()
                    },
                    cell(avg.map(|a| a.1), CD_SCALE),
                ]);
            }
            out.push_str(&t.render());
        }
        Study::Seeds => {
            let mut t = MarkdownTable::new([
                "variant",
                "paper sampler",
                "avg EMD paper",
                "avg EMD ours",
                "avg CD paper",
                "avg CD ours",
            ]);
            for (name, scores) in results {
                let paper = PAPER_SEEDS.iter().find(|r| r.0 == name).map(|r| r.1);
                let avg = scores.as_ref().map(average);
                t.push([
                    name.clone(),
                    paper.map(|p| p.0.to_string()).unwrap_or_default(),
                    paper.map(|p| format!("{:.2}", p.1)).unwrap_or_default(),
                    if scores.is_some() {
                        cell(avg.map(|a| a.0), EMD_SCALE)
                    } else {
                        "skipped".into()
                    },
                    paper.map(|p| format!("{:.2}", p.2)).unwrap_or_default(),
                    cell(avg.map(|a| a.1), CD_SCALE),
                ]);
            }
            out.push_str(&t.render());
        }
    }
    out
}
