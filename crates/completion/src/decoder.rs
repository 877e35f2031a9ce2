//! The paper's manifold-based decoder (its Fig. 2, "Manifold-based Decoder Module"), after
//! AtlasNet: the complete cloud is the union of `surfaces` patches; each patch is an MLP that
//! maps `latent ⊕ seed point` to a 3-D point, applied to `output_points / surfaces` seed
//! points drawn afresh on every forward pass.
//!
//! Per surface `k` (AtlasNet's `PointGenCon`, parameters `decoder.{k}.conv{1..4}`,
//! `decoder.{k}.bn{1..3}`):
//!
//! ```text
//! [latent ⊕ seed] → w0 → w1 → w2 → 3      Linear+BatchNorm1d+ReLU, last layer Linear+tanh
//! ```
//!
//! with the paper's widths `w = [1026, 513, 256]` ("M = 1026 or 1027" input channels, three
//! hidden convolutions). The first layer's linear map is nn's [`BroadcastConcatLinear`] (the
//! latent's product once per cloud); in training it runs fused with its batch norm and ReLU
//! (`surface_input`), whose statistics come from those products and the seeds' moments. The tanh keeps every output coordinate in [-1, 1], the
//! range of the unit-sphere-normalised ground truth.
//!
//! Seeds ([`SeedKind`]): the paper's flat sampler `f` and spatial sampler `g` "limited in
//! [-1, 1]" like the ground truth. Flat is AtlasNet's square, U(0, 1)² (inside that range);
//! spatial is U(-1, 1)³, the whole cube the ground truth lives in. Gauss and zero are
//! ablations: N(0, 0.5²)³ clamped to [-1, 1], and all-zero 2-D seeds (every point of a patch
//! then coincides: a patch degenerates to one point, which the ablation is meant to show).

use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::{ChainScratch, ROW_CHUNK, run_chain};
use crate::pointwise::{Activation, PointwiseStack, StackSpec};
use crate::surface_input::SurfaceInput;
use nn::gemm::{Op, Strided, gemm_strided};
use nn::{
    BatchNorm1d, BroadcastConcatLinear, Mode, Par, ParamStore, PointShape,
    broadcast_plus_local_from, local_columns_transposed,
};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// How each surface's seed points are drawn. Names (CLI, configs, checkpoints): `flat`,
/// `spatial`, `gauss`, `zero`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedKind {
    /// U(0, 1)², AtlasNet's unit square (the paper's flat sampler `f`).
    Flat,
    /// U(-1, 1)³ (the paper's spatial sampler `g`).
    Spatial,
    /// N(0, 0.5²)³ clamped to [-1, 1] (ablation).
    Gauss,
    /// All-zero 2-D seeds (ablation).
    Zero,
}

impl SeedKind {
    /// Every kind, in the paper's seed-table order.
    pub const ALL: [SeedKind; 4] = [
        SeedKind::Flat,
        SeedKind::Spatial,
        SeedKind::Gauss,
        SeedKind::Zero,
    ];

    /// The kind's name: `flat`, `spatial`, `gauss`, `zero`.
    pub fn name(self) -> &'static str {
        match self {
            SeedKind::Flat => "flat",
            SeedKind::Spatial => "spatial",
            SeedKind::Gauss => "gauss",
            SeedKind::Zero => "zero",
        }
    }

    /// Seed dimension: 2 or 3.
    pub fn dim(self) -> usize {
        match self {
            SeedKind::Flat | SeedKind::Zero => 2,
            SeedKind::Spatial | SeedKind::Gauss => 3,
        }
    }

    /// Fills `out` with seed coordinates drawn from `rng`, in order.
    pub fn fill<R: Rng>(self, out: &mut [f32], rng: &mut R) {
        match self {
            SeedKind::Flat => out.iter_mut().for_each(|v| *v = rng.random::<f32>()),
            SeedKind::Spatial => out
                .iter_mut()
                .for_each(|v| *v = rng.random_range(-1.0f32..1.0)),
            SeedKind::Gauss => {
                // σ = 0.5 is a valid standard deviation, so this cannot fail.
                if let Ok(normal) = Normal::new(0.0f32, 0.5) {
                    out.iter_mut()
                        .for_each(|v| *v = normal.sample(rng).clamp(-1.0, 1.0));
                }
            }
            SeedKind::Zero => out.fill(0.0),
        }
    }
}

/// Decoder sizes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecoderConfig {
    /// Number of surfaces (the paper: 16; the issue also asks for 4, 8, 32).
    pub surfaces: usize,
    /// Seed sampler.
    pub seed: SeedKind,
    /// Hidden widths of each surface MLP (the paper: `[1026, 513, 256]`).
    pub widths: [usize; 3],
    /// Points in the output cloud, split evenly over the surfaces (the paper: 2048).
    pub output_points: usize,
}

impl DecoderConfig {
    /// The paper's decoder: 16 surfaces, 2048 points, widths 1026-513-256.
    pub fn paper(seed: SeedKind) -> Self {
        DecoderConfig {
            surfaces: 16,
            seed,
            widths: [1026, 513, 256],
            output_points: 2048,
        }
    }

    /// Output points per surface, or an error when they do not divide evenly.
    pub fn points_per_surface(&self) -> Result<usize> {
        if self.surfaces == 0 || self.output_points == 0 {
            return Err(crate::error::invalid(
                "surfaces",
                format!(
                    "surfaces ({}) and output_points ({}) must be at least 1",
                    self.surfaces, self.output_points
                ),
            ));
        }
        if !self.output_points.is_multiple_of(self.surfaces) {
            return Err(crate::error::invalid(
                "output_points",
                format!(
                    "{} points do not split evenly over {} surfaces",
                    self.output_points, self.surfaces
                ),
            ));
        }
        Ok(self.output_points / self.surfaces)
    }
}

impl std::str::FromStr for SeedKind {
    type Err = CompletionError;

    fn from_str(s: &str) -> Result<Self> {
        SeedKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                crate::error::invalid(
                    "seeds",
                    format!(
                        "unknown seed kind {s:?}; expected one of {}",
                        SeedKind::ALL.map(|k| k.name()).join(", ")
                    ),
                )
            })
    }
}

#[derive(Clone, Debug)]
struct Surface {
    input: SurfaceInput,
    rest: PointwiseStack,
    seeds: Vec<f32>,
}

/// One thread's scratch for [`ManifoldDecoder::infer`].
#[derive(Clone, Debug, Default)]
struct SurfaceScratch {
    first: Vec<f32>,
    chain: ChainScratch,
}

/// The manifold decoder: latent `[batch, latent]` → cloud `[batch, output_points, 3]`.
#[derive(Clone, Debug)]
pub struct ManifoldDecoder {
    config: DecoderConfig,
    latent_width: usize,
    per_surface: usize,
    surfaces: Vec<Surface>,
    latent: Vec<f32>,
    out: Vec<f32>,
    batch: Option<usize>,
}

/// Rescales the seed columns of a surface's first layer from `U(±1/√(latent + seed))`, the
/// concatenated layer's PyTorch default, to `U(±1/√seed)`, the default of a layer over the
/// seeds alone (the PyTorch reference's `W_s`, tools/bench_pytorch.py), eight times wider
/// for 2-d seeds and a 128-d latent. Trained side by side on the same real-scan pairs
/// (docs/LEARNING.md), the narrow init reached validation EMD 0.310 at step 250 where the
/// reference reached 0.251, and the wide one 0.249. Why (not measured): with narrow seed
/// weights a fresh surface's output presumably varies little over its seeds, so its points
/// start bunched and the EMD must first spread them.
fn widen_seed_columns(store: &mut ParamStore, layer: &BroadcastConcatLinear) -> Result<()> {
    let (cg, cl) = (layer.cg, layer.cl);
    if cl == 0 {
        return Ok(());
    }
    let scale = (((cg + cl) as f64) / cl as f64).sqrt() as f32;
    for row in store.value_mut(layer.weight)?.chunks_exact_mut(cg + cl) {
        row[cg..].iter_mut().for_each(|v| *v *= scale);
    }
    Ok(())
}

impl ManifoldDecoder {
    /// Registers `decoder.{k}.*` for every surface.
    pub fn new(store: &mut ParamStore, latent: usize, config: DecoderConfig) -> Result<Self> {
        let per_surface = config.points_per_surface()?;
        let [w0, w1, w2] = config.widths;
        let sd = config.seed.dim();
        let mut surfaces = Vec::with_capacity(config.surfaces);
        for k in 0..config.surfaces {
            let p = format!("decoder.{k}");
            let first =
                BroadcastConcatLinear::new(store, &format!("{p}.conv1"), latent, sd, w0, true)?;
            widen_seed_columns(store, &first)?;
            let bn1 = BatchNorm1d::new(store, &format!("{p}.bn1"), w0)?;
            let rest = PointwiseStack::new(
                store,
                StackSpec {
                    prefix: &p,
                    first_index: 2,
                    widths: &[w0, w1, w2, 3],
                    last_bn: false,
                    last_act: Activation::Tanh,
                },
            )?;
            surfaces.push(Surface {
                input: SurfaceInput::new(first, bn1),
                rest,
                seeds: Vec::new(),
            });
        }
        Ok(ManifoldDecoder {
            config,
            latent_width: latent,
            per_surface,
            surfaces,
            latent: Vec::new(),
            out: Vec::new(),
            batch: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    /// The output of the last forward pass, `[batch, output_points, 3]`.
    pub fn last_output(&self) -> &[f32] {
        &self.out
    }

    /// The seed points of surface `k` used by the last forward pass, `[batch, points, dim]`.
    pub fn seeds(&self, k: usize) -> Option<&[f32]> {
        self.surfaces.get(k).map(|s| s.seeds.as_slice())
    }

    /// Decodes `latent [batch, latent]`, drawing fresh seeds from `rng` (surface by surface,
    /// cloud by cloud, point by point). Surface `k` fills output points
    /// `k·p .. (k+1)·p` of each cloud, `p = output_points / surfaces`.
    pub fn forward<R: Rng>(
        &mut self,
        store: &mut ParamStore,
        latent: &[f32],
        batch: usize,
        mode: Mode,
        rng: &mut R,
        par: Par,
    ) -> Result<&[f32]> {
        self.batch = None;
        let lw = self.latent_width;
        check_shape("latent", latent.len(), batch * lw, || {
            format!("[batch={batch}, latent={lw}]")
        })?;
        let (pps, n) = (self.per_surface, self.config.output_points);
        let rows = batch * pps;
        self.latent.clear();
        self.latent.extend_from_slice(latent);
        self.out.resize(batch * n * 3, 0.0);
        let sd = self.config.seed.dim();
        for (k, s) in self.surfaces.iter_mut().enumerate() {
            s.seeds.resize(rows * sd, 0.0);
            self.config.seed.fill(&mut s.seeds, rng);
            s.input
                .forward(store, &self.latent, &s.seeds, batch, pps, mode, par)?;
            // The surface keeps the first layer's output anyway; the stack need not copy it.
            s.rest
                .forward_borrowed(store, &s.input.out, rows, mode, par)?;
            let y = s.rest.output();
            for b in 0..batch {
                let dst = (b * n + k * pps) * 3;
                self.out[dst..dst + pps * 3].copy_from_slice(&y[b * pps * 3..(b + 1) * pps * 3]);
            }
        }
        self.batch = Some(batch);
        Ok(&self.out)
    }

    /// Decodes `latent [batch, latent]` in evaluation mode, keeping nothing: the same seeds
    /// (drawn from `rng` in [`forward`](Self::forward)'s order) and the same values up to
    /// float rounding. Surfaces are independent tasks on the current rayon pool (sequential
    /// inside) unless `par` is sequential; each runs its points in `ROW_CHUNK`-row pieces
    /// through one thread's reused scratch, so memory does not grow with the surface count.
    pub fn infer<R: Rng>(
        &self,
        store: &ParamStore,
        latent: &[f32],
        batch: usize,
        rng: &mut R,
        par: Par,
    ) -> Result<Vec<f32>> {
        let lw = self.latent_width;
        check_shape("latent", latent.len(), batch * lw, || {
            format!("[batch={batch}, latent={lw}]")
        })?;
        let (pps, n, sd) = (
            self.per_surface,
            self.config.output_points,
            self.config.seed.dim(),
        );
        let rows = batch * pps;
        let seeds: Vec<Vec<f32>> = (0..self.surfaces.len())
            .map(|_| {
                let mut s = vec![0.0f32; rows * sd];
                self.config.seed.fill(&mut s, rng);
                s
            })
            .collect();
        let task = |scratch: &mut SurfaceScratch, k: usize| {
            self.infer_surface(store, &self.surfaces[k], latent, &seeds[k], batch, scratch)
        };
        let k_all = 0..self.surfaces.len();
        let clouds: Vec<Result<Vec<f32>>> = match par {
            Par::Seq => {
                let mut scratch = SurfaceScratch::default();
                k_all.map(|k| task(&mut scratch, k)).collect()
            }
            Par::Rayon(_) => k_all
                .into_par_iter()
                .map_init(SurfaceScratch::default, task)
                .collect(),
        };
        let mut out = vec![0.0f32; batch * n * 3];
        for (k, y) in clouds.into_iter().enumerate() {
            let y = y?;
            for b in 0..batch {
                let dst = (b * n + k * pps) * 3;
                out[dst..dst + pps * 3].copy_from_slice(&y[b * pps * 3..(b + 1) * pps * 3]);
            }
        }
        Ok(out)
    }

    /// One surface's points `[batch, points_per_surface, 3]`. The first layer is
    /// `act((W_g·latent[b] + W_s·seed + bias − μ)·α + β)`: its latent product runs once per
    /// cloud with the batch norm folded in, then each point adds its `seed_dim` scaled
    /// columns, so the `latent ⊕ seed` input is never built.
    fn infer_surface(
        &self,
        store: &ParamStore,
        s: &Surface,
        latent: &[f32],
        seeds: &[f32],
        batch: usize,
        scratch: &mut SurfaceScratch,
    ) -> Result<Vec<f32>> {
        let (lw, sd, pps) = (self.latent_width, self.config.seed.dim(), self.per_surface);
        let c0 = s.input.linear.c_out;
        let ld = lw + sd;
        let w = store.value(s.input.linear.weight)?;
        let epi = s.input.epilogue(store)?;
        let (scale, shift) = (epi.scale(), epi.shift());
        let mut global = vec![0.0f32; batch * c0];
        gemm_strided(
            Strided::new(&mut global, c0),
            Strided::new(latent, lw),
            Op::N,
            Strided::new(w, ld),
            Op::T,
            (batch, c0, lw),
            1.0,
            false,
            Par::Seq,
        )?;
        for row in global.chunks_exact_mut(c0) {
            for ((v, &a), &t) in row.iter_mut().zip(scale).zip(shift) {
                *v = *v * a + t;
            }
        }
        // The seed columns of the weight, scaled by the fold and transposed to `[sd, c0]` so
        // each seed coordinate adds one contiguous row.
        let seed_cols = local_columns_transposed(w, lw, sd, Some(scale));
        let shape = PointShape {
            batch,
            points: pps,
            cl: sd,
            c_out: c0,
        };
        let rest = s.rest.frozen(store)?;
        let rows = batch * pps;
        let mut y = vec![0.0f32; rows * 3];
        for r0 in (0..rows).step_by(ROW_CHUNK) {
            let nr = ROW_CHUNK.min(rows - r0);
            scratch.first.resize(nr * c0, 0.0);
            let first = &mut scratch.first[..nr * c0];
            let local = &seeds[r0 * sd..(r0 + nr) * sd];
            // The first layer's epilogue is a ReLU (`SurfaceInput::epilogue`).
            let piece = (shape, r0);
            broadcast_plus_local_from(first, &global, local, &seed_cols, piece, true, Par::Seq)?;
            let out = run_chain(&rest, first, nr, &mut scratch.chain, Par::Seq)?;
            y[r0 * 3..(r0 + nr) * 3].copy_from_slice(out);
        }
        Ok(y)
    }

    /// Adds every parameter's gradient into the store and the latent's gradient into
    /// `d_latent [batch, latent]`, for `d_output [batch, output_points, 3]`.
    pub fn backward(
        &mut self,
        store: &mut ParamStore,
        d_output: &[f32],
        d_latent: &mut [f32],
        par: Par,
    ) -> Result<()> {
        let batch = self.batch.ok_or(CompletionError::NoForward {
            what: "ManifoldDecoder",
        })?;
        let (pps, n, lw) = (
            self.per_surface,
            self.config.output_points,
            self.latent_width,
        );
        check_shape("d_output", d_output.len(), batch * n * 3, || {
            format!("[batch={batch}, points={n}, 3]")
        })?;
        check_shape("d_latent", d_latent.len(), batch * lw, || {
            format!("[batch={batch}, latent={lw}]")
        })?;
        let rows = batch * pps;
        let mut d_surface = vec![0.0f32; rows * 3];
        // One input-gradient buffer for every surface (they are the same size): a fresh one
        // per surface cost 16 page-faulting 4 MiB allocations a step at the paper's sizes.
        let mut d_a1 = Vec::new();
        for (k, s) in self.surfaces.iter_mut().enumerate() {
            for b in 0..batch {
                let src = (b * n + k * pps) * 3;
                d_surface[b * pps * 3..(b + 1) * pps * 3]
                    .copy_from_slice(&d_output[src..src + pps * 3]);
            }
            d_a1.clear();
            d_a1.resize(s.input.out.len(), 0.0);
            s.rest
                .backward_borrowed(store, &s.input.out, &d_surface, Some(&mut d_a1), par)?;
            s.input
                .backward(store, &s.seeds, &d_a1, Some(&mut *d_latent), par)?;
        }
        Ok(())
    }
}
