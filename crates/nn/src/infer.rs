//! Inference-only kernels: forward passes that keep nothing for a backward pass and touch each
//! activation as few times as possible.
//!
//! In evaluation mode a `Linear → BatchNorm1d` pair is one affine map per output channel:
//! `bn(W·x + b) = (W·x)·α + (b − μ)·α + β` with `α = γ / √(σ² + ε)` from the running
//! statistics. [`Epilogue`] holds that folded `(scale, shift)` pair and the activation that
//! follows, so a layer is one matrix product that overwrites its output and one fused pass
//! (`act(z·scale + shift)`) over it, where the training path runs a bias fill, an
//! accumulating product, a batch-norm pass and an activation pass. The fold goes into the
//! epilogue rather than into a scaled copy of the weight: the result is the same map and no
//! weight is ever copied (the paper-size decoder's weights are ~110 MB).
//!
//! [`linear_epilogue_max_pool`] fuses a layer with the max-pool over points that follows it
//! in PointNet-style encoders: rows go through the product in chunks, so the full
//! `[points, c_out]` activation never exists. [`residual_layer_norm`] fuses a transformer's
//! residual add with its LayerNorm, and [`MultiHeadAttention::infer`] runs attention with
//! scratch a caller can reuse and without the state its backward pass needs.
//!
//! These functions give the same values as the layers' `forward` in [`crate::Mode::Eval`] up
//! to float rounding (the fold reassociates `(W·x + b − μ)·α` as `W·x·α + (b − μ)·α`).

use crate::attention::{ChunkIo, kernel_chunk_forward, merge_heads, record, split_heads, take};
use crate::attention_kernels::{HeadKernels, scratch_stride, transpose_into};
use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::gemm::{Op, gemm};
use crate::params::ParamStore;
use crate::simd::lane_sum;
use crate::{BatchNorm1d, LayerNorm, Linear, MultiHeadAttention};
use faer::Par;

/// The activation an [`Epilogue`] applies after its affine map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpilogueActivation {
    /// `max(x, 0)` (NaN becomes 0, as [`crate::relu_forward`]).
    Relu,
    /// `tanh(x)`.
    Tanh,
    /// No activation.
    Identity,
}

/// A per-channel affine map followed by an activation, applied to a linear layer's output:
/// `out[r, c] = act(z[r, c]·scale[c] + shift[c])`.
#[derive(Clone, Debug, PartialEq)]
pub struct Epilogue {
    scale: Vec<f32>,
    shift: Vec<f32>,
    act: EpilogueActivation,
}

impl Epilogue {
    /// An epilogue from explicit per-channel `scale` and `shift`.
    pub fn new(scale: Vec<f32>, shift: Vec<f32>, act: EpilogueActivation) -> Result<Self> {
        let c = scale.len();
        check_nonzero("Epilogue::new", "channels", c)?;
        check_len("Epilogue::new", "shift", shift.len(), c, || {
            format!("[channels={c}]")
        })?;
        Ok(Epilogue { scale, shift, act })
    }

    /// The bias alone (scale 1; shift = bias, or 0 without one) over `c_out` channels.
    pub fn bias(bias: Option<&[f32]>, c_out: usize, act: EpilogueActivation) -> Result<Self> {
        let shift = match bias {
            Some(b) => {
                check_len("Epilogue::bias", "bias", b.len(), c_out, || {
                    format!("[c_out={c_out}]")
                })?;
                b.to_vec()
            }
            None => vec![0.0; c_out],
        };
        Self::new(vec![1.0; c_out], shift, act)
    }

    /// Folds an evaluation-mode batch norm (running statistics, `eps`) into the affine map
    /// after a linear layer with optional `bias`: `scale = γ/√(σ² + ε)`,
    /// `shift = (bias − μ)·scale + β`.
    #[allow(clippy::too_many_arguments)]
    pub fn fold_batch_norm(
        bias: Option<&[f32]>,
        gamma: &[f32],
        beta: &[f32],
        running_mean: &[f32],
        running_var: &[f32],
        eps: f32,
        act: EpilogueActivation,
    ) -> Result<Self> {
        let op = "Epilogue::fold_batch_norm";
        let c = gamma.len();
        check_nonzero(op, "channels", c)?;
        let shape = || format!("[channels={c}]");
        for (name, len) in [
            ("beta", beta.len()),
            ("running_mean", running_mean.len()),
            ("running_var", running_var.len()),
        ] {
            check_len(op, name, len, c, shape)?;
        }
        if let Some(b) = bias {
            check_len(op, "bias", b.len(), c, shape)?;
        }
        if eps.is_nan() || eps <= 0.0 {
            return Err(NnError::InvalidParameter {
                op,
                name: "eps",
                message: format!("must be positive, got {eps}"),
            });
        }
        let mut scale = Vec::with_capacity(c);
        let mut shift = Vec::with_capacity(c);
        for ch in 0..c {
            // Same rstd expression as batch_norm_forward's evaluation mode.
            let a = gamma[ch] * (1.0 / (running_var[ch] + eps).sqrt());
            let b = bias.map_or(0.0, |b| b[ch]);
            scale.push(a);
            shift.push((b - running_mean[ch]) * a + beta[ch]);
        }
        Self::new(scale, shift, act)
    }

    /// The epilogue of `linear` followed by `bn` (evaluation mode) and `act`, read from the
    /// store.
    pub fn from_layers(
        store: &ParamStore,
        linear: &Linear,
        bn: Option<&BatchNorm1d>,
        act: EpilogueActivation,
    ) -> Result<Self> {
        let bias = linear.bias.map(|b| store.value(b)).transpose()?;
        match bn {
            None => Self::bias(bias, linear.c_out, act),
            Some(bn) => {
                check_len(
                    "Epilogue::from_layers",
                    "bn.channels",
                    bn.channels,
                    linear.c_out,
                    || format!("[c_out={}]", linear.c_out),
                )?;
                Self::fold_batch_norm(
                    bias,
                    store.value(bn.gamma)?,
                    store.value(bn.beta)?,
                    store.buffer_values(bn.running_mean)?,
                    store.buffer_values(bn.running_var)?,
                    bn.config.eps,
                    act,
                )
            }
        }
    }

    /// Output channels.
    pub fn channels(&self) -> usize {
        self.scale.len()
    }

    /// Per-channel scale.
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// Per-channel shift.
    pub fn shift(&self) -> &[f32] {
        &self.shift
    }

    /// The activation.
    pub fn activation(&self) -> EpilogueActivation {
        self.act
    }

    /// Applies the epilogue in place to every row of `x [rows, channels]`.
    pub fn apply(&self, x: &mut [f32]) {
        crate::simd::affine_act_rows(x, &self.scale, &self.shift, self.act);
    }

    /// Applies the epilogue in place to one row of `channels` values.
    #[inline]
    pub fn apply_row(&self, row: &mut [f32]) {
        crate::simd::affine_act_rows(row, &self.scale, &self.shift, self.act);
    }

    /// Applies the epilogue to every row of `x [rows, channels]` and folds each row into the
    /// running column maxima `max` (as [`max_into`]).
    pub fn apply_and_max(&self, x: &mut [f32], max: &mut [f32]) {
        crate::simd::affine_act_rows_max(x, &self.scale, &self.shift, self.act, max);
    }
}

/// `out [rows, c_out] = epilogue(inp · weightᵀ)` with `inp [rows, c_in]`,
/// `weight [c_out, c_in]`, `c_out = epilogue.channels()`.
pub fn linear_epilogue_forward(
    out: &mut [f32],
    inp: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    rows: usize,
    c_in: usize,
    par: Par,
) -> Result<()> {
    let c_out = epilogue.channels();
    check_nonzero("linear_epilogue_forward", "c_in", c_in)?;
    gemm(
        out,
        inp,
        Op::N,
        weight,
        Op::T,
        (rows, c_out, c_in),
        1.0,
        false,
        par,
    )?;
    let rpc = crate::par::rows_per_chunk(c_out);
    crate::par::chunks_mut(par, out, rpc * c_out, |_, chunk| epilogue.apply(chunk));
    Ok(())
}

/// `max[c] = max(max[c], maxᵣ epilogue(inp · weightᵀ)[r, c])` over the `rows` of `inp
/// [rows, c_in]`, `chunk_rows` rows at a time through `scratch` (resized to
/// `chunk_rows · c_out`), so the `[rows, c_out]` activation is never held whole. Start `max`
/// at `-∞` for a plain max-pool. Single-threaded: callers parallelise over clouds or chunks.
#[allow(clippy::too_many_arguments)]
pub fn linear_epilogue_max_pool(
    max: &mut [f32],
    scratch: &mut Vec<f32>,
    inp: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    rows: usize,
    c_in: usize,
    chunk_rows: usize,
) -> Result<()> {
    let op = "linear_epilogue_max_pool";
    let c_out = epilogue.channels();
    check_nonzero(op, "c_in", c_in)?;
    check_nonzero(op, "chunk_rows", chunk_rows)?;
    let shape = || format!("[rows={rows}, c_in={c_in}, c_out={c_out}]");
    check_len(op, "inp", inp.len(), rows * c_in, shape)?;
    check_len(op, "max", max.len(), c_out, shape)?;
    scratch.resize(chunk_rows.min(rows) * c_out, 0.0);
    for r0 in (0..rows).step_by(chunk_rows) {
        let n = chunk_rows.min(rows - r0);
        let z = &mut scratch[..n * c_out];
        gemm(
            z,
            &inp[r0 * c_in..(r0 + n) * c_in],
            Op::N,
            weight,
            Op::T,
            (n, c_out, c_in),
            1.0,
            false,
            Par::Seq,
        )?;
        epilogue.apply_and_max(z, max);
    }
    Ok(())
}

/// `max[c] = max(max[c], row[c])`, NaN winning as in [`crate::max_pool_points_forward`].
#[inline]
pub fn max_into(max: &mut [f32], row: &[f32]) {
    crate::simd::max_into(max, row);
}

/// `out = LayerNorm(a + b)` row by row over `[rows, channels]` (biased variance, `eps` inside
/// the root): a transformer's residual add and norm in one pass, with no buffer for the sum.
#[allow(clippy::too_many_arguments)]
pub fn residual_layer_norm(
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    gamma: &[f32],
    beta: &[f32],
    rows: usize,
    channels: usize,
    eps: f32,
    par: Par,
) -> Result<()> {
    let op = "residual_layer_norm";
    let c = channels;
    check_nonzero(op, "channels", c)?;
    let shape = || format!("[rows={rows}, channels={c}]");
    for (name, len, want) in [
        ("out", out.len(), rows * c),
        ("a", a.len(), rows * c),
        ("b", b.len(), rows * c),
        ("gamma", gamma.len(), c),
        ("beta", beta.len(), c),
    ] {
        check_len(op, name, len, want, shape)?;
    }
    let rpc = crate::par::rows_per_chunk(c);
    crate::par::chunks_mut(par, out, rpc * c, |chunk, oc| {
        let base = chunk * rpc * c;
        for (r, orow) in oc.chunks_exact_mut(c).enumerate() {
            let span = base + r * c..base + (r + 1) * c;
            for ((o, &x), &y) in orow.iter_mut().zip(&a[span.clone()]).zip(&b[span]) {
                *o = x + y;
            }
            // The same arithmetic as layer_norm_forward, on the sum.
            let mean = lane_sum(c, |i| orow[i]) / c as f32;
            let var = lane_sum(c, |i| (orow[i] - mean) * (orow[i] - mean)) / c as f32;
            let rstd = 1.0 / (var + eps).sqrt();
            for ((o, &g), &bt) in orow.iter_mut().zip(gamma).zip(beta) {
                *o = (*o - mean) * rstd * g + bt;
            }
        }
    });
    Ok(())
}

impl LayerNorm {
    /// `out = LayerNorm(a + b)` with this layer's parameters ([`residual_layer_norm`]).
    #[allow(clippy::too_many_arguments)]
    pub fn infer_residual(
        &self,
        store: &ParamStore,
        a: &[f32],
        b: &[f32],
        out: &mut [f32],
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let (g, bt) = (store.value(self.gamma)?, store.value(self.beta)?);
        residual_layer_norm(out, a, b, g, bt, rows, self.channels, self.eps, par)
    }
}

/// Reusable scratch of [`MultiHeadAttention::infer`]: sized by the largest call, never
/// shrunk, holding nothing a later call reads.
#[derive(Clone, Debug, Default)]
pub struct MhaScratch {
    tokens: Vec<f32>,
    heads: Vec<f32>,
    o_heads: Vec<f32>,
}

/// Query rows per chunk of [`attention_infer`]: `64 × points` scores (512 KiB at 2048 points)
/// per thread, training's chunk; 128, 256 and 1024 measured slower (min of 10, one thread).
pub const INFER_QUERY_CHUNK: usize = crate::DEFAULT_QUERY_CHUNK;

/// `o = softmax(q·kᵀ/√d_head)·v` for every (cloud, head) pair of head-major
/// `[batch·heads, points, d_head]` buffers, keeping no statistics: each query chunk's
/// exponentials multiply `v` unnormalised and the `d_head`-wide output rows are divided by
/// their sums, one pass over the `chunk × points` scores fewer than a normalised softmax.
/// Pairs run in parallel unless `par` is sequential.
#[allow(clippy::too_many_arguments)]
pub fn attention_infer(
    o: &mut [f32],
    q: &[f32],
    k: &[f32],
    v: &[f32],
    batch_heads: usize,
    points: usize,
    d_head: usize,
    query_chunk: usize,
    par: Par,
) -> Result<()> {
    let op = "attention_infer";
    let (n, dh) = (points, d_head);
    check_nonzero(op, "points", n)?;
    check_nonzero(op, "d_head", dh)?;
    check_nonzero(op, "query_chunk", query_chunk)?;
    let len = batch_heads * n * dh;
    let shape = || format!("[batch·heads={batch_heads}, points={n}, d_head={dh}]");
    for (name, got) in [
        ("o", o.len()),
        ("q", q.len()),
        ("k", k.len()),
        ("v", v.len()),
    ] {
        check_len(op, name, got, len, shape)?;
    }
    let chunk = query_chunk.min(n);
    let scale = 1.0 / (dh as f32).sqrt();
    let result = std::sync::Mutex::new(Ok(()));
    crate::par::chunks_mut(par, o, n * dh, |t, o_t| {
        let base = t * n * dh;
        let (q_t, k_t, v_t) = (
            &q[base..base + n * dh],
            &k[base..base + n * dh],
            &v[base..base + n * dh],
        );
        let kernels = HeadKernels::new(dh);
        let ld = scratch_stride(kernels, n);
        let kt_len = if kernels.is_some() { dh * ld } else { 0 };
        crate::attention::with_scratch(chunk * ld + 2 * chunk + kt_len, kernels.is_none(), |buf| {
            let (s, rest) = buf.split_at_mut(chunk * ld);
            let (inv, rest) = rest.split_at_mut(chunk);
            let (row_max, kt) = rest.split_at_mut(chunk);
            if kernels.is_some() {
                transpose_into(kt, ld, k_t, (n, dh), scale);
            }
            let mut run = || -> Result<()> {
                for i0 in (0..n).step_by(chunk) {
                    let rows = chunk.min(n - i0);
                    let s = &mut s[..rows * ld];
                    if let Some(kern) = kernels {
                        let io = ChunkIo {
                            q_c: &q_t[i0 * dh..(i0 + rows) * dh],
                            kt,
                            v_t,
                            o_c: &mut o_t[i0 * dh..(i0 + rows) * dh],
                        };
                        let (mx, iv) = (&mut row_max[..rows], &mut inv[..rows]);
                        kernel_chunk_forward(kern, s, io, mx, iv, (n, ld, dh));
                        continue;
                    }
                    gemm(
                        s,
                        &q_t[i0 * dh..(i0 + rows) * dh],
                        Op::N,
                        k_t,
                        Op::T,
                        (rows, n, dh),
                        scale,
                        false,
                        Par::Seq,
                    )?;
                    crate::simd::softmax_rows_unnormalized(s, n, n, &mut inv[..rows]);
                    let o_c = &mut o_t[i0 * dh..(i0 + rows) * dh];
                    gemm(
                        o_c,
                        s,
                        Op::N,
                        v_t,
                        Op::N,
                        (rows, dh, n),
                        1.0,
                        false,
                        Par::Seq,
                    )?;
                    for (row, &r) in o_c.chunks_exact_mut(dh).zip(&inv[..rows]) {
                        row.iter_mut().for_each(|x| *x *= r);
                    }
                }
                Ok(())
            };
            record(&result, run());
        });
    });
    take(result)
}

impl MultiHeadAttention {
    /// Forward over `inp [batch, points, d]` into `out`, the same values as
    /// [`MultiHeadAttention::forward`], keeping nothing for a backward pass.
    #[allow(clippy::too_many_arguments)]
    pub fn infer(
        &self,
        store: &ParamStore,
        inp: &[f32],
        out: &mut [f32],
        scratch: &mut MhaScratch,
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<()> {
        let op = "MultiHeadAttention::infer";
        let d = self.d_model;
        let rows = batch * points;
        let shape = || format!("[batch={batch}, points={points}, d={d}]");
        check_len(op, "inp", inp.len(), rows * d, shape)?;
        check_len(op, "out", out.len(), rows * d, shape)?;
        check_nonzero(op, "points", points)?;
        let (heads, dh) = (self.heads, d / self.heads);
        let n = rows * d;
        let MhaScratch {
            tokens,
            heads: qkv,
            o_heads,
        } = scratch;
        tokens.resize(rows * 3 * d, 0.0);
        qkv.resize(3 * n, 0.0);
        o_heads.resize(n, 0.0);
        let tokens = &mut tokens[..rows * 3 * d];
        let qkv = &mut qkv[..3 * n];
        let o_heads = &mut o_heads[..n];
        let w_in = store.value(self.in_proj_weight)?;
        let b_in = store.value(self.in_proj_bias)?;
        let epi = Epilogue::bias(Some(b_in), 3 * d, EpilogueActivation::Identity)?;
        linear_epilogue_forward(tokens, inp, w_in, &epi, rows, d, par)?;
        for (which, dst) in qkv.chunks_exact_mut(n).enumerate() {
            split_heads(dst, tokens, 3 * d, which * d, heads, points, dh, par);
        }
        let (q, rest) = qkv.split_at(n);
        let (k, v) = rest.split_at(n);
        attention_infer(
            o_heads,
            q,
            k,
            v,
            batch * heads,
            points,
            dh,
            INFER_QUERY_CHUNK,
            par,
        )?;
        // The token-major attention output reuses the projection scratch.
        let o_tokens = &mut tokens[..n];
        merge_heads(o_tokens, d, 0, o_heads, heads, points, dh, par);
        let w_out = store.value(self.out_proj_weight)?;
        let b_out = store.value(self.out_proj_bias)?;
        let epi = Epilogue::bias(Some(b_out), d, EpilogueActivation::Identity)?;
        linear_epilogue_forward(out, o_tokens, w_out, &epi, rows, d, par)
    }
}
