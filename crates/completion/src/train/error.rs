//! The training module's errors: each names the file, field, sample or step at fault and what
//! was expected; errors of the crates below pass through with their own text.

use std::path::PathBuf;

use thiserror::Error;

use crate::CompletionError;

/// A training configuration that cannot run: the field (dotted path, e.g. `model.encoder`) and
/// what it should have been.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// A field is out of range, unknown, or inconsistent with another.
    #[error("{message}")]
    Invalid {
        /// The field, e.g. `optimizer.decay_steps`.
        field: String,
        /// What is wrong and what was expected, naming the field.
        message: String,
    },
    /// A size is above its limit (see [`check_sizes`](super::check_sizes)).
    #[error(
        "`{field}` = {value}: expected at most {limit} (the paper's model uses 2048 \
         points, batch 16, widths up to 1024)"
    )]
    TooLarge {
        /// The field, e.g. `model.decoder_widths[1]`.
        field: String,
        /// Its value.
        value: usize,
        /// The largest value accepted.
        limit: usize,
    },
    /// The network crate refused a `[model]` field (an unknown name, sizes that do not divide).
    #[error("`{field}`")]
    Model {
        /// The field, e.g. `model.encoder`, or `model` for the section as a whole.
        field: &'static str,
        /// Why.
        #[source]
        source: CompletionError,
    },
    /// `loss.epsilon` is not a valid auction accuracy.
    #[error("`loss.epsilon` must be > 0")]
    Epsilon(#[source] metrics::MetricsError),
    /// The `[augment]` section is out of range.
    #[error("`[augment]`")]
    Augment(#[source] dataset::DatasetError),
}

impl ConfigError {
    pub(crate) fn invalid(field: &str, message: impl Into<String>) -> Self {
        ConfigError::Invalid {
            field: field.to_string(),
            message: message.into(),
        }
    }
}

/// Why a training run, or loading its data, failed. The causes of the variants that name a
/// file or sample are boxed, to keep the error small.
#[derive(Debug, Error)]
pub enum TrainError {
    /// The configuration file could not be read.
    #[error("reading {}", path.display())]
    ReadConfig {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The configuration file is not valid TOML for a [`TrainConfig`](super::TrainConfig)
    /// (a missing or unknown key, a wrong type).
    #[error("parsing {}", path.display())]
    ParseConfig {
        /// The file.
        path: PathBuf,
        /// What the TOML parser reported, naming the key.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// The configuration file, with the overrides applied, cannot run.
    #[error("config {} (after flags)", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// The field at fault.
        #[source]
        source: Box<ConfigError>,
    },
    /// A configuration given in memory cannot run.
    #[error(transparent)]
    InvalidConfig(#[from] Box<ConfigError>),
    /// The run's memory estimate is above this machine's memory.
    #[error(
        "the run needs about {} but this machine has {}: lower `batch`, \
         `model.input_points` or `model.output_points`",
        super::limits::gib(*need),
        super::limits::gib(*have)
    )]
    OutOfMemory {
        /// Estimated bytes.
        need: f64,
        /// The machine's bytes.
        have: f64,
    },
    /// The worker threads could not be started.
    #[error("starting the worker threads")]
    ThreadPool(#[source] rayon::ThreadPoolBuildError),
    /// A dataset directory could not be opened.
    #[error("opening dataset {}", path.display())]
    OpenDataset {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<dataset::DatasetError>,
    },
    /// The validation dataset directory could not be opened.
    #[error("opening validation dataset {}", path.display())]
    OpenValidation {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<dataset::DatasetError>,
    },
    /// The training dataset has no `train` split.
    #[error("dataset {} has no `train` samples", path.display())]
    NoTrainSamples {
        /// The directory.
        path: PathBuf,
    },
    /// The validation dataset is empty.
    #[error("validation dataset {} has no samples", path.display())]
    NoValidationSamples {
        /// The directory.
        path: PathBuf,
    },
    /// A new run was asked for in a directory that already holds one.
    #[error(
        "{} already holds a run (checkpoint.safetensors); resume it or choose another run directory",
        run.display()
    )]
    RunExists {
        /// The run directory.
        run: PathBuf,
    },
    /// The checkpoint to resume from could not be loaded.
    #[error("resuming: loading {}", path.display())]
    LoadCheckpoint {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<CompletionError>,
    },
    /// The checkpoint to resume from lacks a training key, or holds an unreadable one.
    #[error("{}: no readable `{key}`", path.display())]
    CheckpointKey {
        /// The checkpoint.
        path: PathBuf,
        /// The metadata key, e.g. `train.step`.
        key: &'static str,
    },
    /// Resuming with a configuration that differs from the run's in more than its length.
    #[error("resuming: the configuration differs from the run in {} in field {field}", run.display())]
    ConfigChanged {
        /// The run directory.
        run: PathBuf,
        /// The first differing field and both values.
        field: String,
    },
    /// Resuming on a dataset with another number of training samples.
    #[error(
        "resuming: {} was trained on {} training samples, {} has {now}",
        run.display(),
        stored.as_deref().unwrap_or("?"),
        data.display()
    )]
    SamplesChanged {
        /// The run directory.
        run: PathBuf,
        /// The count the checkpoint records, if any.
        stored: Option<String>,
        /// The dataset given now.
        data: PathBuf,
        /// Its training samples.
        now: usize,
    },
    /// Resuming with another validation set than the run began with.
    #[error("resuming: {} validated on {stored}, this run would validate on {now}", run.display())]
    ValidationChanged {
        /// The run directory.
        run: PathBuf,
        /// Where the run validated (`test split` or a path).
        stored: String,
        /// Where this call would validate.
        now: String,
    },
    /// Stale temporary files in the run directory could not be removed.
    #[error("cleaning {}", path.display())]
    Clean {
        /// The run directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<cloud::CloudError>,
    },
    /// A directory could not be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The log could not be created.
    #[error("creating {}", path.display())]
    CreateLog {
        /// The log file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The log could not be opened for appending.
    #[error("opening {}", path.display())]
    OpenLog {
        /// The log file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A line could not be appended to the log.
    #[error("writing {}", path.display())]
    WriteLog {
        /// The log file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A text file (`config.toml`, the truncated log) could not be written atomically.
    #[error("writing {}", path.display())]
    WriteFile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<cloud::CloudError>,
    },
    /// A checkpoint could not be written.
    #[error("writing {}", path.display())]
    SaveCheckpoint {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<CompletionError>,
    },
    /// A training step failed; nothing of it was saved.
    #[error(
        "step {step} failed{}; stopped ({checkpoint})",
        parameter.as_ref().map(|l| format!(" (non-finite parameter {l})")).unwrap_or_default()
    )]
    StepFailed {
        /// The step (1-based).
        step: u64,
        /// The first non-finite parameter after it, if any.
        parameter: Option<String>,
        /// Whether the last checkpoint is intact, in words.
        checkpoint: String,
        /// Why.
        #[source]
        source: Box<CompletionError>,
    },
    /// A step's loss or parameters became non-finite; the run stopped without saving it.
    #[error(
        "non-finite training at step {step}: loss {loss}, first non-finite parameter {}; stopped without saving ({checkpoint})",
        parameter.as_deref().unwrap_or("none (the loss itself)")
    )]
    NonFinite {
        /// The step (1-based).
        step: u64,
        /// Its loss.
        loss: f64,
        /// The first non-finite parameter, if any (otherwise the loss itself).
        parameter: Option<String>,
        /// Whether the last checkpoint is intact, in words.
        checkpoint: String,
    },
    /// A sample's augmentation could not be drawn.
    #[error("augmenting sample {sample}")]
    Augment {
        /// The sample's index in the manifest.
        sample: usize,
        /// Why.
        #[source]
        source: Box<dataset::DatasetError>,
    },
    /// A sample's inference frame could not be estimated from its partial cloud.
    #[error("sample {sample}: estimating its frame")]
    EstimateFrame {
        /// The sample's index in the manifest.
        sample: usize,
        /// Why.
        #[source]
        source: Box<CompletionError>,
    },
    /// A sample's cloud could not be resampled to the network's size.
    #[error("resampling sample {sample}")]
    Resample {
        /// The sample's index in the manifest.
        sample: usize,
        /// Why.
        #[source]
        source: Box<cloud::CloudError>,
    },
    /// A training partial cannot be normalised (too few or degenerate points).
    #[error("sample {sample} ({object}): partial cloud")]
    Normalisation {
        /// The sample's index in the manifest.
        sample: usize,
        /// Its object.
        object: String,
        /// Why.
        #[source]
        source: Box<cloud::CloudError>,
    },
    /// There was no training pair to measure the partial → complete normalisation on.
    #[error("no training pair to measure the normalisation on")]
    NoNormalisationSample,
    /// Reading the dataset failed.
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    /// A network or checkpoint call failed.
    #[error(transparent)]
    Completion(#[from] CompletionError),
    /// A geometry step failed.
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// A validation metric failed.
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// The optimiser could not be built.
    #[error(transparent)]
    Nn(#[from] nn::NnError),
}

impl From<ConfigError> for TrainError {
    fn from(e: ConfigError) -> Self {
        TrainError::InvalidConfig(Box::new(e))
    }
}
