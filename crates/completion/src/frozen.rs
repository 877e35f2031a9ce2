//! The building blocks of the inference-only path ([`crate::CompletionNet::infer`]): layers
//! frozen into `weight + epilogue` form (evaluation-mode batch norm folded into the epilogue's
//! per-channel scale and shift, the activation fused into the same pass) and the point-wise
//! chains that run them over row chunks with scratch reused between chunks.
//!
//! Nothing here keeps state between calls and nothing borrows the network mutably: the
//! frozen layers borrow the store's weights and own only their small epilogues, rebuilt per
//! call (a few thousand floats), so no weight is ever copied.

use crate::error::{Result, check_shape};
use nn::{Epilogue, Par};
use rayon::prelude::*;

/// Rows of one point-wise chunk: 256 rows of the widest layer (1024 channels) are 1 MiB, which
/// stays in a core's L2 next to the weights being streamed.
pub(crate) const ROW_CHUNK: usize = 256;

/// A point-wise layer ready for inference: `out = epilogue(x · weightᵀ)`.
#[derive(Clone, Debug)]
pub(crate) struct FrozenLayer<'a> {
    /// `[c_out, c_in]`, borrowed from the store.
    pub(crate) weight: &'a [f32],
    pub(crate) c_in: usize,
    pub(crate) epilogue: Epilogue,
}

impl FrozenLayer<'_> {
    pub(crate) fn c_out(&self) -> usize {
        self.epilogue.channels()
    }

    /// `out [rows, c_out]` from `x [rows, c_in]`.
    pub(crate) fn run(&self, x: &[f32], rows: usize, out: &mut Vec<f32>, par: Par) -> Result<()> {
        out.resize(rows * self.c_out(), 0.0);
        nn::linear_epilogue_forward(
            &mut out[..rows * self.c_out()],
            x,
            self.weight,
            &self.epilogue,
            rows,
            self.c_in,
            par,
        )?;
        Ok(())
    }
}

/// Ping-pong buffers of a chain; grown to the largest call, never shrunk.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChainScratch {
    a: Vec<f32>,
    b: Vec<f32>,
    pool: Vec<f32>,
}

/// Runs `layers` over `x [rows, c_in]`; the output `[rows, c_out]` is the returned slice of
/// the scratch. With no layers the output is `x` itself.
pub(crate) fn run_chain<'s>(
    layers: &[FrozenLayer<'_>],
    x: &'s [f32],
    rows: usize,
    scratch: &'s mut ChainScratch,
    par: Par,
) -> Result<&'s [f32]> {
    let Some(last) = layers.last() else {
        return Ok(x);
    };
    for (i, layer) in layers.iter().enumerate() {
        if i == 0 {
            layer.run(x, rows, &mut scratch.a, par)?;
        } else {
            layer.run(&scratch.a[..rows * layer.c_in], rows, &mut scratch.b, par)?;
            std::mem::swap(&mut scratch.a, &mut scratch.b);
        }
    }
    Ok(&scratch.a[..rows * last.c_out()])
}

/// Width of the latent a pooled chain produces: the widths of layers `pooled_from..`.
pub(crate) fn pooled_width(layers: &[FrozenLayer<'_>], pooled_from: usize) -> usize {
    layers[pooled_from.min(layers.len())..]
        .iter()
        .map(FrozenLayer::c_out)
        .sum()
}

/// Max-pools over the points of one chunk of rows: runs `layers` over `x [rows, c_in]` and
/// maxes the outputs of layers `pooled_from..` into their blocks of `latent` (shallow to
/// deep), the last layer fused with its pool so its output exists only `ROW_CHUNK` rows at a
/// time.
fn pool_rows(
    layers: &[FrozenLayer<'_>],
    pooled_from: usize,
    x: &[f32],
    rows: usize,
    scratch: &mut ChainScratch,
    latent: &mut [f32],
) -> Result<()> {
    let Some((last, front)) = layers.split_last() else {
        return Ok(());
    };
    let mut at = 0;
    for (i, layer) in front.iter().enumerate() {
        if i == 0 {
            layer.run(x, rows, &mut scratch.a, Par::Seq)?;
        } else {
            layer.run(
                &scratch.a[..rows * layer.c_in],
                rows,
                &mut scratch.b,
                Par::Seq,
            )?;
            std::mem::swap(&mut scratch.a, &mut scratch.b);
        }
        let c = layer.c_out();
        if i >= pooled_from {
            let block = &mut latent[at..at + c];
            for row in scratch.a[..rows * c].chunks_exact(c) {
                nn::max_into(block, row);
            }
            at += c;
        }
    }
    let input: &[f32] = if front.is_empty() {
        x
    } else {
        &scratch.a[..rows * last.c_in]
    };
    let c = last.c_out();
    nn::linear_epilogue_max_pool(
        &mut latent[at..at + c],
        &mut scratch.pool,
        input,
        last.weight,
        &last.epilogue,
        rows,
        last.c_in,
        ROW_CHUNK,
    )?;
    Ok(())
}

/// The point-wise encoder trunk with its max-pools: `x [batch, points, c_in]` through
/// `layers`, the outputs of layers `pooled_from..` max-pooled over each cloud's points and
/// concatenated, → `[batch, pooled_width]`. Work is split into `ROW_CHUNK`-row pieces of
/// single clouds, run in parallel on the current rayon pool unless `par` is sequential; a max
/// is exact in any order, so the result does not depend on the split or the thread count.
pub(crate) fn pool_chain(
    layers: &[FrozenLayer<'_>],
    pooled_from: usize,
    x: &[f32],
    batch: usize,
    points: usize,
    par: Par,
) -> Result<Vec<f32>> {
    let c_in = layers.first().map_or(0, |l| l.c_in);
    check_shape("pooled chain input", x.len(), batch * points * c_in, || {
        format!("[batch={batch}, points={points}, {c_in}]")
    })?;
    let lw = pooled_width(layers, pooled_from);
    let per_cloud = points.div_ceil(ROW_CHUNK);
    let task = |scratch: &mut ChainScratch, t: usize| -> Result<Vec<f32>> {
        let (b, chunk) = (t / per_cloud, t % per_cloud);
        let r0 = chunk * ROW_CHUNK;
        let rows = ROW_CHUNK.min(points - r0);
        let start = (b * points + r0) * c_in;
        let mut latent = vec![f32::NEG_INFINITY; lw];
        pool_rows(
            layers,
            pooled_from,
            &x[start..start + rows * c_in],
            rows,
            scratch,
            &mut latent,
        )?;
        Ok(latent)
    };
    let tasks = batch * per_cloud;
    let partials: Vec<Result<Vec<f32>>> = match par {
        Par::Seq => {
            let mut scratch = ChainScratch::default();
            (0..tasks).map(|t| task(&mut scratch, t)).collect()
        }
        Par::Rayon(_) => (0..tasks)
            .into_par_iter()
            .map_init(ChainScratch::default, task)
            .collect(),
    };
    let mut latent = vec![f32::NEG_INFINITY; batch * lw];
    for (t, partial) in partials.into_iter().enumerate() {
        let b = t / per_cloud;
        nn::max_into(&mut latent[b * lw..(b + 1) * lw], &partial?);
    }
    Ok(latent)
}
