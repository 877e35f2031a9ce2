//! The MHSA block of the paper's TMLP encoder (its Fig. 1(e), Eqs. 1–5): a transformer encoder
//! layer over the points of each cloud, post-norm, without positional encoding.
//!
//! ```text
//! Z      = MHA(A_in)                      8 heads, d = 128, no positional encoding (Eqs. 1–2)
//! A_out  = LayerNorm(A_in + dropout(Z))                                           (Eq. 3)
//! FF     = ReLU(A_out·W1 + b1)·W2 + b2    d → d_ff → d                            (Eq. 4)
//! FF_out = LayerNorm(A_out + dropout(FF))                                         (Eq. 5)
//! ```
//!
//! The paper names "Norm" without saying which; LayerNorm over each point's channels is what
//! the transformer it cites (Vaswani et al.) uses, and it does not mix clouds of a batch. It
//! does not give the feed-forward width either; the configuration sets it (default 256, the
//! width of the convolution the block replaces). Dropout sits where `torch.nn.Transformer`
//! puts it on the two residual branches; its probability is a configuration field.

use crate::error::{CompletionError, Result, check_shape};
use nn::{
    Epilogue, EpilogueActivation, LayerNorm, LayerNormCache, Linear, MhaCache, MhaScratch, Mode,
    MultiHeadAttention, Par, ParamStore,
};
use rand::Rng;

/// Scratch of [`MhsaBlock::infer`], reusable between calls and clouds.
#[derive(Clone, Debug, Default)]
pub(crate) struct BlockScratch {
    mha: MhaScratch,
    z: Vec<f32>,
    a_out: Vec<f32>,
    h: Vec<f32>,
    out: Vec<f32>,
}

/// One post-norm transformer encoder layer with its buffers.
#[derive(Clone, Debug)]
pub(crate) struct MhsaBlock {
    mha: MultiHeadAttention,
    norm1: LayerNorm,
    ff1: Linear,
    ff2: Linear,
    norm2: LayerNorm,
    dropout: f32,
    shape: Option<(usize, usize)>,
    mha_cache: MhaCache,
    z: Vec<f32>,
    mask1: Vec<f32>,
    r1: Vec<f32>,
    ln1_cache: LayerNormCache,
    a_out: Vec<f32>,
    h_relu: Vec<f32>,
    ff: Vec<f32>,
    mask2: Vec<f32>,
    r2: Vec<f32>,
    ln2_cache: LayerNormCache,
    pub(crate) out: Vec<f32>,
}

impl MhsaBlock {
    pub(crate) fn new(
        store: &mut ParamStore,
        prefix: &str,
        d: usize,
        heads: usize,
        d_ff: usize,
        dropout: f32,
    ) -> Result<Self> {
        if !(0.0..1.0).contains(&dropout) {
            return Err(crate::error::invalid(
                "dropout",
                format!("a probability in [0, 1) is required, got {dropout}"),
            ));
        }
        Ok(MhsaBlock {
            mha: MultiHeadAttention::new(store, &format!("{prefix}.self_attn"), d, heads)?,
            norm1: LayerNorm::new(store, &format!("{prefix}.norm1"), d)?,
            ff1: Linear::new(store, &format!("{prefix}.linear1"), d, d_ff, true)?,
            ff2: Linear::new(store, &format!("{prefix}.linear2"), d_ff, d, true)?,
            norm2: LayerNorm::new(store, &format!("{prefix}.norm2"), d)?,
            dropout,
            shape: None,
            mha_cache: MhaCache::default(),
            z: Vec::new(),
            mask1: Vec::new(),
            r1: Vec::new(),
            ln1_cache: LayerNormCache::default(),
            a_out: Vec::new(),
            h_relu: Vec::new(),
            ff: Vec::new(),
            mask2: Vec::new(),
            r2: Vec::new(),
            ln2_cache: LayerNormCache::default(),
            out: Vec::new(),
        })
    }

    /// Forward over `input [batch, points, d]`; the result is in `out`. Dropout masks are drawn
    /// from `rng` (training mode only).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn forward<R: Rng>(
        &mut self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
        par: Par,
    ) -> Result<()> {
        self.shape = None;
        let d = self.mha.d_model;
        let rows = batch * points;
        let n = rows * d;
        check_shape("input", input.len(), n, || {
            format!("[batch={batch}, points={points}, d={d}]")
        })?;
        for b in [&mut self.z, &mut self.r1, &mut self.a_out, &mut self.ff] {
            b.resize(n, 0.0);
        }
        for b in [&mut self.r2, &mut self.out] {
            b.resize(n, 0.0);
        }
        self.mha.forward(
            store,
            input,
            &mut self.z,
            &mut self.mha_cache,
            batch,
            points,
            par,
        )?;
        nn::dropout_residual_forward(
            &mut self.r1,
            &mut self.mask1,
            &self.z,
            input,
            self.dropout,
            mode,
            rng,
            par,
        )?;
        self.norm1.forward(
            store,
            &self.r1,
            &mut self.a_out,
            &mut self.ln1_cache,
            rows,
            par,
        )?;
        let d_ff = self.ff1.c_out;
        // The ReLU runs in place: its backward pass reads only its output.
        self.h_relu.resize(rows * d_ff, 0.0);
        self.ff1
            .forward(store, &self.a_out, &mut self.h_relu, rows, par)?;
        nn::relu_in_place(&mut self.h_relu, par);
        self.ff2
            .forward(store, &self.h_relu, &mut self.ff, rows, par)?;
        nn::dropout_residual_forward(
            &mut self.r2,
            &mut self.mask2,
            &self.ff,
            &self.a_out,
            self.dropout,
            mode,
            rng,
            par,
        )?;
        self.norm2.forward(
            store,
            &self.r2,
            &mut self.out,
            &mut self.ln2_cache,
            rows,
            par,
        )?;
        self.shape = Some((batch, points));
        Ok(())
    }

    /// The evaluation-mode block over `input [batch, points, d]` (dropout is the identity),
    /// keeping nothing: each residual add is fused with its LayerNorm and the feed-forward
    /// bias and ReLU with its product. The result lives in `scratch`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn infer<'s>(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        scratch: &'s mut BlockScratch,
        par: Par,
    ) -> Result<&'s [f32]> {
        let d = self.mha.d_model;
        let rows = batch * points;
        let n = rows * d;
        let s = scratch;
        for b in [&mut s.z, &mut s.a_out, &mut s.out] {
            b.resize(n, 0.0);
        }
        let (z, a_out, out) = (&mut s.z[..n], &mut s.a_out[..n], &mut s.out[..n]);
        self.mha
            .infer(store, input, z, &mut s.mha, batch, points, par)?;
        self.norm1
            .infer_residual(store, input, z, a_out, rows, par)?;
        let d_ff = self.ff1.c_out;
        s.h.resize(rows * d_ff, 0.0);
        let h = &mut s.h[..rows * d_ff];
        let bias = |l: &Linear| l.bias.map(|b| store.value(b)).transpose();
        let e1 = Epilogue::bias(bias(&self.ff1)?, d_ff, EpilogueActivation::Relu)?;
        nn::linear_epilogue_forward(h, a_out, store.value(self.ff1.weight)?, &e1, rows, d, par)?;
        let e2 = Epilogue::bias(bias(&self.ff2)?, d, EpilogueActivation::Identity)?;
        // The attention output is dead: its buffer takes the feed-forward output.
        nn::linear_epilogue_forward(z, h, store.value(self.ff2.weight)?, &e2, rows, d_ff, par)?;
        self.norm2.infer_residual(store, a_out, z, out, rows, par)?;
        Ok(out)
    }

    /// Adds parameter gradients into the store and the input's gradient into `d_input`;
    /// `input` is the forward pass's (the block reads it rather than keeping a copy).
    pub(crate) fn backward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        d_out: &[f32],
        d_input: &mut [f32],
        par: Par,
    ) -> Result<()> {
        let (batch, points) = self
            .shape
            .ok_or(CompletionError::NoForward { what: "MhsaBlock" })?;
        let rows = batch * points;
        let n = rows * self.mha.d_model;
        check_shape("input", input.len(), n, || {
            format!("[batch={batch}, points={points}, d={}]", self.mha.d_model)
        })?;
        let mut d_r2 = vec![0.0f32; n];
        self.norm2.backward(
            store,
            &self.r2,
            d_out,
            Some(&mut d_r2),
            &self.ln2_cache,
            rows,
            par,
        )?;
        // The residual passes d_r2 to A_out unchanged; the branch gets it through the mask.
        let mut d_a_out = d_r2.clone();
        let mut d_ff = vec![0.0f32; n];
        nn::dropout_backward(&mut d_ff, &d_r2, &self.mask2, par)?;
        let mut d_h = vec![0.0f32; self.h_relu.len()];
        self.ff2
            .backward(store, &self.h_relu, &d_ff, Some(&mut d_h), rows, par)?;
        nn::relu_backward_in_place(&mut d_h, &self.h_relu, par)?;
        self.ff1
            .backward(store, &self.a_out, &d_h, Some(&mut d_a_out), rows, par)?;
        let mut d_r1 = d_r2;
        d_r1.fill(0.0);
        self.norm1.backward(
            store,
            &self.r1,
            &d_a_out,
            Some(&mut d_r1),
            &self.ln1_cache,
            rows,
            par,
        )?;
        nn::add_backward(d_input, &d_r1)?;
        let mut d_z = d_ff;
        d_z.fill(0.0);
        nn::dropout_backward(&mut d_z, &d_r1, &self.mask1, par)?;
        self.mha.backward(
            store,
            input,
            &d_z,
            Some(d_input),
            &mut self.mha_cache,
            batch,
            points,
            par,
        )?;
        Ok(())
    }
}
