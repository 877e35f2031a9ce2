//! One handle over every completion network the harness trains and compares: which
//! [`Architecture`] it is, its configuration as one serialisable [`NetConfig`], and checkpoints
//! that carry that configuration so a file can be loaded without knowing what it holds.
//!
//! Training, evaluation and inference tools (`xtask train`, `eval-completion`, `complete`) go
//! through [`CompletionNet`] only; adding a baseline means implementing [`CompletionModel`]
//! for it and adding an [`Architecture`] and its arm in [`CompletionNet::new`], not touching
//! the tools.
//!
//! A checkpoint's safetensors header holds `transsc.format` ([`CHECKPOINT_FORMAT`]) and
//! `transsc.config` (the [`NetConfig`] as JSON). Loading checks both before any tensor, then
//! that every tensor's name and shape match the network the configuration builds, so a file of
//! another architecture or version is refused with a message naming the mismatch.

use std::collections::HashMap;
use std::path::Path;

use crate::atlasnet::AtlasNet;
use crate::checkpoint::{
    load_checkpoint, load_training_checkpoint, save_checkpoint, save_training_checkpoint,
};
use crate::decoder::SeedKind;
use crate::encoder::EncoderKind;
use crate::error::{CompletionError, Result};
use crate::loss::Loss;
use crate::model::{ModelConfig, TransSc};
use crate::msn::{Msn, MsnConfig};
use nn::{Adam, AdamConfig, Mode, Par, ParamStore};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

/// Version of the checkpoint header layout; bumped when a [`NetConfig`] field changes meaning.
pub const CHECKPOINT_FORMAT: &str = "transsc-checkpoint-1";
/// Metadata key of [`CHECKPOINT_FORMAT`].
pub const FORMAT_KEY: &str = "transsc.format";
/// Metadata key of the JSON [`NetConfig`].
pub const CONFIG_KEY: &str = "transsc.config";

/// The network families of the paper's comparison. Names (CLI `--model`, configs,
/// checkpoints): `transsc`, `atlasnet`, `msn`, `msn-fusion`.
///
/// Training losses: the harness passes one [`Loss`]. The papers train TransSC and both MSNs
/// with EMD ([`Loss::Emd`]; MSN adds its expansion penalty itself) and AtlasNet with Chamfer
/// ([`Loss::ChamferL2`]); [`Architecture::trains_with_chamfer`] says which.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Architecture {
    /// An encoder (MLP, CMLP, MSF, TMLP) and the manifold decoder: TransSC and its encoder
    /// ablations ([`TransSc`]).
    #[serde(rename = "transsc")]
    TransSc,
    /// AtlasNet's PointNet encoder and the manifold decoder over 2-D grids ([`AtlasNet`]).
    #[serde(rename = "atlasnet")]
    AtlasNet,
    /// MSN's morphing stage with its expansion penalty; the coarse cloud is the output
    /// ([`Msn`]).
    #[serde(rename = "msn")]
    Msn,
    /// MSN with minimum-density sampling of input ∪ coarse and residual refinement; the fine
    /// cloud is the output ([`Msn`]).
    #[serde(rename = "msn-fusion")]
    MsnFusion,
}

impl Architecture {
    /// Every architecture.
    pub const ALL: [Architecture; 4] = [
        Architecture::TransSc,
        Architecture::AtlasNet,
        Architecture::Msn,
        Architecture::MsnFusion,
    ];

    /// The architecture's name.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::TransSc => "transsc",
            Architecture::AtlasNet => "atlasnet",
            Architecture::Msn => "msn",
            Architecture::MsnFusion => "msn-fusion",
        }
    }

    /// Whether the architecture's paper trains it with Chamfer distance (AtlasNet) rather
    /// than EMD (TransSC, MSN).
    pub fn trains_with_chamfer(self) -> bool {
        self == Architecture::AtlasNet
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
    /// Encoder and decoder sizes. AtlasNet and MSN use AtlasNet's PointNet encoder, so their
    /// `encoder` must be `mlp`; its `point` and `latent` widths apply.
    pub model: ModelConfig,
    /// MSN's expansion-penalty, sampling and refinement settings (ignored by the other
    /// architectures; MSN's values when absent).
    #[serde(default)]
    pub msn: MsnConfig,
}

impl NetConfig {
    /// A network of the given family and sizes, with MSN's own settings.
    pub fn new(architecture: Architecture, model: ModelConfig) -> Self {
        NetConfig {
            architecture,
            model,
            msn: MsnConfig::default(),
        }
    }

    /// A TransSC-family network with the given sizes.
    pub fn transsc(model: ModelConfig) -> Self {
        Self::new(Architecture::TransSc, model)
    }

    /// A baseline with its paper's sizes: AtlasNet's/MSN's PointNet encoder (64-128-1024 and a
    /// 1024 bottleneck), 16 surfaces of 2-D U(0, 1) grids with widths 1026-513-256, 2048
    /// points, and for MSN λ = 0.1, α = 1.5 and the 64-128-1024 / 512-256-128 refinement.
    /// For `transsc` this is TMLP with flat seeds.
    pub fn paper(architecture: Architecture) -> Self {
        let encoder = match architecture {
            Architecture::TransSc => EncoderKind::Tmlp,
            _ => EncoderKind::PointNet,
        };
        Self::new(architecture, ModelConfig::paper(encoder, SeedKind::Flat))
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

/// What every completion network does, whatever its architecture (as candle's `Module`):
/// implemented by [`TransSc`], [`AtlasNet`] and [`Msn`]; [`CompletionNet`] holds one and
/// forwards each call to it once.
///
/// The random source is a `dyn RngCore` so that the trait is object safe; the draws are
/// those of the generator passed in, so the results equal the networks' own generic
/// methods'.
pub trait CompletionModel {
    /// Parameters, gradients and buffers.
    fn store(&self) -> &ParamStore;

    /// Mutable parameters, gradients and buffers.
    fn store_mut(&mut self) -> &mut ParamStore;

    /// Sets the parallelism of the matrix products.
    fn set_par(&mut self, par: Par);

    /// Points per output cloud.
    fn output_points(&self) -> usize;

    /// Completes `input [batch, points, 3]` into `[batch, output_points, 3]`
    /// ([`CompletionNet::forward`]).
    fn forward(
        &mut self,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut dyn RngCore,
    ) -> Result<&[f32]>;

    /// The evaluation-mode completion without touching the network
    /// ([`CompletionNet::infer`]).
    fn infer(
        &self,
        input: &[f32],
        batch: usize,
        points: usize,
        rng: &mut dyn RngCore,
    ) -> Result<Vec<f32>>;

    /// Adds every parameter's gradient for `d_output`, the gradient of the last forward
    /// pass's final cloud ([`CompletionNet::backward`]).
    fn backward(&mut self, d_output: &[f32]) -> Result<()>;

    /// One optimisation step ([`CompletionNet::train_step`]).
    #[allow(clippy::too_many_arguments)]
    fn train_step(
        &mut self,
        adam: &mut Adam,
        loss: &Loss,
        input: &[f32],
        target: &[f32],
        batch: usize,
        points: usize,
        target_points: usize,
        rng: &mut dyn RngCore,
    ) -> Result<StepLosses>;
}

/// Implements [`CompletionModel`] for a network with a `store` and a `par` field and inherent
/// `output_points`, `forward` and `infer` methods: those trait methods call them.
/// `backward` and `train_step` are the inherent ones of a single-term loss (TransSC,
/// AtlasNet), or given in braces after the type (MSN).
macro_rules! impl_completion_model {
    ($net:ty) => {
        $crate::net::impl_completion_model!($net {
            fn backward(&mut self, d_output: &[f32]) -> $crate::error::Result<()> {
                <$net>::backward(self, d_output)
            }

            fn train_step(
                &mut self,
                adam: &mut nn::Adam,
                loss: &$crate::loss::Loss,
                input: &[f32],
                target: &[f32],
                batch: usize,
                points: usize,
                target_points: usize,
                mut rng: &mut dyn rand::RngCore,
            ) -> $crate::error::Result<$crate::net::StepLosses> {
                let loss = <$net>::train_step(
                    self,
                    adam,
                    loss,
                    input,
                    target,
                    batch,
                    points,
                    target_points,
                    &mut rng,
                )?;
                Ok($crate::net::StepLosses {
                    loss,
                    terms: Vec::new(),
                })
            }
        });
    };
    ($net:ty { $($own:tt)* }) => {
        impl $crate::net::CompletionModel for $net {
            fn store(&self) -> &nn::ParamStore {
                &self.store
            }

            fn store_mut(&mut self) -> &mut nn::ParamStore {
                &mut self.store
            }

            fn set_par(&mut self, par: nn::Par) {
                self.par = par;
            }

            fn output_points(&self) -> usize {
                <$net>::output_points(self)
            }

            fn forward(
                &mut self,
                input: &[f32],
                batch: usize,
                points: usize,
                mode: nn::Mode,
                mut rng: &mut dyn rand::RngCore,
            ) -> $crate::error::Result<&[f32]> {
                <$net>::forward(self, input, batch, points, mode, &mut rng)
            }

            fn infer(
                &self,
                input: &[f32],
                batch: usize,
                points: usize,
                mut rng: &mut dyn rand::RngCore,
            ) -> $crate::error::Result<Vec<f32>> {
                <$net>::infer(self, input, batch, points, &mut rng)
            }

            $($own)*
        }
    };
}
pub(crate) use impl_completion_model;

#[derive(Clone, Debug)]
enum Inner {
    TransSc(Box<TransSc>),
    AtlasNet(Box<AtlasNet>),
    Msn(Box<Msn>),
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
            Architecture::AtlasNet => {
                Inner::AtlasNet(Box::new(AtlasNet::new(config.model.clone(), seed, par)?))
            }
            Architecture::Msn | Architecture::MsnFusion => Inner::Msn(Box::new(Msn::new(
                config.model.clone(),
                config.msn.clone(),
                config.architecture == Architecture::MsnFusion,
                seed,
                par,
            )?)),
        };
        Ok(CompletionNet { config, inner })
    }

    /// The configuration.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// The network behind the handle.
    fn model(&self) -> &dyn CompletionModel {
        match &self.inner {
            Inner::TransSc(m) => m.as_ref(),
            Inner::AtlasNet(m) => m.as_ref(),
            Inner::Msn(m) => m.as_ref(),
        }
    }

    /// The network behind the handle, mutably.
    fn model_mut(&mut self) -> &mut dyn CompletionModel {
        match &mut self.inner {
            Inner::TransSc(m) => m.as_mut(),
            Inner::AtlasNet(m) => m.as_mut(),
            Inner::Msn(m) => m.as_mut(),
        }
    }

    /// Parameters, gradients and buffers.
    pub fn store(&self) -> &ParamStore {
        self.model().store()
    }

    /// Mutable parameters, gradients and buffers.
    pub fn store_mut(&mut self) -> &mut ParamStore {
        self.model_mut().store_mut()
    }

    /// Sets the parallelism of the matrix products.
    pub fn set_par(&mut self, par: Par) {
        self.model_mut().set_par(par);
    }

    /// Points per output cloud.
    pub fn output_points(&self) -> usize {
        self.model().output_points()
    }

    /// Completes `input [batch, points, 3]` (normalised coordinates) into
    /// `[batch, output_points, 3]`: the network's final cloud (MSN fusion's fine cloud, the
    /// others' decoder output); `rng` supplies seed points and dropout masks.
    pub fn forward<R: Rng>(
        &mut self,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
    ) -> Result<&[f32]> {
        self.model_mut().forward(input, batch, points, mode, rng)
    }

    /// The evaluation-mode completion of `input [batch, points, 3]` (normalised
    /// coordinates), `[batch, output_points, 3]`, without touching the network: the
    /// inference-only path (nothing kept for a backward pass, batch norm folded into each
    /// layer's epilogue, chunked encoders, one scratch per thread in the decoder). The same
    /// values as [`forward`](Self::forward) in [`Mode::Eval`] from the same `rng` state, up to
    /// float rounding; use it for everything but training.
    pub fn infer<R: Rng>(
        &self,
        input: &[f32],
        batch: usize,
        points: usize,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        self.model().infer(input, batch, points, rng)
    }

    /// Adds every parameter's gradient for `d_output`, the gradient of the last
    /// [`forward`](Self::forward)'s output, into the store (call [`ParamStore::zero_grad`]
    /// first). Architecture-specific terms (MSN's coarse loss and expansion penalty) are not
    /// included; [`train_step`](Self::train_step) adds them.
    pub fn backward(&mut self, d_output: &[f32]) -> Result<()> {
        self.model_mut().backward(d_output)
    }

    /// The MSN network inside, for its coarse cloud and expansion penalty.
    pub fn as_msn(&self) -> Option<&Msn> {
        match &self.inner {
            Inner::Msn(m) => Some(m),
            _ => None,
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
        self.model_mut()
            .train_step(adam, loss, input, target, batch, points, target_points, rng)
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
