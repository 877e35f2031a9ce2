//! One handle over every completion network the harness trains and compares: which
//! [`Architecture`] it is, its configuration as one serialisable [`NetConfig`], and checkpoints
//! that carry that configuration so a file can be loaded without knowing what it holds.
//!
//! Training, evaluation and inference tools (`xtask train`, `eval-completion`, `complete`) go
//! through [`CompletionNet`] only; adding a baseline means adding an [`Architecture`] and its
//! arm here, not touching the tools.
//!
//! A checkpoint's safetensors header holds `transsc.format` ([`CHECKPOINT_FORMAT`]) and
//! `transsc.config` (the [`NetConfig`] as JSON). Loading checks both before any tensor, then
//! that every tensor's name and shape match the network the configuration builds, so a file of
//! another architecture or version is refused with a message naming the mismatch.

use std::collections::HashMap;
use std::path::Path;

use crate::checkpoint::{
    load_checkpoint, load_training_checkpoint, save_checkpoint, save_training_checkpoint,
};
use crate::error::{CompletionError, Result};
use crate::loss::Loss;
use crate::model::{ModelConfig, TransSc};
use nn::{Adam, AdamConfig, Mode, Par, ParamStore};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Version of the checkpoint header layout; bumped when a [`NetConfig`] field changes meaning.
pub const CHECKPOINT_FORMAT: &str = "transsc-checkpoint-1";
/// Metadata key of [`CHECKPOINT_FORMAT`].
pub const FORMAT_KEY: &str = "transsc.format";
/// Metadata key of the JSON [`NetConfig`].
pub const CONFIG_KEY: &str = "transsc.config";

/// The network families of the paper's comparison. Names (CLI `--model`, configs,
/// checkpoints): `transsc`, `atlasnet`, `msn`, `msn-fusion`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Architecture {
    /// An encoder (MLP, TMLP, ...) and the manifold decoder: TransSC and its encoder ablations.
    #[serde(rename = "transsc")]
    TransSc,
}

impl Architecture {
    /// Every architecture.
    pub const ALL: [Architecture; 1] = [Architecture::TransSc];

    /// The architecture's name.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::TransSc => "transsc",
        }
    }
}

impl std::str::FromStr for Architecture {
    type Err = CompletionError;

    fn from_str(s: &str) -> Result<Self> {
        Architecture::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| {
                crate::error::invalid(
                    "model",
                    format!(
                        "unknown model {s:?}; expected one of {}",
                        Architecture::ALL.map(|a| a.name()).join(", ")
                    ),
                )
            })
    }
}

/// Everything that fixes a network: its architecture and that architecture's sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// Which family.
    pub architecture: Architecture,
    /// Encoder and decoder sizes.
    pub model: ModelConfig,
}

impl NetConfig {
    /// A TransSC-family network with the given sizes.
    pub fn transsc(model: ModelConfig) -> Self {
        NetConfig {
            architecture: Architecture::TransSc,
            model,
        }
    }

    /// The configuration as the JSON stored in checkpoints.
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialisation cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses [`NetConfig::to_json`]'s output; `origin` names where it came from in errors.
    pub fn from_json(json: &str, origin: &Path) -> Result<Self> {
        serde_json::from_str(json).map_err(|e| CompletionError::Checkpoint {
            path: origin.to_path_buf(),
            message: format!("`{CONFIG_KEY}` is not a network configuration: {e}"),
        })
    }
}

/// What one training step measured. `loss` is what was minimised; `terms` break it down by
/// name (e.g. MSN's coarse and fine EMD and its expansion penalty) and are empty for
/// single-term losses.
#[derive(Clone, Debug, PartialEq)]
pub struct StepLosses {
    /// The minimised batch loss, before the update.
    pub loss: f64,
    /// Named parts of `loss`, each as it entered the sum (already weighted).
    pub terms: Vec<(&'static str, f64)>,
}

#[derive(Clone, Debug)]
enum Inner {
    TransSc(Box<TransSc>),
}

/// A completion network of any [`Architecture`].
#[derive(Clone, Debug)]
pub struct CompletionNet {
    config: NetConfig,
    inner: Inner,
}

impl CompletionNet {
    /// A network with parameters initialised from `seed`.
    pub fn new(config: NetConfig, seed: u64, par: Par) -> Result<Self> {
        let inner = match config.architecture {
            Architecture::TransSc => {
                Inner::TransSc(Box::new(TransSc::new(config.model.clone(), seed, par)?))
            }
        };
        Ok(CompletionNet { config, inner })
    }

    /// The configuration.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// Parameters, gradients and buffers.
    pub fn store(&self) -> &ParamStore {
        match &self.inner {
            Inner::TransSc(m) => &m.store,
        }
    }

    /// Mutable parameters, gradients and buffers.
    pub fn store_mut(&mut self) -> &mut ParamStore {
        match &mut self.inner {
            Inner::TransSc(m) => &mut m.store,
        }
    }

    /// Sets the parallelism of the matrix products.
    pub fn set_par(&mut self, par: Par) {
        match &mut self.inner {
            Inner::TransSc(m) => m.par = par,
        }
    }

    /// Points per output cloud.
    pub fn output_points(&self) -> usize {
        match &self.inner {
            Inner::TransSc(m) => m.output_points(),
        }
    }

    /// Completes `input [batch, points, 3]` (normalised coordinates) into
    /// `[batch, output_points, 3]`; `rng` supplies seed points and dropout masks.
    pub fn forward<R: Rng>(
        &mut self,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
    ) -> Result<&[f32]> {
        match &mut self.inner {
            Inner::TransSc(m) => m.forward(input, batch, points, mode, rng),
        }
    }

    /// One optimisation step: forward in training mode, `loss` against `target
    /// [batch, target_points, 3]` (plus the architecture's own terms), backward, Adam update.
    #[allow(clippy::too_many_arguments)]
    pub fn train_step<R: Rng>(
        &mut self,
        adam: &mut Adam,
        loss: &Loss,
        input: &[f32],
        target: &[f32],
        batch: usize,
        points: usize,
        target_points: usize,
        rng: &mut R,
    ) -> Result<StepLosses> {
        match &mut self.inner {
            Inner::TransSc(m) => {
                let value =
                    m.train_step(adam, loss, input, target, batch, points, target_points, rng)?;
                Ok(StepLosses {
                    loss: value,
                    terms: Vec::new(),
                })
            }
        }
    }

    /// The name of the first parameter whose value or gradient is NaN or infinite, so a
    /// diverging run can say which layer broke.
    pub fn first_non_finite(&self) -> Option<String> {
        let store = self.store();
        let (values, grads) = (store.values(), store.grads());
        store.param_entries().iter().find_map(|e| {
            let r = e.offset..e.offset + e.len;
            if values[r.clone()].iter().any(|v| !v.is_finite()) {
                Some(format!("{} (value)", e.name))
            } else if grads[r].iter().any(|v| !v.is_finite()) {
                Some(format!("{} (gradient)", e.name))
            } else {
                None
            }
        })
    }

    fn metadata(&self, extra: Option<HashMap<String, String>>) -> HashMap<String, String> {
        let mut metadata = extra.unwrap_or_default();
        metadata.insert(FORMAT_KEY.to_string(), CHECKPOINT_FORMAT.to_string());
        metadata.insert(CONFIG_KEY.to_string(), self.config.to_json());
        metadata
    }

    /// Writes the weights and the configuration (plus `extra` metadata) atomically.
    pub fn save(&self, path: &Path, extra: Option<HashMap<String, String>>) -> Result<()> {
        save_checkpoint(self.store(), path, Some(self.metadata(extra)))
    }

    /// [`CompletionNet::save`] plus Adam's state, for resuming.
    pub fn save_training(
        &self,
        adam: &Adam,
        path: &Path,
        extra: Option<HashMap<String, String>>,
    ) -> Result<()> {
        save_training_checkpoint(self.store(), adam, path, Some(self.metadata(extra)))
    }

    /// Loads a checkpoint written by [`CompletionNet::save`] or
    /// [`CompletionNet::save_training`] (the optimiser state is ignored), building the network
    /// its header describes. Returns the network and the remaining metadata.
    pub fn load(path: &Path, par: Par) -> Result<(Self, HashMap<String, String>)> {
        let config = read_config(path)?;
        let mut net = CompletionNet::new(config, 0, par)?;
        let metadata = load_checkpoint(net.store_mut(), path)?.unwrap_or_default();
        Ok((net, without_own_keys(metadata)))
    }

    /// Loads a checkpoint written by [`CompletionNet::save_training`] with its optimiser.
    pub fn load_training(
        path: &Path,
        par: Par,
        adam: AdamConfig,
    ) -> Result<(Self, Adam, HashMap<String, String>)> {
        let config = read_config(path)?;
        let mut net = CompletionNet::new(config, 0, par)?;
        let (adam, metadata) = load_training_checkpoint(net.store_mut(), path, adam)?;
        Ok((net, adam, without_own_keys(metadata.unwrap_or_default())))
    }
}

fn without_own_keys(mut metadata: HashMap<String, String>) -> HashMap<String, String> {
    metadata.remove(FORMAT_KEY);
    metadata.remove(CONFIG_KEY);
    metadata
}

/// The [`NetConfig`] in a checkpoint's header, checked for the format version.
pub fn read_config(path: &Path) -> Result<NetConfig> {
    let metadata = crate::checkpoint::read_metadata(path)?;
    let bad = |message: String| CompletionError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    match metadata.get(FORMAT_KEY) {
        Some(f) if f == CHECKPOINT_FORMAT => {}
        Some(f) => {
            return Err(bad(format!(
                "format {f:?}; this build reads {CHECKPOINT_FORMAT:?}"
            )));
        }
        None => {
            return Err(bad(format!(
                "no `{FORMAT_KEY}` in the header: not a transsc-rs network checkpoint"
            )));
        }
    }
    let json = metadata
        .get(CONFIG_KEY)
        .ok_or_else(|| bad(format!("no `{CONFIG_KEY}` in the header")))?;
    NetConfig::from_json(json, path)
}
