//! The AtlasNet baseline (Groueix et al., "AtlasNet: A Papier-Mâché Approach to Learning 3D
//! Surface Generation", CVPR 2018) and its encoder, which MSN reuses.
//!
//! [`AtlasNetEncoder`] is AtlasNet's (and MSN's) `PointNetfeat` plus bottleneck: point-wise
//! `3 → 64 → 128 → 1024`, each `Linear + BatchNorm1d`, ReLU on all but the last (`x =
//! bn3(conv3(x))`), a max-pool over the points, then `Linear(1024 → 1024) + BatchNorm1d + ReLU`
//! on the pooled vector. Widths come from [`EncoderWidths::point`] and [`EncoderWidths::latent`]
//! (the bottleneck keeps the latent width, as AtlasNet's and MSN's `bottleneck_size = 1024`
//! does). Parameters: `encoder.conv{i}`/`encoder.bn{i}` and `encoder.bottleneck.conv1`/`bn1`.
//!
//! [`AtlasNet`] is that encoder and the [manifold decoder](crate::ManifoldDecoder): each
//! surface is AtlasNet's `PointGenCon` (`[latent ⊕ 2-D grid] → 1026 → 513 → 256 → 3`, tanh)
//! over U(0, 1)² seeds drawn afresh on every pass — the decoder's `flat` seeds, which is what
//! [`NetConfig::paper`](crate::NetConfig::paper)`(Architecture::AtlasNet)` sets. AtlasNet trains on Chamfer
//! distance; the harness passes the loss, and Chamfer-L2 ([`crate::Loss::ChamferL2`]) is the
//! one that reproduces AtlasNet's training.

use crate::decoder::ManifoldDecoder;
use crate::encoder::{EncoderWidths, check_input};
use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::{ChainScratch, pool_chain, run_chain};
use crate::loss::Loss;
use crate::model::ModelConfig;
use crate::pointwise::{Activation, PointwiseStack, StackSpec};
use nn::{Adam, Mode, Par, ParamStore};
use rand::Rng;

/// AtlasNet's PointNet encoder with its linear bottleneck.
#[derive(Clone, Debug)]
pub struct AtlasNetEncoder {
    points: PointwiseStack,
    argmax: Vec<u32>,
    pooled: Vec<f32>,
    bottleneck: PointwiseStack,
    shape: Option<(usize, usize)>,
}

impl AtlasNetEncoder {
    /// Registers `encoder.*` for `3 → point… → latent` and the `latent → latent` bottleneck.
    pub fn new(store: &mut ParamStore, widths: &EncoderWidths) -> Result<Self> {
        let mut w = vec![3];
        w.extend_from_slice(&widths.point);
        w.push(widths.latent);
        let points = PointwiseStack::new(
            store,
            StackSpec {
                prefix: "encoder",
                first_index: 1,
                widths: &w,
                last_bn: true,
                last_act: Activation::Identity,
            },
        )?;
        let bottleneck = PointwiseStack::new(
            store,
            StackSpec {
                prefix: "encoder.bottleneck",
                first_index: 1,
                widths: &[widths.latent, widths.latent],
                last_bn: true,
                last_act: Activation::Relu,
            },
        )?;
        Ok(AtlasNetEncoder {
            points,
            argmax: Vec::new(),
            pooled: Vec::new(),
            bottleneck,
            shape: None,
        })
    }

    /// Latent width.
    pub fn latent(&self) -> usize {
        self.bottleneck.c_out()
    }

    /// `input [batch, points, 3]` → latent `[batch, latent]`.
    pub fn forward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        par: Par,
    ) -> Result<&[f32]> {
        check_input(input, batch, points)?;
        self.shape = None;
        self.points
            .forward(store, input, batch * points, mode, par)?;
        let c = self.points.c_out();
        self.pooled.resize(batch * c, 0.0);
        nn::max_pool_points_forward(
            &mut self.pooled,
            &mut self.argmax,
            self.points.output(),
            batch,
            points,
            c,
            par,
        )?;
        self.bottleneck
            .forward(store, &self.pooled, batch, mode, par)?;
        self.shape = Some((batch, points));
        Ok(self.bottleneck.output())
    }

    /// The evaluation-mode latent of `input [batch, points, 3]`, keeping nothing: the
    /// point-wise layers run in row chunks with the last one fused into the max-pool, then the
    /// bottleneck over the pooled vectors.
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        check_input(input, batch, points)?;
        let layers = self.points.frozen(store)?;
        let pooled = pool_chain(&layers, layers.len() - 1, input, batch, points, par)?;
        let bottleneck = self.bottleneck.frozen(store)?;
        let mut scratch = ChainScratch::default();
        Ok(run_chain(&bottleneck, &pooled, batch, &mut scratch, par)?.to_vec())
    }

    /// Adds every parameter's gradient for `d_latent [batch, latent]` into the store.
    pub fn backward(&mut self, store: &mut ParamStore, d_latent: &[f32], par: Par) -> Result<()> {
        let (batch, points) = self.shape.ok_or(CompletionError::NoForward {
            what: "AtlasNetEncoder",
        })?;
        let c = self.latent();
        check_shape("d_latent", d_latent.len(), batch * c, || {
            format!("[batch={batch}, latent={c}]")
        })?;
        let cp = self.points.c_out();
        let mut d_pooled = vec![0.0f32; batch * cp];
        self.bottleneck
            .backward(store, d_latent, Some(&mut d_pooled), par)?;
        let mut d_points = vec![0.0f32; batch * points * cp];
        nn::max_pool_points_backward(&mut d_points, &d_pooled, &self.argmax, batch, points, cp)?;
        self.points.backward(store, &d_points, None, par)
    }
}

/// The AtlasNet completion baseline: [`AtlasNetEncoder`] and the manifold decoder.
#[derive(Clone, Debug)]
pub struct AtlasNet {
    /// All parameters, gradients and BatchNorm statistics.
    pub store: ParamStore,
    config: ModelConfig,
    encoder: AtlasNetEncoder,
    decoder: ManifoldDecoder,
    /// Parallelism of the products.
    pub par: Par,
    batch: Option<usize>,
}

crate::net::impl_completion_model!(AtlasNet);

impl AtlasNet {
    /// A model with parameters initialised from `seed`. The encoder kind in `config` must be
    /// `mlp` (AtlasNet's encoder is a PointNet); its widths and the decoder come from `config`.
    pub fn new(config: ModelConfig, seed: u64, par: Par) -> Result<Self> {
        require_pointnet(&config, "atlasnet")?;
        let mut store = ParamStore::new(seed);
        let encoder = AtlasNetEncoder::new(&mut store, &config.encoder_widths)?;
        let decoder = ManifoldDecoder::new(&mut store, encoder.latent(), config.decoder.clone())?;
        Ok(AtlasNet {
            store,
            config,
            encoder,
            decoder,
            par,
            batch: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Points per output cloud.
    pub fn output_points(&self) -> usize {
        self.config.decoder.output_points
    }

    /// Completes `input [batch, points, 3]` into `[batch, output_points, 3]`; `rng` draws the
    /// seed grids.
    pub fn forward<R: Rng>(
        &mut self,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
    ) -> Result<&[f32]> {
        self.batch = None;
        let latent = self
            .encoder
            .forward(&mut self.store, input, batch, points, mode, self.par)?
            .to_vec();
        self.decoder
            .forward(&mut self.store, &latent, batch, mode, rng, self.par)?;
        self.batch = Some(batch);
        Ok(self.decoder.last_output())
    }

    /// The evaluation-mode completion, keeping nothing (see [`crate::TransSc::infer`]).
    pub fn infer<R: Rng>(
        &self,
        input: &[f32],
        batch: usize,
        points: usize,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        let latent = self
            .encoder
            .infer(&self.store, input, batch, points, self.par)?;
        self.decoder
            .infer(&self.store, &latent, batch, rng, self.par)
    }

    /// Adds every parameter's gradient for `d_output [batch, output_points, 3]` into the store.
    pub fn backward(&mut self, d_output: &[f32]) -> Result<()> {
        let batch = self
            .batch
            .ok_or(CompletionError::NoForward { what: "AtlasNet" })?;
        let mut d_latent = vec![0.0f32; batch * self.encoder.latent()];
        self.decoder
            .backward(&mut self.store, d_output, &mut d_latent, self.par)?;
        self.encoder.backward(&mut self.store, &d_latent, self.par)
    }

    /// One optimisation step with `loss` (AtlasNet's own: Chamfer); returns the loss before
    /// the update.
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
    ) -> Result<f64> {
        let n = self.output_points();
        let pred = self.forward(input, batch, points, Mode::Train, rng)?;
        let (value, d_output) = loss.evaluate(pred, target, batch, n, target_points)?;
        self.store.zero_grad();
        self.backward(&d_output)?;
        adam.step(&mut self.store, self.par)?;
        Ok(value)
    }
}

pub(crate) fn require_pointnet(config: &ModelConfig, architecture: &str) -> Result<()> {
    if config.encoder != crate::EncoderKind::PointNet {
        return Err(crate::error::invalid(
            "encoder",
            format!(
                "{architecture} uses AtlasNet's PointNet encoder; set the encoder to `mlp` \
                 (got `{}`)",
                config.encoder.name()
            ),
        ));
    }
    Ok(())
}
