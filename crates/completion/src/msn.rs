//! The MSN baselines (Liu et al., "Morphing and Sampling Network for Dense Point Cloud
//! Completion", AAAI 2020; reference code `Colin97/MSN-Point-Cloud-Completion`, `model.py`
//! and `train.py`), in the two forms the paper compares.
//!
//! Both share the morphing stage: AtlasNet's encoder ([`AtlasNetEncoder`], PointNet
//! `3 → 64 → 128 → 1024` and a `1024 → 1024` bottleneck) and `surfaces` morphing primitives,
//! each AtlasNet's `PointGenCon` over a 2-D U(0, 1) grid (our [`ManifoldDecoder`] with `flat`
//! seeds; MSN uses 16 primitives; each gets `output_points / surfaces` points — MSN's released
//! model makes 8192 points, 512 per primitive, the paper's comparison 2048), giving the
//! *coarse* cloud. Its [expansion penalty](crate::expansion) keeps each primitive compact.
//!
//! - **Vanilla** (`msn`): the coarse cloud is the output. Loss: `L(coarse, gt) +
//!   λ · expansion`, `λ = 0.1` ([`MsnConfig`]).
//! - **Fusion** (`msn-fusion`): the coarse cloud and the input are merged, `output_points`
//!   points are picked from the union by [minimum-density sampling](crate::mds) (kernel width
//!   from the coarse cloud's mean MST edge length, input points weighted twice), each picked
//!   point gets a source flag (0 coarse, 1 input) and MSN's [`ResidualNet`] adds an offset in
//!   (−1, 1): `fine = picked + res(picked ⊕ flag)`. Loss: `L(coarse, gt) + L(fine, gt) +
//!   λ · expansion`, as in MSN's `train.py` (`emd1 + emd2 + 0.1 · penalty`, where MSN's EMD
//!   is the mean unsquared matched distance, our [`Loss::Emd`]). Gradients of the fine cloud
//!   flow back through the gather into the coarse points it picked (sampling itself is not
//!   differentiated; picked input points are data).
//!
//! The harness passes `L`; MSN's is [`Loss::Emd`].

use crate::atlasnet::{AtlasNetEncoder, require_pointnet};
use crate::decoder::ManifoldDecoder;
use crate::error::{CompletionError, Result, check_shape, invalid};
use crate::expansion::{
    ExpansionPenalty, MSN_EXPANSION_ALPHA, MSN_EXPANSION_WEIGHT, expansion_penalty,
};
use crate::loss::Loss;
use crate::mds::{mds_kernel_width, minimum_density_sampling};
use crate::model::ModelConfig;
use crate::net::StepLosses;
use crate::residual::{RESIDUAL_INPUT_CHANNELS, ResidualNet, ResidualWidths};
use nn::{Adam, Mode, Par, ParamStore};
use rand::{Rng, RngCore};
use rayon::prelude::*;

/// MSN's settings beyond the encoder and decoder sizes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MsnConfig {
    /// Weight λ of the expansion penalty in the loss (MSN: 0.1).
    pub expansion_weight: f32,
    /// Edges longer than this many mean MST edge lengths are penalised (MSN: 1.5).
    pub expansion_alpha: f32,
    /// Density weight of input points in minimum-density sampling (MSN: 2; coarse points 1).
    pub input_density_weight: f32,
    /// Widths of the fusion stage's residual network.
    pub residual: ResidualWidths,
}

impl Default for MsnConfig {
    fn default() -> Self {
        MsnConfig {
            expansion_weight: MSN_EXPANSION_WEIGHT,
            expansion_alpha: MSN_EXPANSION_ALPHA,
            input_density_weight: 2.0,
            residual: ResidualWidths::msn(),
        }
    }
}

/// What the last forward pass of the fusion stage kept for its backward pass.
#[derive(Clone, Debug, Default)]
struct Fusion {
    /// Per cloud, the union index of each picked point (`< output_points`: a coarse point).
    picked: Vec<u32>,
    /// Refinement input `[batch, output_points, 4]`.
    res_input: Vec<f32>,
    /// Fine output `[batch, output_points, 3]`.
    fine: Vec<f32>,
}

/// An MSN network, vanilla or with the fusion stage.
#[derive(Clone, Debug)]
pub struct Msn {
    /// All parameters, gradients and BatchNorm statistics.
    pub store: ParamStore,
    config: ModelConfig,
    msn: MsnConfig,
    encoder: AtlasNetEncoder,
    decoder: ManifoldDecoder,
    residual: Option<ResidualNet>,
    fusion: Fusion,
    expansion: Option<ExpansionPenalty>,
    /// Parallelism of the products.
    pub par: Par,
    batch: Option<usize>,
}

crate::net::impl_completion_model!(Msn {
    /// `d_output` is the gradient of the final cloud: the fine one for fusion, the coarse
    /// one otherwise.
    fn backward(&mut self, d_output: &[f32]) -> Result<()> {
        if self.is_fusion() {
            Msn::backward(self, None, Some(d_output))
        } else {
            Msn::backward(self, Some(d_output), None)
        }
    }

    fn train_step(
        &mut self,
        adam: &mut Adam,
        loss: &Loss,
        input: &[f32],
        target: &[f32],
        batch: usize,
        points: usize,
        target_points: usize,
        mut rng: &mut dyn RngCore,
    ) -> Result<StepLosses> {
        let (loss, terms) = Msn::train_step(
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
        Ok(StepLosses { loss, terms })
    }
});

impl Msn {
    /// A network with parameters initialised from `seed`; `fusion` adds the sampling and
    /// refinement stage. The encoder kind in `config` must be `mlp`.
    pub fn new(
        config: ModelConfig,
        msn: MsnConfig,
        fusion: bool,
        seed: u64,
        par: Par,
    ) -> Result<Self> {
        require_pointnet(&config, if fusion { "msn-fusion" } else { "msn" })?;
        if !(msn.expansion_weight.is_finite() && msn.expansion_weight >= 0.0) {
            return Err(invalid(
                "expansion_weight",
                format!(
                    "must be finite and non-negative, got {}",
                    msn.expansion_weight
                ),
            ));
        }
        if !(msn.expansion_alpha.is_finite() && msn.expansion_alpha > 0.0) {
            return Err(invalid(
                "expansion_alpha",
                format!("must be positive, got {}", msn.expansion_alpha),
            ));
        }
        if !(msn.input_density_weight.is_finite() && msn.input_density_weight > 0.0) {
            return Err(invalid(
                "input_density_weight",
                format!("must be positive, got {}", msn.input_density_weight),
            ));
        }
        let mut store = ParamStore::new(seed);
        let encoder = AtlasNetEncoder::new(&mut store, &config.encoder_widths)?;
        let decoder = ManifoldDecoder::new(&mut store, encoder.latent(), config.decoder.clone())?;
        let residual = if fusion {
            Some(ResidualNet::new(&mut store, &msn.residual)?)
        } else {
            None
        };
        Ok(Msn {
            store,
            config,
            msn,
            encoder,
            decoder,
            residual,
            fusion: Fusion::default(),
            expansion: None,
            par,
            batch: None,
        })
    }

    /// Encoder and decoder sizes.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// MSN's own settings.
    pub fn msn_config(&self) -> &MsnConfig {
        &self.msn
    }

    /// Whether the fusion stage is present.
    pub fn is_fusion(&self) -> bool {
        self.residual.is_some()
    }

    /// Points per output cloud (coarse and fine alike).
    pub fn output_points(&self) -> usize {
        self.config.decoder.output_points
    }

    /// The coarse cloud of the last forward pass, `[batch, output_points, 3]`.
    pub fn coarse(&self) -> &[f32] {
        self.decoder.last_output()
    }

    /// The fine cloud of the last forward pass (fusion only; empty otherwise).
    pub fn fine(&self) -> &[f32] {
        &self.fusion.fine
    }

    /// The expansion penalty of the last forward pass's coarse cloud (unweighted).
    pub fn expansion(&self) -> Option<&ExpansionPenalty> {
        self.expansion.as_ref()
    }

    /// Completes `input [batch, points, 3]`: the fine cloud with fusion, else the coarse one.
    pub fn forward<R: Rng>(
        &mut self,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
    ) -> Result<&[f32]> {
        self.batch = None;
        self.expansion = None;
        let latent = self
            .encoder
            .forward(&mut self.store, input, batch, points, mode, self.par)?
            .to_vec();
        self.decoder
            .forward(&mut self.store, &latent, batch, mode, rng, self.par)?;
        let n = self.output_points();
        let pps = self.config.decoder.points_per_surface()?;
        let coarse = self.decoder.last_output();
        let penalty = expansion_penalty(coarse, batch, n, pps, self.msn.expansion_alpha)?;
        if let Some(res) = &mut self.residual {
            let w_in = self.msn.input_density_weight;
            let picked: Vec<Result<Vec<u32>>> = (0..batch)
                .into_par_iter()
                .map(|b| {
                    let mut union = Vec::with_capacity((n + points) * 3);
                    union.extend_from_slice(&coarse[b * n * 3..(b + 1) * n * 3]);
                    union.extend_from_slice(&input[b * points * 3..(b + 1) * points * 3]);
                    let mut weights = vec![1.0f32; n];
                    weights.resize(n + points, w_in);
                    let t = mds_kernel_width(penalty.mean_edge_length[b]);
                    minimum_density_sampling(&union, &weights, n, t)
                })
                .collect();
            let f = &mut self.fusion;
            f.picked.clear();
            for p in picked {
                f.picked.extend(p?);
            }
            let ch = RESIDUAL_INPUT_CHANNELS;
            f.res_input.resize(batch * n * ch, 0.0);
            for b in 0..batch {
                for j in 0..n {
                    let src = f.picked[b * n + j] as usize;
                    let (xyz, flag) = if src < n {
                        (&coarse[(b * n + src) * 3..(b * n + src + 1) * 3], 0.0)
                    } else {
                        let s = b * points + src - n;
                        (&input[s * 3..(s + 1) * 3], 1.0)
                    };
                    let dst = (b * n + j) * ch;
                    f.res_input[dst..dst + 3].copy_from_slice(xyz);
                    f.res_input[dst + 3] = flag;
                }
            }
            let delta = res.forward(&mut self.store, &f.res_input, batch, n, mode, self.par)?;
            f.fine.resize(batch * n * 3, 0.0);
            for (i, (o, d)) in f.fine.iter_mut().zip(delta).enumerate() {
                *o = f.res_input[(i / 3) * ch + i % 3] + d;
            }
        }
        self.expansion = Some(penalty);
        self.batch = Some(batch);
        Ok(if self.is_fusion() {
            &self.fusion.fine
        } else {
            self.decoder.last_output()
        })
    }

    /// The evaluation-mode output (the coarse cloud, or fusion's fine cloud) of `input
    /// [batch, points, 3]`, keeping nothing: the same steps as [`forward`](Self::forward) in
    /// [`Mode::Eval`] through the inference-only encoder, decoder and refinement.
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
        let coarse = self
            .decoder
            .infer(&self.store, &latent, batch, rng, self.par)?;
        let Some(res) = &self.residual else {
            return Ok(coarse);
        };
        let n = self.output_points();
        let pps = self.config.decoder.points_per_surface()?;
        let penalty = expansion_penalty(&coarse, batch, n, pps, self.msn.expansion_alpha)?;
        let res_input = self.fusion_input(&coarse, input, &penalty, batch, points)?;
        let delta = res.infer(&self.store, &res_input, batch, n, self.par)?;
        let ch = RESIDUAL_INPUT_CHANNELS;
        Ok(delta
            .iter()
            .enumerate()
            .map(|(i, d)| res_input[(i / 3) * ch + i % 3] + d)
            .collect())
    }

    /// The refinement's input `[batch, n, 4]`: minimum-density samples of coarse ∪ input with
    /// their source flags, as in [`forward`](Self::forward).
    fn fusion_input(
        &self,
        coarse: &[f32],
        input: &[f32],
        penalty: &ExpansionPenalty,
        batch: usize,
        points: usize,
    ) -> Result<Vec<f32>> {
        let n = self.output_points();
        let w_in = self.msn.input_density_weight;
        let picked: Vec<Result<Vec<u32>>> = (0..batch)
            .into_par_iter()
            .map(|b| {
                let mut union = Vec::with_capacity((n + points) * 3);
                union.extend_from_slice(&coarse[b * n * 3..(b + 1) * n * 3]);
                union.extend_from_slice(&input[b * points * 3..(b + 1) * points * 3]);
                let mut weights = vec![1.0f32; n];
                weights.resize(n + points, w_in);
                let t = mds_kernel_width(penalty.mean_edge_length[b]);
                minimum_density_sampling(&union, &weights, n, t)
            })
            .collect();
        let ch = RESIDUAL_INPUT_CHANNELS;
        let mut res_input = vec![0.0f32; batch * n * ch];
        for (b, p) in picked.into_iter().enumerate() {
            for (j, &src) in p?.iter().enumerate() {
                let src = src as usize;
                let (xyz, flag) = if src < n {
                    (&coarse[(b * n + src) * 3..(b * n + src + 1) * 3], 0.0)
                } else {
                    let s = b * points + src - n;
                    (&input[s * 3..(s + 1) * 3], 1.0)
                };
                let dst = (b * n + j) * ch;
                res_input[dst..dst + 3].copy_from_slice(xyz);
                res_input[dst + 3] = flag;
            }
        }
        Ok(res_input)
    }

    /// Adds every parameter's gradient for the gradients of the coarse and (fusion only) the
    /// fine cloud, each `[batch, output_points, 3]`; `None` is a zero gradient.
    pub fn backward(&mut self, d_coarse: Option<&[f32]>, d_fine: Option<&[f32]>) -> Result<()> {
        let batch = self
            .batch
            .ok_or(CompletionError::NoForward { what: "Msn" })?;
        let n = self.output_points();
        let len = batch * n * 3;
        let shape = || format!("[batch={batch}, points={n}, 3]");
        let mut dc = match d_coarse {
            Some(d) => {
                check_shape("d_coarse", d.len(), len, shape)?;
                d.to_vec()
            }
            None => vec![0.0; len],
        };
        if let Some(df) = d_fine {
            check_shape("d_fine", df.len(), len, shape)?;
            let res = self.residual.as_mut().ok_or_else(|| {
                invalid("d_fine", "vanilla MSN has no fine output to differentiate")
            })?;
            let ch = RESIDUAL_INPUT_CHANNELS;
            let mut d_res_in = vec![0.0f32; batch * n * ch];
            res.backward(&mut self.store, df, &mut d_res_in, self.par)?;
            for b in 0..batch {
                for j in 0..n {
                    let src = self.fusion.picked[b * n + j] as usize;
                    if src >= n {
                        continue;
                    }
                    for c in 0..3 {
                        dc[(b * n + src) * 3 + c] +=
                            df[(b * n + j) * 3 + c] + d_res_in[(b * n + j) * ch + c];
                    }
                }
            }
        }
        let mut d_latent = vec![0.0f32; batch * self.encoder.latent()];
        self.decoder
            .backward(&mut self.store, &dc, &mut d_latent, self.par)?;
        self.encoder.backward(&mut self.store, &d_latent, self.par)
    }

    /// One optimisation step: `L(coarse) + λ·expansion (+ L(fine))` against `target`, backward,
    /// Adam update. Returns the total and its terms before the update, named by `L`
    /// (`emd_coarse`/`emd_fine` for EMD, `chamfer_coarse`/`chamfer_fine` for Chamfer) and
    /// `expansion` (already weighted).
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
    ) -> Result<(f64, Vec<(&'static str, f64)>)> {
        let n = self.output_points();
        self.forward(input, batch, points, Mode::Train, rng)?;
        let (coarse_name, fine_name) = match loss {
            Loss::ChamferL2 => ("chamfer_coarse", "chamfer_fine"),
            Loss::Emd(_) | Loss::EmdSquared(_) => ("emd_coarse", "emd_fine"),
        };
        let (l_coarse, mut d_coarse) =
            loss.evaluate(self.coarse(), target, batch, n, target_points)?;
        let w = self.msn.expansion_weight;
        let penalty = self.expansion.as_ref().ok_or(CompletionError::NoForward {
            what: "Msn expansion penalty",
        })?;
        let l_expansion = w as f64 * penalty.value;
        d_coarse
            .iter_mut()
            .zip(&penalty.grad)
            .for_each(|(d, g)| *d += w * g);
        let mut terms = vec![(coarse_name, l_coarse), ("expansion", l_expansion)];
        let mut total = l_coarse + l_expansion;
        let d_fine = if self.is_fusion() {
            let (l_fine, d_fine) =
                loss.evaluate(&self.fusion.fine, target, batch, n, target_points)?;
            terms.push((fine_name, l_fine));
            total += l_fine;
            Some(d_fine)
        } else {
            None
        };
        self.store.zero_grad();
        self.backward(Some(&d_coarse), d_fine.as_deref())?;
        adam.step(&mut self.store, self.par)?;
        Ok((total, terms))
    }
}
