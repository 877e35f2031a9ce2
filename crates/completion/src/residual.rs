//! MSN's residual refinement network (`PointNetRes` in MSN's `model.py`): a PointNet
//! segmentation-style network that maps each point of the fused, resampled cloud (`x, y, z`
//! and a source flag) to a 3-D offset in (−1, 1).
//!
//! ```text
//! a1 = ReLU(BN(conv1 x))            4 → 64          (kept: the point feature)
//! a3 = BN(conv3 ReLU(BN(conv2 a1))) 64 → 128 → 1024 (no ReLU, as MSN)
//! g  = max over points of a3                         [batch, 1024]
//! y  = [g ⊕ a1] → 512 → 256 → 128 → 3                BN+ReLU, last layer tanh
//! ```
//!
//! Parameters `res.conv{1..7}`, `res.bn{1..6}` (MSN also declares a `bn7` it never uses; it is
//! not registered here). The first head layer is nn's [`BroadcastConcatLinear`], so the global
//! feature's product is computed once per cloud. Widths are [`ResidualWidths`].

use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::{ChainScratch, pool_chain, run_chain};
use crate::pointwise::{Activation, NormAct, PointwiseStack, StackSpec};
use nn::gemm::{Op, Strided, gemm_strided};
use nn::{BatchNorm1d, BroadcastConcatLinear, Mode, Par, ParamStore};

/// Channels of each refinement input point: `x, y, z` and the source flag.
pub const RESIDUAL_INPUT_CHANNELS: usize = 4;

/// Widths of the refinement network.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualWidths {
    /// Point-feature and global-feature layers (MSN: `[64, 128, 1024]`).
    pub front: [usize; 3],
    /// Head layers before the 3-D output (MSN: `[512, 256, 128]`).
    pub head: [usize; 3],
}

impl ResidualWidths {
    /// MSN's widths.
    pub fn msn() -> Self {
        ResidualWidths {
            front: [64, 128, 1024],
            head: [512, 256, 128],
        }
    }
}

impl Default for ResidualWidths {
    fn default() -> Self {
        Self::msn()
    }
}

/// MSN's `PointNetRes`.
#[derive(Clone, Debug)]
pub struct ResidualNet {
    feature: PointwiseStack,
    global: PointwiseStack,
    argmax: Vec<u32>,
    pooled: Vec<f32>,
    first: BroadcastConcatLinear,
    first_post: NormAct,
    z4: Vec<f32>,
    head: PointwiseStack,
    shape: Option<(usize, usize)>,
}

impl ResidualNet {
    /// Registers `res.*`.
    pub fn new(store: &mut ParamStore, widths: &ResidualWidths) -> Result<Self> {
        let [f1, f2, f3] = widths.front;
        let [h1, h2, h3] = widths.head;
        let feature = PointwiseStack::new(
            store,
            spec(1, &[RESIDUAL_INPUT_CHANNELS, f1], true, Activation::Relu),
        )?;
        let global =
            PointwiseStack::new(store, spec(2, &[f1, f2, f3], true, Activation::Identity))?;
        let first = BroadcastConcatLinear::new(store, "res.conv4", f3, f1, h1, true)?;
        let bn4 = BatchNorm1d::new(store, "res.bn4", h1)?;
        let head = PointwiseStack::new(store, spec(5, &[h1, h2, h3, 3], false, Activation::Tanh))?;
        Ok(ResidualNet {
            feature,
            global,
            argmax: Vec::new(),
            pooled: Vec::new(),
            first,
            first_post: NormAct::new(Some(bn4), Activation::Relu),
            z4: Vec::new(),
            head,
            shape: None,
        })
    }

    /// Offsets `[batch, points, 3]` for `input [batch, points, 4]`.
    pub fn forward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        par: Par,
    ) -> Result<&[f32]> {
        self.shape = None;
        check_shape(
            "residual input",
            input.len(),
            batch * points * RESIDUAL_INPUT_CHANNELS,
            || format!("[batch={batch}, points={points}, {RESIDUAL_INPUT_CHANNELS}]"),
        )?;
        let rows = batch * points;
        self.feature.forward(store, input, rows, mode, par)?;
        self.global
            .forward(store, self.feature.output(), rows, mode, par)?;
        let c = self.global.c_out();
        self.pooled.resize(batch * c, 0.0);
        nn::max_pool_points_forward(
            &mut self.pooled,
            &mut self.argmax,
            self.global.output(),
            batch,
            points,
            c,
            par,
        )?;
        self.z4.resize(rows * self.first.c_out, 0.0);
        self.first.forward(
            store,
            &self.pooled,
            self.feature.output(),
            &mut self.z4,
            batch,
            points,
            par,
        )?;
        self.first_post.forward(store, &self.z4, rows, mode, par)?;
        self.head
            .forward(store, &self.first_post.out, rows, mode, par)?;
        self.shape = Some((batch, points));
        Ok(self.head.output())
    }

    /// Offsets `[batch, points, 3]` for `input [batch, points, 4]` in evaluation mode,
    /// keeping nothing: batch norm folded into each layer's epilogue, the global feature's
    /// last layer fused with its max-pool, and the `global ⊕ feature` layer computed as
    /// `W_g·g` once per cloud plus `W_f·feature` per point.
    pub fn infer(
        &self,
        store: &ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<Vec<f32>> {
        check_shape(
            "residual input",
            input.len(),
            batch * points * RESIDUAL_INPUT_CHANNELS,
            || format!("[batch={batch}, points={points}, {RESIDUAL_INPUT_CHANNELS}]"),
        )?;
        let rows = batch * points;
        let mut scratch = ChainScratch::default();
        let feature =
            run_chain(&self.feature.frozen(store)?, input, rows, &mut scratch, par)?.to_vec();
        let global = self.global.frozen(store)?;
        let g = pool_chain(&global, global.len() - 1, &feature, batch, points, par)?;
        let (cg, cl, c) = (self.first.cg, self.first.cl, self.first.c_out);
        let w = store.value(self.first.weight)?;
        let bias = self.first.bias.map(|b| store.value(b)).transpose()?;
        let epi = self.first_post.epilogue(store, bias, c)?;
        let mut g_part = vec![0.0f32; batch * c];
        gemm_strided(
            Strided::new(&mut g_part, c),
            Strided::new(&g, cg),
            Op::N,
            Strided::new(w, cg + cl),
            Op::T,
            (batch, c, cg),
            1.0,
            false,
            par,
        )?;
        let mut z = vec![0.0f32; rows * c];
        gemm_strided(
            Strided::new(&mut z, c),
            Strided::new(&feature, cl),
            Op::N,
            Strided::new(&w[cg..], cg + cl),
            Op::T,
            (rows, c, cl),
            1.0,
            false,
            par,
        )?;
        // z·α + (W_g·g + bias − μ)·α + β: the epilogue's shift is per channel, the global
        // part per cloud, so both go in before the activation.
        let act_only = nn::Epilogue::new(vec![1.0; c], vec![0.0; c], epi.activation())?;
        for (r, row) in z.chunks_exact_mut(c).enumerate() {
            let gp = &g_part[(r / points) * c..(r / points + 1) * c];
            for ((v, &a), (&t, &gv)) in row
                .iter_mut()
                .zip(epi.scale())
                .zip(epi.shift().iter().zip(gp))
            {
                *v = (*v + gv) * a + t;
            }
            act_only.apply_row(row);
        }
        Ok(run_chain(&self.head.frozen(store)?, &z, rows, &mut scratch, par)?.to_vec())
    }

    /// Adds parameter gradients and the input's gradient into `d_input [batch, points, 4]`
    /// for `d_offsets [batch, points, 3]`.
    pub fn backward(
        &mut self,
        store: &mut ParamStore,
        d_offsets: &[f32],
        d_input: &mut [f32],
        par: Par,
    ) -> Result<()> {
        let (batch, points) = self.shape.ok_or(CompletionError::NoForward {
            what: "ResidualNet",
        })?;
        let rows = batch * points;
        check_shape("d_offsets", d_offsets.len(), rows * 3, || {
            format!("[batch={batch}, points={points}, 3]")
        })?;
        let mut d_a4 = vec![0.0f32; self.first_post.out.len()];
        self.head.backward(store, d_offsets, Some(&mut d_a4), par)?;
        let mut d_z4 = Vec::new();
        self.first_post.backward(
            store,
            &self.z4,
            &d_a4,
            &mut d_z4,
            &mut Vec::new(),
            rows,
            par,
        )?;
        let mut d_pooled = vec![0.0f32; self.pooled.len()];
        let mut d_feature = vec![0.0f32; rows * self.feature.c_out()];
        self.first.backward(
            store,
            &self.pooled,
            self.feature.output(),
            &d_z4,
            Some(&mut d_pooled),
            Some(&mut d_feature),
            batch,
            points,
            par,
        )?;
        let c = self.global.c_out();
        let mut d_global = vec![0.0f32; rows * c];
        nn::max_pool_points_backward(&mut d_global, &d_pooled, &self.argmax, batch, points, c)?;
        self.global
            .backward(store, &d_global, Some(&mut d_feature), par)?;
        self.feature.backward(store, &d_feature, Some(d_input), par)
    }
}

fn spec(
    first_index: usize,
    widths: &[usize],
    last_bn: bool,
    last_act: Activation,
) -> StackSpec<'_> {
    StackSpec {
        prefix: "res",
        first_index,
        widths,
        last_bn,
        last_act,
    }
}
