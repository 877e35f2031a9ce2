//! The whole completion network: an [encoder](crate::encoder) and the
//! [manifold decoder](crate::ManifoldDecoder) over one [`ParamStore`], with a training step.

use crate::decoder::{DecoderConfig, ManifoldDecoder, SeedKind};
use crate::encoder::{Encoder, EncoderKind, EncoderWidths};
use crate::error::{CompletionError, Result, check_shape};
use crate::loss::Loss;
use nn::{Adam, Mode, Par, ParamStore};
use rand::Rng;

/// Everything that fixes a model's architecture.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Encoder kind.
    pub encoder: EncoderKind,
    /// Encoder widths.
    pub encoder_widths: EncoderWidths,
    /// Decoder sizes and seeds.
    pub decoder: DecoderConfig,
}

impl ModelConfig {
    /// The paper's sizes: widths 64-128, 8-head attention at 128, a 1024-d latent, 16 surfaces
    /// of widths 1026-513-256, 2048 output points.
    pub fn paper(encoder: EncoderKind, seed: SeedKind) -> Self {
        ModelConfig {
            encoder,
            encoder_widths: EncoderWidths::paper(),
            decoder: DecoderConfig::paper(seed),
        }
    }
}

/// The TransSC completion network (or its MLP-encoder baseline).
#[derive(Clone, Debug)]
pub struct TransSc {
    /// All parameters, gradients and BatchNorm statistics.
    pub store: ParamStore,
    config: ModelConfig,
    encoder: Encoder,
    decoder: ManifoldDecoder,
    /// Parallelism of the products (the crate's own loops run on the current rayon pool).
    pub par: Par,
    batch: Option<usize>,
}

crate::net::impl_completion_model!(TransSc);

impl TransSc {
    /// A model with parameters initialised from `seed` (PyTorch's default initialisers).
    pub fn new(config: ModelConfig, seed: u64, par: Par) -> Result<Self> {
        let mut store = ParamStore::new(seed);
        let encoder = Encoder::new(&mut store, config.encoder, &config.encoder_widths)?;
        let decoder = ManifoldDecoder::new(&mut store, encoder.latent(), config.decoder.clone())?;
        Ok(TransSc {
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

    /// Completes `input [batch, points, 3]` into `[batch, output_points, 3]`, every coordinate
    /// in [-1, 1]. `rng` supplies the decoder's seed points and (training mode) the dropout
    /// masks: the same generator state gives the same output.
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
            .forward(&mut self.store, input, batch, points, mode, rng, self.par)?
            .to_vec();
        self.decoder
            .forward(&mut self.store, &latent, batch, mode, rng, self.par)?;
        self.batch = Some(batch);
        Ok(self.output())
    }

    /// The evaluation-mode completion of `input [batch, points, 3]`, `[batch, output_points,
    /// 3]`, without touching the network: nothing is kept for a backward pass, batch norm is
    /// folded into each layer's epilogue, and the buffers are a chunk's or a cloud's, not the
    /// batch's. The same values as [`forward`](Self::forward) in [`Mode::Eval`] with the same
    /// `rng` state, up to float rounding.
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

    /// The output of the last forward pass.
    pub fn output(&self) -> &[f32] {
        self.decoder.last_output()
    }

    /// Adds the gradient of every parameter for `d_output [batch, output_points, 3]` into the
    /// store (call [`ParamStore::zero_grad`] first).
    pub fn backward(&mut self, d_output: &[f32]) -> Result<()> {
        let batch = self
            .batch
            .ok_or(CompletionError::NoForward { what: "TransSc" })?;
        let n = self.output_points();
        check_shape("d_output", d_output.len(), batch * n * 3, || {
            format!("[batch={batch}, points={n}, 3]")
        })?;
        let mut d_latent = vec![0.0f32; batch * self.encoder.latent()];
        self.decoder
            .backward(&mut self.store, d_output, &mut d_latent, self.par)?;
        self.encoder.backward(&mut self.store, &d_latent, self.par)
    }

    /// One optimisation step on a batch: forward in training mode, `loss` against `target
    /// [batch, target_points, 3]`, backward, Adam update. Returns the batch loss before the
    /// update.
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
