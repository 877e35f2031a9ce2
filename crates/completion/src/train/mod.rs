//! Training a [`CompletionNet`](crate::CompletionNet) on a dataset directory (what
//! `cargo xtask train` runs): the configuration file ([`TrainConfig`]), its size limits and
//! memory estimate ([`estimate_memory`]), the batches ([`load_batch_in`]), the inference
//! normalisation a new run measures ([`measure_normalisation`]) and the resumable loop
//! ([`train`]).
//!
//! Determinism and resuming: step `s` (0-based) draws its decoder seeds and dropout masks from
//! a generator seeded by `(seed, s)` only, and its samples are positions `s·batch ..` of the
//! epoch order [`dataset::reader::epoch_order`]`(train, seed, epoch)`, so a step is a pure
//! function of the run seed, the step number and the state before it. A checkpoint therefore
//! needs only the weights, Adam's moments and the step; resuming continues bit-identically
//! to a run that was never stopped (the checkpoint bytes match). Validation runs in evaluation
//! mode and touches no training state.
//!
//! Files in a run directory `RUN`: `config.toml` (the resolved configuration),
//! `checkpoint.safetensors` ([`checkpoint_path`]: weights, optimiser, metadata; written
//! atomically), `best.safetensors` ([`best_path`]: the same, at the validation with the lowest
//! EMD so far, its EMD under [`BEST_VAL_EMD_KEY`]) and `log.jsonl` ([`log_path`]: one line per
//! step `{step, loss, terms…, samples_per_s, lr, epoch}`, one per validation
//! `{step, val_emd, val_cd}`). Figures of the log are the caller's.
//!
//! Nothing here prints: what a driver shows while a run goes (the memory estimate, notes, one
//! tick per step, the validations) reaches it through [`Progress`].
//!
//! ```no_run
//! use std::path::Path;
//! use completion::train::{NoProgress, TrainConfig, train};
//! # fn main() -> Result<(), completion::train::TrainError> {
//! let config = TrainConfig::from_toml_file(Path::new("configs/tiny.toml"))?;
//! let run = Path::new("runs/tiny");
//! let outcome = train(&config, Path::new("datasets/proc"), None, run, false, &mut NoProgress)?;
//! println!("{} steps; checkpoint {}", outcome.steps, outcome.checkpoint.display());
//! # Ok(())
//! # }
//! ```

use std::path::{Path, PathBuf};

mod batch;
mod config;
mod error;
mod limits;
mod normalisation;
mod run;

pub use batch::{Batch, load_batch, load_batch_augmented, load_batch_in};
pub use config::{
    AugmentSection, LossSection, LrSchedule, ModelSection, OptimizerSection, Overrides,
    ScheduleWarning, TrainConfig, schedule_warning,
};
pub use error::{ConfigError, TrainError};
pub use limits::{MAX_THREADS, MemoryEstimate, check_sizes, estimate_memory, machine_memory};
pub use normalisation::{ESTIMATE_HEADROOM, NORMALISATION_SAMPLES, measure_normalisation};
pub use run::train;

/// Checkpoint metadata key: the training step the checkpoint was written after.
pub const STEP_KEY: &str = "train.step";
/// Checkpoint metadata key: the epoch of [`STEP_KEY`].
pub const EPOCH_KEY: &str = "train.epoch";
/// Checkpoint metadata key: the position of [`STEP_KEY`] in its epoch, in steps.
pub const POSITION_KEY: &str = "train.position";
/// Checkpoint metadata key: the resolved [`TrainConfig`] as JSON.
pub const TRAIN_CONFIG_KEY: &str = "train.config";
/// Checkpoint metadata key: the number of training samples the run draws from.
pub const SAMPLES_KEY: &str = "train.train_samples";
/// Metadata key of `best.safetensors`: the validation EMD it was kept for.
pub const BEST_VAL_EMD_KEY: &str = "train.best_val_emd";
/// Checkpoint metadata key: where the run validates (`test split` or the
/// `--validation-data` path). A resume-only key, dropped by `export-model` so a model's
/// bytes do not depend on where its validation set lay.
pub const VALIDATION_DATA_KEY: &str = "train.validation_data";

/// The checkpoint of a run directory.
pub fn checkpoint_path(run: &Path) -> PathBuf {
    run.join("checkpoint.safetensors")
}

/// The checkpoint of a run's lowest validation EMD.
pub fn best_path(run: &Path) -> PathBuf {
    run.join("best.safetensors")
}

/// The log of a run directory (JSON lines).
pub fn log_path(run: &Path) -> PathBuf {
    run.join("log.jsonl")
}

/// What a training run ended with.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOutcome {
    /// Steps trained in all (this call and any it resumed).
    pub steps: u64,
    /// Whole epochs those steps make.
    pub epochs_done: u64,
    /// The training checkpoint ([`checkpoint_path`]).
    pub checkpoint: PathBuf,
    /// EMD and CD-L2 of this call's last validation, if it ran one.
    pub last_validation: Option<(f64, f64)>,
    /// Step and validation EMD of `best.safetensors`, if any validation ran.
    pub best: Option<(u64, f64)>,
}

/// What a run reports while it goes; every method does nothing unless overridden. Called from
/// the run's worker pool, hence `Send`.
pub trait Progress: Send {
    /// The run's memory estimate, before anything is allocated (and before it is refused for
    /// being above the machine's memory).
    fn memory_estimate(&mut self, _estimate: &MemoryEstimate) {}
    /// A remark on the data that does not stop the run.
    fn note(&mut self, _message: &str) {}
    /// Training begins at step `first` (0 for a new run) of `end`.
    fn start(&mut self, _first: u64, _end: u64) {}
    /// Step `step` (1-based) is done, with its loss and throughput.
    fn step(&mut self, _step: u64, _loss: f64, _samples_per_s: f64) {}
    /// A validation after step `step`: mean EMD and CD-L2, normalised units.
    fn validation(&mut self, _step: u64, _emd: f64, _cd: f64) {}
    /// A step failed and the run stops with an error.
    fn abandon(&mut self) {}
    /// The last step is done and saved.
    fn finish(&mut self) {}
}

/// A [`Progress`] that reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}
