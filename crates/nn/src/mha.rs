//! Multi-head self-attention over the points of each cloud, as `torch.nn.MultiheadAttention`
//! with `batch_first=True`, no mask, no dropout and no positional encoding (the paper's TMLP
//! encoder: 8 heads over 128-dimensional point features).
//!
//! Parameters use PyTorch's names and layout: `{name}.in_proj_weight [3·d, d]` (rows: Q, then
//! K, then V), `{name}.in_proj_bias [3·d]`, `{name}.out_proj.weight [d, d]`,
//! `{name}.out_proj.bias [d]`. The three input projections are one matrix product over all
//! points; the attention itself runs per (cloud, head) in query chunks (see [`crate::attention`]).

use crate::attention::{
    AttentionShape, AttentionStats, attention_backward, attention_forward, merge_heads, split_heads,
};
use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::init::Init;
use crate::linear::{linear_backward, linear_forward};
use crate::params::{Param, ParamStore, disjoint_mut};
use faer::Par;

/// Query rows per attention chunk unless set otherwise: 64 rows × 2048 points of scores is
/// 512 KiB, which stays in a core's L2 cache next to the keys and values.
pub const DEFAULT_QUERY_CHUNK: usize = 64;

/// What [`MultiHeadAttention::forward`] keeps for the backward pass, plus reusable scratch.
#[derive(Clone, Debug, Default)]
pub struct MhaCache {
    /// Q, K and V head-major, `[3, batch, heads, points, d_head]`.
    qkv_heads: Vec<f32>,
    /// Attention output head-major, `[batch, heads, points, d_head]`.
    o_heads: Vec<f32>,
    /// Attention output token-major, `[batch·points, d]` (the output projection's input).
    o_tokens: Vec<f32>,
    /// Softmax statistics.
    stats: AttentionStats,
    /// Token-major scratch `[batch·points, 3·d]`.
    scratch: Vec<f32>,
    /// Head-major gradient scratch for the backward pass: dO, then dQ, dK, dV.
    grad_heads: Vec<f32>,
    /// Shape of the forward pass, `(batch, points)`.
    shape: Option<(usize, usize)>,
}

/// Multi-head self-attention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiHeadAttention {
    /// `[3·d, d]`.
    pub in_proj_weight: Param,
    /// `[3·d]`.
    pub in_proj_bias: Param,
    /// `[d, d]`.
    pub out_proj_weight: Param,
    /// `[d]`.
    pub out_proj_bias: Param,
    /// Model width `d`.
    pub d_model: usize,
    /// Number of heads (divides `d`).
    pub heads: usize,
    /// Query rows per attention chunk.
    pub query_chunk: usize,
}

impl MultiHeadAttention {
    /// Registers a layer initialised as PyTorch does: Xavier-uniform `in_proj_weight`, zero
    /// biases, and the default linear initialisation for `out_proj.weight`.
    pub fn new(store: &mut ParamStore, name: &str, d_model: usize, heads: usize) -> Result<Self> {
        let op = "MultiHeadAttention::new";
        check_nonzero(op, "d_model", d_model)?;
        check_nonzero(op, "heads", heads)?;
        if !d_model.is_multiple_of(heads) {
            return Err(NnError::InvalidParameter {
                op,
                name: "heads",
                message: format!("{heads} heads do not divide d_model = {d_model}"),
            });
        }
        let d = d_model;
        Ok(MultiHeadAttention {
            in_proj_weight: store.add_param(
                &format!("{name}.in_proj_weight"),
                &[3 * d, d],
                Init::XavierUniform { gain: 1.0 },
            )?,
            in_proj_bias: store.add_param(
                &format!("{name}.in_proj_bias"),
                &[3 * d],
                Init::Zeros,
            )?,
            out_proj_weight: store.add_param(
                &format!("{name}.out_proj.weight"),
                &[d, d],
                Init::TorchDefault,
            )?,
            out_proj_bias: store.add_param(&format!("{name}.out_proj.bias"), &[d], Init::Zeros)?,
            d_model,
            heads,
            query_chunk: DEFAULT_QUERY_CHUNK,
        })
    }

    fn attention_shape(&self, batch: usize, points: usize) -> AttentionShape {
        AttentionShape {
            batch_heads: batch * self.heads,
            points,
            d_head: self.d_model / self.heads,
            query_chunk: self.query_chunk,
        }
    }

    /// Forward over `inp [batch, points, d]` into `out [batch, points, d]`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        store: &ParamStore,
        inp: &[f32],
        out: &mut [f32],
        cache: &mut MhaCache,
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<()> {
        let op = "MultiHeadAttention::forward";
        let d = self.d_model;
        let rows = batch * points;
        let shape = || format!("[batch={batch}, points={points}, d={d}]");
        check_len(op, "inp", inp.len(), rows * d, shape)?;
        check_len(op, "out", out.len(), rows * d, shape)?;
        check_nonzero(op, "points", points)?;
        let (heads, dh) = (self.heads, d / self.heads);
        let n = rows * d;
        cache.scratch.resize(rows * 3 * d, 0.0);
        cache.qkv_heads.resize(3 * n, 0.0);
        cache.o_heads.resize(n, 0.0);
        cache.o_tokens.resize(n, 0.0);
        let w_in = store.value(self.in_proj_weight)?;
        let b_in = store.value(self.in_proj_bias)?;
        linear_forward(
            &mut cache.scratch,
            inp,
            w_in,
            Some(b_in),
            rows,
            d,
            3 * d,
            par,
        )?;
        for (which, dst) in cache.qkv_heads.chunks_exact_mut(n).enumerate() {
            split_heads(
                dst,
                &cache.scratch,
                3 * d,
                which * d,
                heads,
                points,
                dh,
                par,
            );
        }
        let (q, rest) = cache.qkv_heads.split_at(n);
        let (k, v) = rest.split_at(n);
        let shape = self.attention_shape(batch, points);
        attention_forward(&mut cache.o_heads, &mut cache.stats, q, k, v, shape, par)?;
        merge_heads(
            &mut cache.o_tokens,
            d,
            0,
            &cache.o_heads,
            heads,
            points,
            dh,
            par,
        );
        let w_out = store.value(self.out_proj_weight)?;
        let b_out = store.value(self.out_proj_bias)?;
        linear_forward(out, &cache.o_tokens, w_out, Some(b_out), rows, d, d, par)?;
        cache.shape = Some((batch, points));
        Ok(())
    }

    /// Backward: adds the four parameters' gradients into the store and, if given, the input's
    /// gradient into `dinp`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        dout: &[f32],
        dinp: Option<&mut [f32]>,
        cache: &mut MhaCache,
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<()> {
        let op = "MultiHeadAttention::backward";
        if cache.shape != Some((batch, points)) {
            return Err(NnError::InvalidParameter {
                op,
                name: "cache",
                message: format!(
                    "filled for (batch, points) = {:?}, called with ({batch}, {points})",
                    cache.shape
                ),
            });
        }
        let d = self.d_model;
        let rows = batch * points;
        let shape = || format!("[batch={batch}, points={points}, d={d}]");
        check_len(op, "inp", inp.len(), rows * d, shape)?;
        check_len(op, "dout", dout.len(), rows * d, shape)?;
        let (heads, dh) = (self.heads, d / self.heads);
        let n = rows * d;
        let (values, grads) = store.values_and_grads_mut();
        let w_in = self.in_proj_weight.of(values)?;
        let w_out = self.out_proj_weight.of(values)?;
        let [dw_in, db_in, dw_out, db_out] = disjoint_mut(
            grads,
            [
                self.in_proj_weight,
                self.in_proj_bias,
                self.out_proj_weight,
                self.out_proj_bias,
            ],
        )?;
        // Output projection; dO lands token-major in the first third of the scratch.
        let d_o_tok = &mut cache.scratch[..n];
        d_o_tok.fill(0.0);
        linear_backward(
            Some(&mut *d_o_tok),
            dw_out,
            Some(db_out),
            dout,
            &cache.o_tokens,
            w_out,
            rows,
            d,
            d,
            par,
        )?;
        // All zeros (the buffer is emptied after each pass): the attention backward adds into
        // dQ, dK and dV, and dO is overwritten by the split.
        cache.grad_heads.clear();
        cache.grad_heads.resize(4 * n, 0.0);
        let (d_o, dqkv) = cache.grad_heads.split_at_mut(n);
        split_heads(d_o, &cache.scratch, d, 0, heads, points, dh, par);
        {
            let (dq, rest) = dqkv.split_at_mut(n);
            let (dk, dv) = rest.split_at_mut(n);
            let (q, rest) = cache.qkv_heads.split_at(n);
            let (k, v) = rest.split_at(n);
            let shape = self.attention_shape(batch, points);
            attention_backward(
                dq,
                dk,
                dv,
                d_o,
                q,
                k,
                v,
                &cache.o_heads,
                &cache.stats,
                shape,
                par,
            )?;
        }
        for (which, src) in dqkv.chunks_exact(n).enumerate() {
            merge_heads(
                &mut cache.scratch,
                3 * d,
                which * d,
                src,
                heads,
                points,
                dh,
                par,
            );
        }
        // The head-major gradients are dead once merged: freed here rather than kept, so a
        // training step's peak holds them only while the attention backward runs.
        cache.grad_heads = Vec::new();
        linear_backward(
            dinp,
            dw_in,
            Some(db_in),
            &cache.scratch,
            inp,
            w_in,
            rows,
            d,
            3 * d,
            par,
        )
    }
}
