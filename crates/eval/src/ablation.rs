//! The paper's ablations (`cargo xtask ablation encoder|seeds|surfaces`): trains each variant of one of the paper's
//! ablations briefly from the same config and data, evaluates it on the test split, and prints
//! our numbers beside the paper's (Tables III, IV, V of TransSC.tex).
//!
//! Our rows are measured on whatever dataset is given (procedural objects unless YCB-Video is
//! used) after a short run, so they show the direction of an effect, not the paper's values.
//! Mug and bleach cleanser are matched by name (`mug`; `bleach` or the procedural `bottle`).

use std::path::PathBuf;

use completion::train::{Overrides, TrainConfig};

use crate::completion_eval::{
    CD_SCALE, EMD_SCALE, ObjectScores, Score, average, evaluate_checkpoint, open_test_split,
};
use crate::error::{EvalError, Result};
use crate::progress::Progress;
use crate::table::MarkdownTable;

/// One of the paper's ablations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Study {
    /// Table III: MLP, CMLP, MSF, TMLP encoders.
    Encoder,
    /// Table IV: seed samplers.
    Seeds,
    /// Table V: 4, 8, 16, 32 surfaces.
    Surfaces,
}

impl Study {
    /// The study's name (`encoder`, `seeds`, `surfaces`), as in run folders and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Study::Encoder => "encoder",
            Study::Seeds => "seeds",
            Study::Surfaces => "surfaces",
        }
    }
}

/// What [`run_ablation`] trains and evaluates.
#[derive(Clone, Debug)]
pub struct AblationConfig {
    /// Which ablation.
    pub study: Study,
    /// Dataset folder (trained on `train`, evaluated on `test`).
    pub data: PathBuf,
    /// The training configuration every variant starts from.
    pub config: PathBuf,
    /// Each variant trains into `out/<study>-<variant>/`, resumed if already there.
    pub out: PathBuf,
    /// Steps per variant (overrides the configuration).
    pub max_steps: Option<u64>,
    /// Evaluate only the first N test samples (0: all).
    pub max_samples: usize,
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

fn find(scores: &ObjectScores, pred: impl Fn(&str) -> bool) -> Option<&Score> {
    scores
        .iter()
        .find(|(k, _)| pred(&k.to_lowercase()))
        .map(|(_, v)| v)
}

fn cell(v: Option<f64>, scale: f64) -> String {
    v.map(|v| format!("{:.2}", v * scale))
        .unwrap_or_else(|| "–".into())
}

/// Trains every variant of the study (skipping those this build cannot make, as `None`) and
/// scores each on the test split; training reports through `train_progress`, evaluation and
/// notes through `progress`.
pub fn run_ablation(
    config: &AblationConfig,
    train_progress: &mut dyn completion::train::Progress,
    progress: &dyn Progress,
) -> Result<Vec<(String, Option<ObjectScores>)>> {
    let base = TrainConfig::load(
        &config.config,
        &Overrides {
            max_steps: config.max_steps,
            ..Overrides::default()
        },
    )?;
    let variants: Vec<(String, Overrides)> = match config.study {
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
    let study = config.study.name();
    let (mut reader, test) = open_test_split(&config.data, config.max_samples)?;
    let mut results: Vec<(String, Option<ObjectScores>)> = Vec::new();
    for (name, o) in variants {
        let mut variant = base.clone();
        if let Some(e) = o.encoder {
            variant.model.encoder = e;
        }
        if let Some(s) = o.seeds {
            variant.model.seeds = s;
        }
        if let Some(n) = o.surfaces {
            variant.model.surfaces = n;
        }
        if let Err(e) = variant.net_config() {
            progress.note(&format!(
                "{study} {name}: skipped ({})",
                crate::error::chain_text(&e)
            ));
            results.push((name, None));
            continue;
        }
        let run_dir = config.out.join(format!("{study}-{name}"));
        let resume = completion::train::checkpoint_path(&run_dir).exists();
        progress.note(&format!(
            "{study} {name}: training into {}",
            run_dir.display()
        ));
        let outcome = completion::train::train(
            &variant,
            &config.data,
            None,
            &run_dir,
            resume,
            train_progress,
        )?;
        crate::plot::write_loss_curve(
            &completion::train::log_path(&run_dir),
            &run_dir.join("loss.png"),
            &run_dir.join("loss.md"),
        )?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(variant.threads)
            .build()
            .map_err(|e| EvalError::Invalid(format!("starting the worker threads: {e}")))?;
        let scores = pool.install(|| {
            evaluate_checkpoint(
                &outcome.checkpoint,
                &mut reader,
                &test,
                variant.loss.epsilon,
                (variant.threads, None),
                None,
                progress,
            )
        })?;
        results.push((name, Some(scores)));
    }
    Ok(results)
}

/// The study's table: our rows beside the paper's (EMD ×10², CD ×10³).
pub fn render(study: Study, results: &[(String, Option<ObjectScores>)]) -> String {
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
