//! Encoders whose latent is the concatenation of max-pools taken after several point-wise
//! layers: PF-Net's CMLP and the paper's MSF (its Fig. 1(b) and 1(c)).
//!
//! - CMLP (Huang et al., PF-Net, 2020): point-wise `3 → 64 → 128 → 256 → 512 → 1024`, each
//!   `Linear + BatchNorm1d + ReLU`; the outputs of the last four layers are max-pooled over
//!   the points and concatenated, `128 + 256 + 512 + 1024 = 1920`. (PF-Net's released
//!   `Convlayer` has a second 64-wide layer at the front; the paper's and PF-Net's text give
//!   64-128-256-512-1024, which is what [`EncoderWidths::cmlp`] holds by default.)
//! - MSF (the paper's "multi-scale fusion", after Kuang et al. 2020): the paper says only that
//!   it "fuses features from different layers directly" and "inflates the dimension of the
//!   latent vector from 1024 to 1408". Our reading: the MLP baseline with the `128 → 256`
//!   layer that TMLP replaces by attention, i.e. point-wise `3 → 64 → 128 → 256 → 1024`, whose
//!   last three layers' features are fused, `128 + 256 + 1024 = 1408` — the only split of 1408
//!   into the widths of such a stack. Fusing per-point features by concatenation and then
//!   max-pooling equals concatenating per-layer max-pools (a max over points is taken channel
//!   by channel), so MSF and CMLP share this implementation and differ in widths and in how
//!   many layers are pooled.
//!
//! Parameter names: `encoder.conv{i}`, `encoder.bn{i}`, `i` from 1. The latent is
//! `[pool(layer L−k+1) | … | pool(layer L)]` per cloud, shallow to deep.

use crate::encoder::{EncoderWidths, check_input};
use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::pool_chain;
use crate::pointwise::{Activation, PointwiseStack, StackSpec};
use nn::{Mode, Par, ParamStore};

/// Layers of CMLP whose max-pools form the latent.
pub const CMLP_POOLED_LAYERS: usize = 4;
/// Layers of MSF whose max-pools form the latent.
pub const MSF_POOLED_LAYERS: usize = 3;

/// A point-wise stack whose last `pooled` layers are max-pooled and concatenated (CMLP, MSF).
#[derive(Clone, Debug)]
pub struct ConcatPoolEncoder {
    what: &'static str,
    layers: Vec<PointwiseStack>,
    pooled: usize,
    argmax: Vec<Vec<u32>>,
    pools: Vec<Vec<f32>>,
    latent: Vec<f32>,
    shape: Option<(usize, usize)>,
}

impl ConcatPoolEncoder {
    /// PF-Net's CMLP over `3 → widths.cmlp…`, pooling the last four layers.
    pub fn cmlp(store: &mut ParamStore, widths: &EncoderWidths) -> Result<Self> {
        Self::new(store, "CMLP", &widths.cmlp, CMLP_POOLED_LAYERS)
    }

    /// The paper's MSF over `3 → widths.msf…`, pooling the last three layers.
    pub fn msf(store: &mut ParamStore, widths: &EncoderWidths) -> Result<Self> {
        Self::new(store, "MSF", &widths.msf, MSF_POOLED_LAYERS)
    }

    fn new(
        store: &mut ParamStore,
        what: &'static str,
        widths: &[usize],
        pooled: usize,
    ) -> Result<Self> {
        if widths.len() < pooled || widths.contains(&0) {
            return Err(crate::error::invalid(
                if what == "CMLP" { "cmlp" } else { "msf" },
                format!(
                    "{what} needs at least {pooled} non-zero layer widths (it max-pools the \
                     last {pooled}), got {widths:?}"
                ),
            ));
        }
        let mut layers = Vec::with_capacity(widths.len());
        let mut c_in = 3;
        for (i, &w) in widths.iter().enumerate() {
            layers.push(PointwiseStack::new(
                store,
                StackSpec {
                    prefix: "encoder",
                    first_index: i + 1,
                    widths: &[c_in, w],
                    last_bn: true,
                    last_act: Activation::Relu,
                },
            )?);
            c_in = w;
        }
        Ok(ConcatPoolEncoder {
            what,
            layers,
            pooled,
            argmax: vec![Vec::new(); pooled],
            pools: vec![Vec::new(); pooled],
            latent: Vec::new(),
            shape: None,
        })
    }

    fn first_pooled(&self) -> usize {
        self.layers.len() - self.pooled
    }

    /// Latent width: the sum of the pooled layers' widths.
    pub fn latent(&self) -> usize {
        self.layers[self.first_pooled()..]
            .iter()
            .map(PointwiseStack::c_out)
            .sum()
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
        let rows = batch * points;
        let first = self.first_pooled();
        for i in 0..self.layers.len() {
            let (before, rest) = self.layers.split_at_mut(i);
            let x = before.last().map_or(input, PointwiseStack::output);
            rest[0].forward(store, x, rows, mode, par)?;
            if i >= first {
                let c = rest[0].c_out();
                let (pool, argmax) = (&mut self.pools[i - first], &mut self.argmax[i - first]);
                pool.resize(batch * c, 0.0);
                nn::max_pool_points_forward(pool, argmax, rest[0].output(), batch, points, c, par)?;
            }
        }
        let lw = self.latent();
        self.latent.resize(batch * lw, 0.0);
        for b in 0..batch {
            let mut at = b * lw;
            for pool in &self.pools {
                let c = pool.len() / batch;
                self.latent[at..at + c].copy_from_slice(&pool[b * c..(b + 1) * c]);
                at += c;
            }
        }
        self.shape = Some((batch, points));
        Ok(&self.latent)
    }

    /// The evaluation-mode latent of `input [batch, points, 3]`, keeping nothing: every layer
    /// runs in row chunks with its max-pool fused, so no `[batch·points, width]` activation
    /// exists.
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        check_input(input, batch, points)?;
        let mut layers = Vec::with_capacity(self.layers.len());
        for stack in &self.layers {
            layers.extend(stack.frozen(store)?);
        }
        pool_chain(&layers, self.first_pooled(), input, batch, points, par)
    }

    /// Adds every parameter's gradient for `d_latent [batch, latent]` into the store.
    pub fn backward(&mut self, store: &mut ParamStore, d_latent: &[f32], par: Par) -> Result<()> {
        let (batch, points) = self
            .shape
            .ok_or(CompletionError::NoForward { what: self.what })?;
        let lw = self.latent();
        check_shape("d_latent", d_latent.len(), batch * lw, || {
            format!("[batch={batch}, latent={lw}]")
        })?;
        let rows = batch * points;
        let first = self.first_pooled();
        // Offsets of each pooled layer's block inside a latent row.
        let mut offsets = Vec::with_capacity(self.pooled);
        let mut at = 0;
        for layer in &self.layers[first..] {
            offsets.push(at);
            at += layer.c_out();
        }
        // Gradient at the current layer's output: its pool's share plus what the layer above
        // sent back through its input.
        let mut d_out: Vec<f32> = Vec::new();
        for i in (0..self.layers.len()).rev() {
            let c = self.layers[i].c_out();
            if d_out.is_empty() {
                d_out = vec![0.0; rows * c];
            }
            if i >= first {
                let k = i - first;
                let mut d_pool = vec![0.0f32; batch * c];
                for b in 0..batch {
                    let src = b * lw + offsets[k];
                    d_pool[b * c..(b + 1) * c].copy_from_slice(&d_latent[src..src + c]);
                }
                nn::max_pool_points_backward(
                    &mut d_out,
                    &d_pool,
                    &self.argmax[k],
                    batch,
                    points,
                    c,
                )?;
            }
            if i > 0 {
                let mut d_in = vec![0.0f32; rows * self.layers[i - 1].c_out()];
                self.layers[i].backward(store, &d_out, Some(&mut d_in), par)?;
                d_out = d_in;
            } else {
                self.layers[i].backward(store, &d_out, None, par)?;
            }
        }
        Ok(())
    }
}
