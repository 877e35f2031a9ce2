//! [`EvalError`]: what can go wrong running an experiment, with the step it was in.

use std::path::{Path, PathBuf};

/// An experiment's failure: a library's own error, or one wrapped in the step that met it
/// ([`EvalError::Context`], printed as `step: cause` by an error chain, as anyhow's
/// `context` does).
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Reading, writing or processing a cloud or mesh.
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// A distance between clouds.
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// Building or reading a dataset.
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    /// Loading or running a completion network.
    #[error(transparent)]
    Completion(#[from] completion::CompletionError),
    /// Training a completion network, or reading its batches (boxed: it is the largest
    /// error here, and every result of this crate would carry its size).
    #[error(transparent)]
    Train(Box<completion::train::TrainError>),
    /// Proposing grasps.
    #[error(transparent)]
    Grasp(#[from] grasp_proposal::GraspError),
    /// Scoring grasps.
    #[error(transparent)]
    Quality(#[from] grasp_quality::QualityError),
    /// Simulating grasps or recording them.
    #[error(transparent)]
    Sim(#[from] grasp_sim::SimError),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Writing JSON.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A setting or an input the experiment cannot run with; the text says which and why.
    #[error("{0}")]
    Invalid(String),
    /// A count that must be positive is 0.
    #[error("{setting} must be at least 1")]
    ZeroCount {
        /// The setting, as the configuration names it (`views`, `threads`).
        setting: &'static str,
    },
    /// The checkpoint to run does not exist.
    #[error(
        "checkpoint {} not found (train one with `cargo xtask train`, see README)",
        path.display()
    )]
    CheckpointNotFound {
        /// The checkpoint asked for, or the shipped one.
        path: PathBuf,
    },
    /// No checkpoint was given, and the shipped one it would default to is missing.
    #[error(
        "no checkpoint given and the shipped checkpoint {} is missing ({}); give a \
         checkpoint such as RUN/checkpoint.safetensors (train one with `cargo xtask train`, \
         see README)",
        crate::shipped::SHIPPED_CHECKPOINT,
        path.display()
    )]
    NoShippedCheckpoint {
        /// Where the shipped checkpoint was looked for.
        path: PathBuf,
    },
    /// Model names were given, but not one per checkpoint.
    #[error("{names} model names for {checkpoints} checkpoints")]
    NameCount {
        /// Names given.
        names: usize,
        /// Checkpoints given.
        checkpoints: usize,
    },
    /// Two checkpoints would be reported under one model name.
    #[error("two models are named {name:?}; give a name for each checkpoint")]
    DuplicateName {
        /// The name.
        name: String,
    },
    /// `source`, met while doing `step`.
    #[error("{step}")]
    Context {
        /// What the experiment was doing.
        step: String,
        /// Why it failed.
        #[source]
        source: Box<EvalError>,
    },
}

impl From<completion::train::TrainError> for EvalError {
    fn from(e: completion::train::TrainError) -> EvalError {
        EvalError::Train(Box::new(e))
    }
}

impl EvalError {
    /// An [`EvalError::Io`] for `path`.
    pub fn io(path: &Path, source: std::io::Error) -> EvalError {
        EvalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// `err` and its causes joined by `: ` (what anyhow's `{:#}` prints).
pub fn chain_text(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut cause = err.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// Results of this crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;

/// `context` / `with_context` for any result whose error converts into [`EvalError`].
pub trait Context<T> {
    /// Wraps the error in `step`.
    fn context(self, step: impl Into<String>) -> Result<T>;
    /// Wraps the error in the step `step()` names, built only on failure.
    fn with_context<S: Into<String>>(self, step: impl FnOnce() -> S) -> Result<T>;
}

impl<T, E: Into<EvalError>> Context<T> for std::result::Result<T, E> {
    fn context(self, step: impl Into<String>) -> Result<T> {
        self.map_err(|e| EvalError::Context {
            step: step.into(),
            source: Box::new(e.into()),
        })
    }

    fn with_context<S: Into<String>>(self, step: impl FnOnce() -> S) -> Result<T> {
        self.map_err(|e| EvalError::Context {
            step: step().into(),
            source: Box::new(e.into()),
        })
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, step: impl Into<String>) -> Result<T> {
        self.ok_or_else(|| EvalError::Invalid(step.into()))
    }

    fn with_context<S: Into<String>>(self, step: impl FnOnce() -> S) -> Result<T> {
        self.ok_or_else(|| EvalError::Invalid(step().into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn context_prints_the_step_and_keeps_the_cause() {
        let err = Err::<(), _>(EvalError::Invalid("no pairs".into()))
            .context("building the held-out dataset")
            .unwrap_err();
        assert_eq!(err.to_string(), "building the held-out dataset");
        assert_eq!(err.source().unwrap().to_string(), "no pairs");
        let none = None::<u8>.context("unknown gripper `x`").unwrap_err();
        assert!(matches!(none, EvalError::Invalid(ref s) if s == "unknown gripper `x`"));
    }
}
