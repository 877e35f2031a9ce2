//! Encoders: a batch of partial clouds `[batch, points, 3]` → one latent vector per cloud
//! `[batch, latent]`.
//!
//! - [`PointNetEncoder`], the paper's "MLP" baseline (its Fig. 1(a)): point-wise layers
//!   `3 → 64 → 128 → latent`, each `Linear + BatchNorm1d + ReLU`, then a max-pool over the
//!   points. The paper describes it only as "maps each point into different dimensions and
//!   extracts the maximum value"; the ReLU on the last layer follows PF-Net's CMLP (which the
//!   paper compares with), where AtlasNet's PointNet leaves it out.
//! - [`TmlpEncoder`], the paper's TMLP (its Fig. 1(d)): the same point-wise `3 → 64 → 128`
//!   front, then one MHSA block at width 128 in place of the `128 → 256` convolution of the
//!   point-wise MLP (a post-norm transformer encoder layer, the paper's Eqs. 1–5:
//!   `A_out = LayerNorm(A_in + dropout(MHA(A_in)))`, `FF_out = LayerNorm(A_out +
//!   dropout(W2·ReLU(W1·A_out + b1) + b2))`, 8 heads, no positional encoding; LayerNorm
//!   because the paper's "Norm" is the cited transformer's), then `128 → latent` point-wise
//!   (`Linear + BatchNorm1d + ReLU`) and a max-pool, "without an extra skip connection
//!   structure and a maxpooling operation from different layers".
//!
//! - [`ConcatPoolEncoder`]: PF-Net's CMLP (Fig. 1(c)) and the paper's MSF (Fig. 1(b)), whose
//!   latents concatenate max-pools of several layers (1920 and 1408 wide); see [`crate::cmlp`]
//!   for the layer widths and our reading of MSF.
//!
//! Widths are configuration ([`EncoderWidths`]); the paper's are 64, 128 and a 1024-d latent.
//! Parameter names follow PyTorch modules: `encoder.conv{i}`, `encoder.bn{i}`,
//! `encoder.mhsa.{self_attn, norm1, linear1, linear2, norm2}`.

pub use crate::cmlp::ConcatPoolEncoder;
use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::{ChainScratch, pool_chain, run_chain};
use crate::mhsa_block::{BlockScratch, MhsaBlock};
use crate::pointwise::{Activation, PointwiseStack, StackSpec};
use crate::pooled_head::PooledHead;
use nn::{Mode, Par, ParamStore};
use rand::Rng;
use rayon::prelude::*;

/// Widths of an encoder.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderWidths {
    /// Point-wise layers before the latent layer (the paper: `[64, 128]`). For TMLP the last
    /// one is the attention width.
    pub point: Vec<usize>,
    /// Latent width (the paper: 1024).
    pub latent: usize,
    /// TMLP: attention heads (the paper: 8).
    pub heads: usize,
    /// TMLP: hidden width of the feed-forward sub-layer (not given in the paper; 256 by default).
    pub feed_forward: usize,
    /// TMLP: dropout probability on the two residual branches (not given in the paper; 0.1,
    /// `torch.nn.Transformer`'s default).
    pub dropout: f32,
    /// CMLP: point-wise widths; the last four are max-pooled and concatenated into the latent
    /// (PF-Net: `[64, 128, 256, 512, 1024]`, latent 1920). `latent` is not used by CMLP.
    #[serde(default = "paper_cmlp")]
    pub cmlp: Vec<usize>,
    /// MSF: point-wise widths; the last three are max-pooled and concatenated into the latent
    /// (our reading of the paper: `[64, 128, 256, 1024]`, latent 1408). `latent` is not used
    /// by MSF.
    #[serde(default = "paper_msf")]
    pub msf: Vec<usize>,
}

fn paper_cmlp() -> Vec<usize> {
    vec![64, 128, 256, 512, 1024]
}

fn paper_msf() -> Vec<usize> {
    vec![64, 128, 256, 1024]
}

impl EncoderWidths {
    /// The paper's widths.
    pub fn paper() -> Self {
        EncoderWidths {
            point: vec![64, 128],
            latent: 1024,
            heads: 8,
            feed_forward: 256,
            dropout: 0.1,
            cmlp: paper_cmlp(),
            msf: paper_msf(),
        }
    }
}

pub(crate) fn check_input(input: &[f32], batch: usize, points: usize) -> Result<()> {
    if batch == 0 || points == 0 {
        return Err(crate::error::invalid(
            "input",
            format!("batch ({batch}) and points ({points}) must both be at least 1"),
        ));
    }
    check_shape("input", input.len(), batch * points * 3, || {
        format!("[batch={batch}, points={points}, 3]")
    })?;
    if let Some(i) = input.iter().position(|v| !v.is_finite()) {
        return Err(crate::error::invalid(
            "input",
            format!("coordinate {} of point {} is not finite", i % 3, i / 3),
        ));
    }
    Ok(())
}

/// PointNet-style point-wise MLP encoder with a max-pool (the paper's "MLP"). The latent-wide
/// last layer and the pool train as one `PooledHead` (`pooled_head`).
#[derive(Clone, Debug)]
pub struct PointNetEncoder {
    /// `3 → point…`, absent when `point` is empty.
    front: Option<PointwiseStack>,
    head: PooledHead,
    /// The input, kept for the head's backward pass when there is no front stack.
    input: Vec<f32>,
    shape: Option<(usize, usize)>,
}

impl PointNetEncoder {
    /// Registers `encoder.conv{i}` / `encoder.bn{i}` for `3 → point… → latent`.
    pub fn new(store: &mut ParamStore, widths: &EncoderWidths) -> Result<Self> {
        let mut w = vec![3];
        w.extend_from_slice(&widths.point);
        let front = if w.len() > 1 {
            Some(PointwiseStack::new(
                store,
                StackSpec {
                    prefix: "encoder",
                    first_index: 1,
                    widths: &w,
                    last_bn: true,
                    last_act: Activation::Relu,
                },
            )?)
        } else {
            None
        };
        let c_in = *w.last().unwrap_or(&3);
        let head = PooledHead::new(store, "encoder", w.len(), c_in, widths.latent)?;
        Ok(PointNetEncoder {
            front,
            head,
            input: Vec::new(),
            shape: None,
        })
    }

    /// Latent width.
    pub fn latent(&self) -> usize {
        self.head.latent()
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
        let x = match &mut self.front {
            Some(front) => {
                front.forward(store, input, batch * points, mode, par)?;
                front.output()
            }
            None => {
                self.input.clear();
                self.input.extend_from_slice(input);
                &self.input
            }
        };
        let latent = self.head.forward(store, x, batch, points, mode, par)?;
        self.shape = Some((batch, points));
        Ok(latent)
    }

    /// The evaluation-mode latent of `input [batch, points, 3]`, keeping nothing: batch norm
    /// folded into each layer's epilogue, the last layer fused with the max-pool in row
    /// chunks.
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        check_input(input, batch, points)?;
        let mut layers = match &self.front {
            Some(front) => front.frozen(store)?,
            None => Vec::new(),
        };
        layers.push(self.head.frozen(store)?);
        pool_chain(&layers, layers.len() - 1, input, batch, points, par)
    }

    /// Adds every parameter's gradient for `d_latent [batch, latent]` into the store.
    pub fn backward(&mut self, store: &mut ParamStore, d_latent: &[f32], par: Par) -> Result<()> {
        let (batch, points) = self.shape.ok_or(CompletionError::NoForward {
            what: "PointNetEncoder",
        })?;
        let c = self.latent();
        check_shape("d_latent", d_latent.len(), batch * c, || {
            format!("[batch={batch}, latent={c}]")
        })?;
        match &mut self.front {
            Some(front) => {
                let mut d_front = vec![0.0; batch * points * front.c_out()];
                self.head
                    .backward(store, front.output(), d_latent, Some(&mut d_front), par)?;
                front.backward(store, &d_front, None, par)
            }
            None => self.head.backward(store, &self.input, d_latent, None, par),
        }
    }
}

/// The paper's Transformer-based MLP encoder.
#[derive(Clone, Debug)]
pub struct TmlpEncoder {
    front: PointwiseStack,
    block: MhsaBlock,
    head: PooledHead,
    shape: Option<(usize, usize)>,
}

impl TmlpEncoder {
    /// Registers `encoder.conv{i}`/`encoder.bn{i}` for the front and the latent layer and
    /// `encoder.mhsa.*` for the block.
    pub fn new(store: &mut ParamStore, widths: &EncoderWidths) -> Result<Self> {
        let Some(&d) = widths.point.last() else {
            return Err(crate::error::invalid(
                "point",
                "TMLP needs at least one point-wise layer before the attention block",
            ));
        };
        if widths.heads == 0 || d % widths.heads != 0 {
            return Err(crate::error::invalid(
                "heads",
                format!("{} heads must divide the attention width {d}", widths.heads),
            ));
        }
        let mut w = vec![3];
        w.extend_from_slice(&widths.point);
        let front = PointwiseStack::new(
            store,
            StackSpec {
                prefix: "encoder",
                first_index: 1,
                widths: &w,
                last_bn: true,
                last_act: Activation::Relu,
            },
        )?;
        let block = MhsaBlock::new(
            store,
            "encoder.mhsa",
            d,
            widths.heads,
            widths.feed_forward,
            widths.dropout,
        )?;
        let head = PooledHead::new(store, "encoder", w.len(), d, widths.latent)?;
        Ok(TmlpEncoder {
            front,
            block,
            head,
            shape: None,
        })
    }

    /// Latent width.
    pub fn latent(&self) -> usize {
        self.head.latent()
    }

    /// `input [batch, points, 3]` → latent `[batch, latent]`; dropout masks come from `rng`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward<R: Rng>(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
        par: Par,
    ) -> Result<&[f32]> {
        check_input(input, batch, points)?;
        self.shape = None;
        let rows = batch * points;
        self.front.forward(store, input, rows, mode, par)?;
        self.block
            .forward(store, self.front.output(), batch, points, mode, rng, par)?;
        let latent = self
            .head
            .forward(store, &self.block.out, batch, points, mode, par)?;
        self.shape = Some((batch, points));
        Ok(latent)
    }

    /// The evaluation-mode latent of `input [batch, points, 3]`, keeping nothing. Clouds run
    /// one at a time through front, attention block and head (the block never mixes clouds),
    /// so the scratch is one cloud's; with several clouds and a parallel `par` the clouds are
    /// spread over the rayon pool, each sequential inside.
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        check_input(input, batch, points)?;
        let front = self.front.frozen(store)?;
        let head = vec![self.head.frozen(store)?];
        let cloud = |scratch: &mut (ChainScratch, BlockScratch),
                     b: usize,
                     inner: Par|
         -> Result<Vec<f32>> {
            let x = &input[b * points * 3..(b + 1) * points * 3];
            let f = run_chain(&front, x, points, &mut scratch.0, inner)?;
            let out = self
                .block
                .infer(store, f, 1, points, &mut scratch.1, inner)?;
            pool_chain(&head, 0, out, 1, points, inner)
        };
        let latents: Vec<Result<Vec<f32>>> = if batch > 1 && matches!(par, Par::Rayon(_)) {
            (0..batch)
                .into_par_iter()
                .map_init(Default::default, |s, b| cloud(s, b, Par::Seq))
                .collect()
        } else {
            let mut s = Default::default();
            (0..batch).map(|b| cloud(&mut s, b, par)).collect()
        };
        let mut latent = Vec::with_capacity(batch * self.latent());
        for l in latents {
            latent.extend(l?);
        }
        Ok(latent)
    }

    /// Adds every parameter's gradient for `d_latent [batch, latent]` into the store.
    pub fn backward(&mut self, store: &mut ParamStore, d_latent: &[f32], par: Par) -> Result<()> {
        let (batch, points) = self.shape.ok_or(CompletionError::NoForward {
            what: "TmlpEncoder",
        })?;
        let c = self.latent();
        check_shape("d_latent", d_latent.len(), batch * c, || {
            format!("[batch={batch}, latent={c}]")
        })?;
        let d = self.front.c_out();
        let mut d_block_out = vec![0.0; batch * points * d];
        self.head.backward(
            store,
            &self.block.out,
            d_latent,
            Some(&mut d_block_out),
            par,
        )?;
        let mut d_front_out = vec![0.0; batch * points * d];
        self.block.backward(
            store,
            self.front.output(),
            &d_block_out,
            &mut d_front_out,
            par,
        )?;
        self.front.backward(store, &d_front_out, None, par)
    }
}

/// Which encoder a model uses. Names (CLI, configs, checkpoints) are the and the
/// paper's: `mlp` (PointNet), `cmlp`, `msf`, `tmlp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EncoderKind {
    /// [`PointNetEncoder`].
    #[serde(rename = "mlp")]
    PointNet,
    /// PF-Net's CMLP ([`ConcatPoolEncoder::cmlp`]).
    #[serde(rename = "cmlp")]
    Cmlp,
    /// The paper's multi-scale fusion ([`ConcatPoolEncoder::msf`]).
    #[serde(rename = "msf")]
    Msf,
    /// [`TmlpEncoder`].
    #[serde(rename = "tmlp")]
    Tmlp,
}

impl EncoderKind {
    /// Every kind, in the paper's table order.
    pub const ALL: [EncoderKind; 4] = [
        EncoderKind::PointNet,
        EncoderKind::Cmlp,
        EncoderKind::Msf,
        EncoderKind::Tmlp,
    ];

    /// The kind's name: `mlp`, `cmlp`, `msf`, `tmlp`.
    pub fn name(self) -> &'static str {
        match self {
            EncoderKind::PointNet => "mlp",
            EncoderKind::Cmlp => "cmlp",
            EncoderKind::Msf => "msf",
            EncoderKind::Tmlp => "tmlp",
        }
    }
}

impl std::str::FromStr for EncoderKind {
    type Err = CompletionError;

    fn from_str(s: &str) -> Result<Self> {
        EncoderKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                crate::error::invalid(
                    "encoder",
                    format!(
                        "unknown encoder {s:?}; expected one of {}",
                        EncoderKind::ALL.map(|k| k.name()).join(", ")
                    ),
                )
            })
    }
}

/// Any of the paper's encoders.
#[derive(Clone, Debug)]
pub enum Encoder {
    /// The paper's "MLP" (boxed, like the others: its stack keeps backward scratch).
    PointNet(Box<PointNetEncoder>),
    /// CMLP or MSF.
    ConcatPool(Box<ConcatPoolEncoder>),
    /// The paper's TMLP (boxed: it holds the attention block's many buffers).
    Tmlp(Box<TmlpEncoder>),
}

impl Encoder {
    /// Registers the encoder of the given kind.
    pub fn new(store: &mut ParamStore, kind: EncoderKind, widths: &EncoderWidths) -> Result<Self> {
        Ok(match kind {
            EncoderKind::PointNet => {
                Encoder::PointNet(Box::new(PointNetEncoder::new(store, widths)?))
            }
            EncoderKind::Cmlp => {
                Encoder::ConcatPool(Box::new(ConcatPoolEncoder::cmlp(store, widths)?))
            }
            EncoderKind::Msf => {
                Encoder::ConcatPool(Box::new(ConcatPoolEncoder::msf(store, widths)?))
            }
            EncoderKind::Tmlp => Encoder::Tmlp(Box::new(TmlpEncoder::new(store, widths)?)),
        })
    }

    /// Latent width.
    pub fn latent(&self) -> usize {
        match self {
            Encoder::PointNet(e) => e.latent(),
            Encoder::ConcatPool(e) => e.latent(),
            Encoder::Tmlp(e) => e.latent(),
        }
    }

    /// See [`TmlpEncoder::forward`]; only TMLP draws from `rng` (dropout).
    #[allow(clippy::too_many_arguments)]
    pub fn forward<R: Rng>(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        rng: &mut R,
        par: Par,
    ) -> Result<&[f32]> {
        match self {
            Encoder::PointNet(e) => e.forward(store, input, batch, points, mode, par),
            Encoder::ConcatPool(e) => e.forward(store, input, batch, points, mode, par),
            Encoder::Tmlp(e) => e.forward(store, input, batch, points, mode, rng, par),
        }
    }

    /// The evaluation-mode latent, keeping nothing (see each encoder's `infer`).
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        match self {
            Encoder::PointNet(e) => e.infer(store, input, batch, points, par),
            Encoder::ConcatPool(e) => e.infer(store, input, batch, points, par),
            Encoder::Tmlp(e) => e.infer(store, input, batch, points, par),
        }
    }

    /// Adds every parameter's gradient for `d_latent [batch, latent]` into the store.
    pub fn backward(&mut self, store: &mut ParamStore, d_latent: &[f32], par: Par) -> Result<()> {
        match self {
            Encoder::PointNet(e) => e.backward(store, d_latent, par),
            Encoder::ConcatPool(e) => e.backward(store, d_latent, par),
            Encoder::Tmlp(e) => e.backward(store, d_latent, par),
        }
    }
}
