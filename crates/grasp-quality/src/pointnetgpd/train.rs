//! Training PointNetGPD on labelled grasps: a deterministic train/validation split, shuffled
//! mini-batches, fresh resampling of each grasp's points every epoch (PointNetGPD draws them
//! anew each time a grasp is loaded), Adam with PointNetGPD's step schedule, and train and
//! validation accuracy per epoch.
//!
//! Determinism: the split, every epoch's order, every resampling and every dropout mask are
//! pure functions of [`TrainConfig::seed`], the epoch and the sample's index, so the same
//! samples, configuration and thread count give the same network.
//!
//! Resuming: with [`TrainConfig::checkpoint`] set, the network, Adam's state and the report so
//! far are written (atomically) after every epoch; a run that finds the file continues after
//! its last epoch, and ends bit-identical to a run that was never interrupted. The file records
//! a fingerprint of the samples and settings, and a resume with others is refused.
//!
//! Evaluation-mode caveat: batch norm's running variance starts at 1 and keeps `0.9ᵗ` of it
//! after `t` steps, while metre-scale hand-frame coordinates give first-layer variances near
//! 1e-5; validation accuracy is meaningful only after ~100 steps (PointNetGPD trains for many
//! thousands).

use std::collections::HashMap;
use std::path::PathBuf;

use nalgebra::Point3;
use nn::{Mode, Par};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::crop::resample_to;
use super::error::{PointNetGpdError, Result, invalid_config, invalid_input};
use super::loss::softmax_cross_entropy;
use super::model::{PointNetGpd, PointNetGpdConfig, argmax_rows};

/// One labelled grasp: the object points in its closing region, in the hand frame (metres, as
/// [`crop_closing_region`](super::crop_closing_region) gives them; any count ≥ 1, resampled to
/// the network's), and its quality class (0 = worst).
#[derive(Clone, Debug, PartialEq)]
pub struct GraspSample {
    /// Hand-frame points of the closing region.
    pub points_in_hand_frame: Vec<Point3<f32>>,
    /// Quality class, below the network's `n_classes`.
    pub class: u8,
}

/// How to train.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// The network (its `learning_rate` is the schedule's starting rate).
    pub model: PointNetGpdConfig,
    /// Passes over the training samples.
    pub epochs: usize,
    /// Grasps per step (a last batch of one grasp is skipped: batch norm needs two).
    pub batch_size: usize,
    /// Share of the samples held out for validation, in [0, 1).
    pub val_fraction: f32,
    /// The learning rate is multiplied by `lr_gamma` every `lr_step_epochs` epochs
    /// (PointNetGPD: 30 and 0.5, PyTorch's `StepLR`); 0 keeps it constant.
    pub lr_step_epochs: usize,
    /// Factor of each learning-rate step.
    pub lr_gamma: f32,
    /// Seeds the initialisation, the split, the batches, the resampling and dropout.
    pub seed: u64,
    /// Parallelism of the network's products and loops (results depend only on the thread
    /// count).
    pub par: Par,
    /// Where to write a resumable checkpoint after every epoch, and to resume from if it exists.
    pub checkpoint: Option<PathBuf>,
}

impl TrainConfig {
    /// PointNetGPD's settings for `model`: 200 epochs, the learning rate halved every 30,
    /// batches of 32, a fifth of the samples for validation.
    pub fn paper(model: PointNetGpdConfig) -> Self {
        TrainConfig {
            model,
            epochs: 200,
            batch_size: 32,
            val_fraction: 0.2,
            lr_step_epochs: 30,
            lr_gamma: 0.5,
            seed: 0,
            par: Par::Seq,
            checkpoint: None,
        }
    }
}

/// What one epoch measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// Epoch number, from 0.
    pub epoch: usize,
    /// Learning rate used.
    pub learning_rate: f32,
    /// Mean cross-entropy of the training batches (nats per grasp, before each update).
    pub train_loss: f64,
    /// Share of training grasps the training-mode logits classified right (PointNetGPD's
    /// "train acc").
    pub train_accuracy: f64,
    /// Mean cross-entropy on the validation grasps in evaluation mode, if any are held out.
    pub val_loss: Option<f64>,
    /// Share of validation grasps classified right in evaluation mode.
    pub val_accuracy: Option<f64>,
}

/// Progress reported while training.
#[derive(Clone, Debug, PartialEq)]
pub enum TrainProgress {
    /// One training step done.
    Batch {
        /// Epoch number, from 0.
        epoch: usize,
        /// Batch number within the epoch, from 0.
        batch: usize,
        /// Batches per epoch.
        batches: usize,
        /// The batch's loss.
        loss: f64,
    },
    /// One epoch done, validation included.
    Epoch(EpochStats),
}

/// The outcome of [`train_pointnetgpd`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Per-epoch statistics.
    pub epochs: Vec<EpochStats>,
    /// Samples trained on.
    pub train_samples: usize,
    /// Samples held out.
    pub val_samples: usize,
}

/// Mixes a seed with up to two indices into an independent stream seed.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15;
    for v in [a, b] {
        h = (h ^ v).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 31;
    }
    h
}

/// The points of `samples[indices]` resampled to `n` each, flattened, and their labels.
fn gather(
    samples: &[GraspSample],
    indices: &[usize],
    n: usize,
    seed_of: impl Fn(usize) -> u64,
) -> Result<(Vec<f32>, Vec<u8>)> {
    let mut flat = Vec::with_capacity(indices.len() * n * 3);
    let mut labels = Vec::with_capacity(indices.len());
    for &i in indices {
        let s = &samples[i];
        let pts = resample_to(&s.points_in_hand_frame, n, seed_of(i))
            .map_err(|e| invalid_input(format!("sample {i}"), e.to_string()))?;
        flat.extend(pts.iter().flat_map(|p| [p.x, p.y, p.z]));
        labels.push(s.class);
    }
    Ok((flat, labels))
}

const FINGERPRINT_KEY: &str = "train.fingerprint";
const REPORT_KEY: &str = "train.report";

/// What a resumed run must share with the run that wrote its checkpoint: every setting but the
/// epoch count, and the samples (an FNV-1a hash of their classes and coordinate bits).
fn fingerprint(samples: &[GraspSample], config: &TrainConfig) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |v: u64| h = (h ^ v).wrapping_mul(0x0000_0100_0000_01b3);
    for s in samples {
        eat(s.class as u64);
        eat(s.points_in_hand_frame.len() as u64);
        for p in &s.points_in_hand_frame {
            p.coords.iter().for_each(|c| eat(c.to_bits() as u64));
        }
    }
    serde_json::json!({
        "model": config.model,
        "batch_size": config.batch_size,
        "val_fraction": config.val_fraction,
        "lr_step_epochs": config.lr_step_epochs,
        "lr_gamma": config.lr_gamma,
        "seed": config.seed,
        "samples": samples.len(),
        "samples_fnv1a": format!("{h:016x}"),
    })
    .to_string()
}

/// The network and the epochs done so far: fresh, or from the checkpoint if it exists.
fn start(config: &TrainConfig, print: &str) -> Result<(PointNetGpd, Vec<EpochStats>)> {
    let Some(path) = config.checkpoint.as_deref().filter(|p| p.exists()) else {
        return Ok((
            PointNetGpd::new(config.model.clone(), config.seed)?,
            Vec::new(),
        ));
    };
    let bad = |message: String| PointNetGpdError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    let (net, metadata) = PointNetGpd::load_training(path)?;
    let recorded = metadata.get(FINGERPRINT_KEY).map(String::as_str);
    if recorded != Some(print) {
        let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap_or_default();
        let found = parse(recorded.unwrap_or("{}"));
        return Err(
            match crate::resume::first_difference(&found, &parse(print)) {
                Some((field, was, now)) => PointNetGpdError::ResumeMismatch {
                    path: path.to_path_buf(),
                    parameter: field,
                    recorded: was.to_string(),
                    requested: now.to_string(),
                },
                None => bad(format!(
                    "was written for other samples or settings (`{FINGERPRINT_KEY}` differs); \
                 remove it to start afresh"
                )),
            },
        );
    }
    let report = metadata
        .get(REPORT_KEY)
        .ok_or_else(|| bad(format!("no `{REPORT_KEY}` in the header")))?;
    let done: Vec<EpochStats> = serde_json::from_str(report).map_err(|e| {
        bad(format!(
            "`{REPORT_KEY}` is not a list of epoch statistics: {e}"
        ))
    })?;
    Ok((net, done))
}

fn validate(samples: &[GraspSample], config: &TrainConfig) -> Result<()> {
    config.model.validate()?;
    if config.batch_size < 2 {
        return Err(invalid_config(
            "batch_size",
            format!("need at least 2 (batch norm), got {}", config.batch_size),
        ));
    }
    if !(0.0..1.0).contains(&config.val_fraction) {
        return Err(invalid_config(
            "val_fraction",
            format!("must be in [0, 1), got {}", config.val_fraction),
        ));
    }
    if !(config.lr_gamma.is_finite() && config.lr_gamma > 0.0) {
        return Err(invalid_config(
            "lr_gamma",
            format!("must be finite and > 0, got {}", config.lr_gamma),
        ));
    }
    for (i, s) in samples.iter().enumerate() {
        if s.points_in_hand_frame.is_empty() {
            return Err(invalid_input(
                format!("sample {i}"),
                "no points in the closing region; drop such grasps first",
            ));
        }
        if let Some(j) = s
            .points_in_hand_frame
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(invalid_input(
                format!("sample {i}"),
                format!("point {j} is not finite"),
            ));
        }
        if s.class as usize >= config.model.n_classes {
            return Err(invalid_input(
                format!("sample {i}"),
                format!(
                    "class {} is not below n_classes = {}",
                    s.class, config.model.n_classes
                ),
            ));
        }
    }
    Ok(())
}

/// Trains a fresh PointNetGPD network on `samples`, calling `progress` after every step and
/// every epoch. The first `round(val_fraction · N)` samples of a seeded shuffle are held out
/// (at least 2 must remain for training). Errors name the sample or field at fault.
pub fn train_pointnetgpd(
    samples: &[GraspSample],
    config: &TrainConfig,
    progress: &mut dyn FnMut(TrainProgress),
) -> Result<(PointNetGpd, TrainReport)> {
    validate(samples, config)?;
    let mut order: Vec<usize> = (0..samples.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(mix(config.seed, 0, 0)));
    let n_val = (config.val_fraction as f64 * samples.len() as f64).round() as usize;
    let (val, train) = order.split_at(n_val.min(samples.len()));
    if train.len() < 2 {
        return Err(invalid_input(
            "samples",
            format!(
                "{} samples leave {} for training; need at least 2",
                samples.len(),
                train.len()
            ),
        ));
    }
    let print = fingerprint(samples, config);
    let (mut net, done) = start(config, &print)?;
    net.set_par(config.par);
    let n = config.model.points;
    let k = config.model.n_classes;
    let bs = config.batch_size;
    let mut report = TrainReport {
        epochs: done,
        train_samples: train.len(),
        val_samples: val.len(),
    };
    for epoch in report.epochs.len()..config.epochs {
        let steps = epoch.checked_div(config.lr_step_epochs).unwrap_or(0);
        let lr =
            config.model.learning_rate * config.lr_gamma.powi(steps.min(i32::MAX as usize) as i32);
        net.adam_mut().config.lr = lr;
        net.reseed_dropout(mix(config.seed, 3, epoch as u64));
        let mut epoch_order = train.to_vec();
        epoch_order.shuffle(&mut ChaCha8Rng::seed_from_u64(mix(
            config.seed,
            1,
            epoch as u64,
        )));
        // A trailing single grasp cannot be batch-normalised; it waits for the next epoch's order.
        let batches: Vec<&[usize]> = epoch_order.chunks(bs).filter(|c| c.len() >= 2).collect();
        let (mut loss_sum, mut correct, mut seen) = (0.0f64, 0usize, 0usize);
        for (b, idx) in batches.iter().enumerate() {
            let (flat, labels) = gather(samples, idx, n, |i| {
                mix(config.seed, 2 + epoch as u64, i as u64)
            })?;
            let (loss, right) = net.train_step(&flat, &labels)?;
            loss_sum += loss * idx.len() as f64;
            correct += right;
            seen += idx.len();
            progress(TrainProgress::Batch {
                epoch,
                batch: b,
                batches: batches.len(),
                loss,
            });
        }
        let (val_loss, val_accuracy) = if val.is_empty() {
            (None, None)
        } else {
            let (mut vl, mut vc) = (0.0f64, 0usize);
            for idx in val.chunks(bs) {
                // Validation points are drawn the same way every epoch, so epochs compare.
                let (flat, labels) =
                    gather(samples, idx, n, |i| mix(config.seed, 1 << 40, i as u64))?;
                let logits = net.forward(Mode::Eval, &flat, idx.len())?;
                vl += softmax_cross_entropy(logits, &labels, k, None)? * idx.len() as f64;
                vc += argmax_rows(logits, k)
                    .zip(&labels)
                    .filter(|(p, l)| *p == **l as usize)
                    .count();
            }
            (
                Some(vl / val.len() as f64),
                Some(vc as f64 / val.len() as f64),
            )
        };
        let stats = EpochStats {
            epoch,
            learning_rate: lr,
            train_loss: loss_sum / seen.max(1) as f64,
            train_accuracy: correct as f64 / seen.max(1) as f64,
            val_loss,
            val_accuracy,
        };
        progress(TrainProgress::Epoch(stats.clone()));
        report.epochs.push(stats);
        if let Some(path) = &config.checkpoint {
            let history = serde_json::to_string(&report.epochs).map_err(|e| {
                PointNetGpdError::Checkpoint {
                    path: path.clone(),
                    message: format!("epoch statistics: {e}"),
                }
            })?;
            let extra = HashMap::from([
                (FINGERPRINT_KEY.to_string(), print.clone()),
                (REPORT_KEY.to_string(), history),
            ]);
            net.save_training(path, extra)?;
        }
    }
    Ok((net, report))
}
