//! The paper's Tables I and II: per-object EMD and CD of checkpoints on a dataset's test split,
//! side by side, beside the partial input and the Oracle (`cargo xtask eval-completion`).
//!
//! Conventions, as the paper's (its Eqs. 6 and 7) and the README's metrics table:
//! - EMD: mean *unsquared* distance under the bijection found by `metrics::AuctionEmd`.
//! - CD: CD-L2, the *sum* of the two mean *squared* nearest-neighbour distances.
//! - Units: the dataset's normalised coordinates (each sample's complete cloud in the unit
//!   ball), as the paper evaluates. Metres: EMD × the sample's `scale`, CD × `scale`². The
//!   table prints EMD ×10² and CD ×10³ (the scale that makes our Oracle row and the paper's
//!   comparable); `--json` prints unscaled values.
//! - A network is compared with the ground truth FPS-sampled to its own output size (the
//!   paper's 2048 for `configs/paper.toml`). With `--dense` every row is at the dataset's
//!   size (2048) instead, as the paper reports: a network that outputs fewer points is run
//!   again with fresh decoder seeds (each run a new sample of the same learned surfaces)
//!   until it has that many, and the partial row uses the stored partial whole.
//! - Partial (input): the network's input itself against the ground truth (resampled to the
//!   ground truth's size), what a completion has to improve on.
//! - Oracle: the ground truth against a second sampling of it. The paper resamples the object's
//!   mesh surface; a dataset stores one 2048-point sampling only, so the row uses
//!   `completion::oracle_from_points` (a seeded draw with replacement from the ground truth), a
//!   floor set by the sampling density, not by any network. It is labelled "Oracle (resampled
//!   GT)" to say so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cloud::PointCloud;
use completion::train::{load_batch, load_batch_in};
use completion::{CompletionNet, InferenceSettings};
use dataset::reader::{DatasetReader, Half};
use nalgebra::Point3;
use nn::Par;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::error::{Context, EvalError, Result};
use crate::progress::Progress;
use crate::table::MarkdownTable;

/// EMD table scale (the paper's tables).
pub const EMD_SCALE: f64 = 1e2;
/// CD table scale.
pub const CD_SCALE: f64 = 1e3;

/// Per-object mean scores, normalised units.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Score {
    /// Mean EMD (unsquared), normalised units.
    pub emd: f64,
    /// Mean CD-L2, normalised units squared.
    pub cd: f64,
    /// Samples averaged.
    pub n: usize,
}

/// Scores per object name.
pub type ObjectScores = BTreeMap<String, Score>;

/// Running per-object sums of EMD and CD; [`Sums::means`] gives the table's cells.
#[derive(Default)]
pub struct Sums(BTreeMap<String, (f64, f64, usize)>);

impl Sums {
    /// Adds one sample's scores to `object`'s sums.
    pub fn add(&mut self, object: &str, emd: f64, cd: f64) {
        let e = self.0.entry(object.to_string()).or_default();
        e.0 += emd;
        e.1 += cd;
        e.2 += 1;
    }

    /// Each object's mean scores.
    pub fn means(self) -> ObjectScores {
        self.0
            .into_iter()
            .map(|(k, (e, c, n))| {
                let n_f = n.max(1) as f64;
                (
                    k,
                    Score {
                        emd: e / n_f,
                        cd: c / n_f,
                        n,
                    },
                )
            })
            .collect()
    }
}

/// Mean of the per-object means (the paper's "average" column).
pub fn average(scores: &ObjectScores) -> (f64, f64) {
    let n = scores.len().max(1) as f64;
    (
        scores.values().map(|s| s.emd).sum::<f64>() / n,
        scores.values().map(|s| s.cd).sum::<f64>() / n,
    )
}

fn score_pair(
    auction: &metrics::AuctionEmd,
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
) -> Result<(f64, f64)> {
    Ok((
        auction.solve(pred, gt)?.cost,
        metrics::chamfer::chamfer_distance(pred, gt)?.l2(),
    ))
}

/// Scores the checkpoint at `path` on `samples`; with `renders`, writes
/// `DIR/<name>-<k>.png` for the first `count` samples.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_checkpoint(
    path: &Path,
    reader: &mut DatasetReader,
    samples: &[usize],
    epsilon: f32,
    (threads, dense): (usize, Option<usize>),
    renders: Option<(&Path, &str, usize)>,
    progress: &dyn Progress,
) -> Result<ObjectScores> {
    let (net, meta) = CompletionNet::load(path, Par::rayon(threads))
        .with_context(|| format!("loading checkpoint {}", path.display()))?;
    let settings = InferenceSettings::from_metadata(&meta, path)?;
    let estimated_frame = completion::trained_in_estimated_frame(&meta);
    let label = path.display().to_string();
    let loaded = LoadedNet {
        net: &net,
        settings: &settings,
        estimated_frame,
        label: &label,
        dense,
    };
    evaluate_net(&loaded, reader, samples, epsilon, renders, progress)
}

/// A network already loaded from a checkpoint, with what its metadata says.
pub struct LoadedNet<'a> {
    /// The network.
    pub net: &'a CompletionNet,
    /// How to feed it (from the checkpoint's metadata).
    pub settings: &'a InferenceSettings,
    /// `completion::trained_in_estimated_frame` of the checkpoint.
    pub estimated_frame: bool,
    /// Shown on the progress bar.
    pub label: &'a str,
    /// Score at this many points, drawing the decoder again until it has them (`None`: the
    /// network's own output size).
    pub dense: Option<usize>,
}

/// `net`'s completions of a batch at `n` points each, flat `[batch][n][3]`: its output, and
/// while short of `n`, further outputs with fresh decoder seeds (draw `r` seeded by
/// `seed + r·φ`, so draw 0 is the plain inference).
fn infer_dense(
    net: &CompletionNet,
    input: &[f32],
    (batch, inp): (usize, usize),
    n: usize,
    seed: u64,
) -> Result<Vec<f32>> {
    let outp = net.output_points();
    let draws = n.div_ceil(outp).max(1);
    let mut per_sample: Vec<Vec<f32>> = vec![Vec::with_capacity(draws * outp * 3); batch];
    for r in 0..draws as u64 {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed.wrapping_add(r.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        let pred = net.infer(input, batch, inp, &mut rng)?;
        for (b, out) in per_sample.iter_mut().enumerate() {
            out.extend_from_slice(&pred[b * outp * 3..(b + 1) * outp * 3]);
        }
    }
    Ok(per_sample
        .into_iter()
        .flat_map(|mut v| {
            v.truncate(n * 3);
            v
        })
        .collect())
}

/// [`evaluate_checkpoint`] for a network already in memory.
pub fn evaluate_net(
    loaded: &LoadedNet,
    reader: &mut DatasetReader,
    samples: &[usize],
    epsilon: f32,
    renders: Option<(&Path, &str, usize)>,
    progress: &dyn Progress,
) -> Result<ObjectScores> {
    let (net, settings) = (loaded.net, loaded.settings);
    // Fed as the checkpoint was trained; scored in the stored units either way.
    let frame = loaded.estimated_frame.then_some(settings);
    let inp = settings.input_points;
    let outp = loaded.dense.unwrap_or(net.output_points());
    let auction = metrics::AuctionEmd::new(epsilon)?;
    let mut sums = Sums::default();
    progress.begin(loaded.label, samples.len());
    let batch = 8;
    let mut rendered = 0;
    for chunk in samples.chunks(batch) {
        let batch = load_batch_in(reader, chunk, inp, outp, frame)?;
        // One generator per chunk start: scores do not depend on what was evaluated before.
        let pred = infer_dense(net, &batch.input, (chunk.len(), inp), outp, chunk[0] as u64)?;
        for (b, &i) in chunk.iter().enumerate() {
            let p = batch.stored(&pred, b, outp)?;
            let t = batch.stored(&batch.target, b, outp)?;
            let (emd, cd) = score_pair(&auction, p.points(), t.points())?;
            sums.add(&reader.samples()[i].object, emd, cd);
            if let Some((dir, name, count)) = renders
                && rendered < count
            {
                let x = batch.stored(&batch.input, b, inp)?;
                std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
                crate::plot::render_clouds(
                    &dir.join(format!("{name}-{rendered}.png")),
                    &[x.points(), p.points(), t.points()],
                    256,
                )?;
                rendered += 1;
            }
        }
        progress.advance(chunk.len());
    }
    progress.end();
    Ok(sums.means())
}

/// The Oracle row: each ground truth against a second sampling of itself (see the module doc).
pub fn evaluate_oracle(
    reader: &mut DatasetReader,
    samples: &[usize],
    epsilon: f32,
) -> Result<ObjectScores> {
    let auction = metrics::AuctionEmd::new(epsilon)?;
    let mut sums = Sums::default();
    for &i in samples {
        let gt = PointCloud::from_flat(&reader.read_cloud(i, Half::Complete)?)?;
        let second = completion::oracle_from_points(gt.points(), gt.len(), 0x0AC1E ^ i as u64)?;
        let (emd, cd) = score_pair(&auction, &second, gt.points())?;
        sums.add(&reader.samples()[i].object, emd, cd);
    }
    Ok(sums.means())
}

/// The partial inputs themselves against the ground truth, the input resampled to the
/// ground truth's `outp` points (`inp` points first, the network's input size): what
/// completion has to improve on.
pub fn score_partial_inputs(
    reader: &mut DatasetReader,
    samples: &[usize],
    (inp, outp): (usize, usize),
    epsilon: f32,
) -> Result<ObjectScores> {
    let auction = metrics::AuctionEmd::new(epsilon)?;
    let mut sums = Sums::default();
    for chunk in samples.chunks(8) {
        let (input, target) = load_batch(reader, chunk, inp, outp)?;
        for (b, &i) in chunk.iter().enumerate() {
            let x = PointCloud::from_flat(&input[b * inp * 3..(b + 1) * inp * 3])?;
            let t = PointCloud::from_flat(&target[b * outp * 3..(b + 1) * outp * 3])?;
            // EMD needs equal sizes: resample the input to the target's.
            let x = cloud::fps::resample_to_count(&x, outp, i as u64)?;
            let (emd, cd) = score_pair(&auction, x.points(), t.points())?;
            sums.add(&reader.samples()[i].object, emd, cd);
        }
    }
    Ok(sums.means())
}

/// A model's display name: `RUN` for `RUN/checkpoint.safetensors`, else the file stem.
pub fn model_name(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    if stem == "checkpoint"
        && let Some(parent) = path.parent().and_then(|p| p.file_name())
    {
        return parent.to_string_lossy().into_owned();
    }
    stem
}

/// The two tables (EMD ×10², CD ×10³), rows = models, columns = objects + average.
pub fn render_tables(models: &[(String, ObjectScores)], mean_scale_m: f64) -> String {
    let mut objects: Vec<&String> = models.iter().flat_map(|(_, s)| s.keys()).collect();
    objects.sort();
    objects.dedup();
    let mut out = String::new();
    for (title, scale, pick) in [
        (
            "EMD ×10² (mean unsquared matched distance)",
            EMD_SCALE,
            (|s: &Score| s.emd) as fn(&Score) -> f64,
        ),
        (
            "CD ×10³ (CD-L2: sum of the two mean squared nearest distances)",
            CD_SCALE,
            |s: &Score| s.cd,
        ),
    ] {
        out.push_str(&format!(
            "{title}, normalised units (complete object in the unit ball; mean scale {mean_scale_m:.4} m: metres = EMD·scale, m² = CD·scale²)\n\n"
        ));
        let mut header = vec!["model".to_string()];
        header.extend(objects.iter().map(|o| o.to_string()));
        header.push("average".into());
        let mut table = MarkdownTable::new(header);
        for (name, scores) in models {
            let mut row = vec![name.clone()];
            for o in &objects {
                row.push(
                    scores
                        .get(*o)
                        .map(|s| format!("{:.2}", pick(s) * scale))
                        .unwrap_or_else(|| "–".into()),
                );
            }
            let n = scores.len().max(1) as f64;
            row.push(format!(
                "{:.2}",
                scores.values().map(pick).sum::<f64>() / n * scale
            ));
            table.push(row);
        }
        out.push_str(&table.render());
        out.push('\n');
    }
    out
}

/// Opens the dataset in `data` and returns its `test` samples, the first `max_samples` of
/// them (0: all); an error when there are none.
pub fn open_test_split(data: &Path, max_samples: usize) -> Result<(DatasetReader, Vec<usize>)> {
    let reader =
        DatasetReader::open(data).with_context(|| format!("opening dataset {}", data.display()))?;
    let mut test = reader.split("test");
    if max_samples > 0 {
        test.truncate(max_samples);
    }
    if test.is_empty() {
        return Err(EvalError::Invalid(format!(
            "dataset {} has no `test` samples",
            data.display()
        )));
    }
    Ok((reader, test))
}

/// What [`evaluate_completion`] compares: checkpoints on a dataset's test split.
#[derive(Clone, Debug)]
pub struct CompletionEvalConfig {
    /// Dataset directory; its `test` split is evaluated.
    pub data: PathBuf,
    /// Checkpoints to compare.
    pub checkpoints: Vec<PathBuf>,
    /// Model names, one per checkpoint, or none ([`model_name`] of each).
    pub names: Vec<String>,
    /// EMD auction accuracy, normalised units.
    pub epsilon: f32,
    /// Only the first N test samples (0: all).
    pub max_samples: usize,
    /// PNG renders (input | output | ground truth) of each model's first `count` samples in
    /// this folder.
    pub renders: Option<(PathBuf, usize)>,
    /// Worker threads of each network.
    pub threads: usize,
    /// Score every row at the dataset's cloud size, densifying smaller network outputs.
    pub dense: bool,
}

impl CompletionEvalConfig {
    /// Errors when the names do not match the checkpoints or `threads` is 0 (what can be
    /// refused before anything is read).
    pub fn check(&self) -> Result<()> {
        if !self.names.is_empty() && self.names.len() != self.checkpoints.len() {
            return Err(EvalError::NameCount {
                names: self.names.len(),
                checkpoints: self.checkpoints.len(),
            });
        }
        if self.threads == 0 {
            return Err(EvalError::ZeroCount { setting: "threads" });
        }
        Ok(())
    }
}

/// The rows of the paper's Tables I and II.
#[derive(Clone, Debug)]
pub struct CompletionEval {
    /// Test samples scored.
    pub samples: usize,
    /// Mean normalisation scale of those samples, metres (metres = EMD · scale).
    pub mean_scale_m: f64,
    /// (name, per-object scores): the Oracle, the partial input, then each checkpoint.
    pub models: Vec<(String, ObjectScores)>,
}

/// Scores every checkpoint of `config` on the test split, beside the Oracle and the partial
/// input; run it inside the caller's rayon pool.
pub fn evaluate_completion(
    config: &CompletionEvalConfig,
    progress: &dyn Progress,
) -> Result<CompletionEval> {
    config.check()?;
    let (mut reader, test) = open_test_split(&config.data, config.max_samples)?;
    // Refuse a bad checkpoint before spending time on any other.
    for path in &config.checkpoints {
        completion::read_config(path).with_context(|| format!("checkpoint {}", path.display()))?;
    }
    let dense = config.dense.then(|| reader.points());
    // The partial row at the first network's sizes (or, dense, the stored clouds whole).
    let (inp, outp) = match (dense, config.checkpoints.first()) {
        (Some(n), _) => (n, n),
        (None, Some(path)) => {
            let (net, meta) = CompletionNet::load(path, Par::Seq)
                .with_context(|| format!("loading checkpoint {}", path.display()))?;
            let settings = InferenceSettings::from_metadata(&meta, path)?;
            (settings.input_points, net.output_points())
        }
        (None, None) => {
            let n = reader.points();
            (n, n)
        }
    };
    let mut models = vec![
        (
            "Oracle (resampled GT)".to_string(),
            evaluate_oracle(&mut reader, &test, config.epsilon)?,
        ),
        (
            "Partial (input)".to_string(),
            score_partial_inputs(&mut reader, &test, (inp, outp), config.epsilon)?,
        ),
    ];
    for (k, path) in config.checkpoints.iter().enumerate() {
        let name = config
            .names
            .get(k)
            .cloned()
            .unwrap_or_else(|| model_name(path));
        if models.iter().any(|(n, _)| *n == name) {
            return Err(EvalError::DuplicateName { name });
        }
        let renders = config
            .renders
            .as_ref()
            .map(|(d, count)| (d.as_path(), name.as_str(), *count));
        let scores = evaluate_checkpoint(
            path,
            &mut reader,
            &test,
            config.epsilon,
            (config.threads, dense),
            renders,
            progress,
        )?;
        models.push((name, scores));
    }
    let mean_scale_m = test
        .iter()
        .map(|&i| reader.samples()[i].scale as f64)
        .sum::<f64>()
        / test.len() as f64;
    Ok(CompletionEval {
        samples: test.len(),
        mean_scale_m,
        models,
    })
}
