//! Point-wise layer stacks: `Linear → BatchNorm1d → activation` applied to every point of every
//! cloud (PyTorch's `Conv1d(kernel_size=1)` + `BatchNorm1d` + activation), the building block
//! of the encoders and of each decoder surface.
//!
//! A stack keeps every intermediate buffer for its backward pass and reuses them (and its
//! gradient scratch) between calls, so a training loop allocates only on the first step.

use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::FrozenLayer;
use nn::{
    BatchNorm1d, BatchNormCache, Epilogue, EpilogueActivation, Linear, Mode, Par, ParamStore,
};

/// The function applied after a layer's (optional) batch norm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Activation {
    Relu,
    Tanh,
    /// No activation: PointNet's last layer (`bn3(conv3(x))` before the max-pool in AtlasNet
    /// and MSN).
    Identity,
}

impl Activation {
    fn epilogue(self) -> EpilogueActivation {
        match self {
            Activation::Relu => EpilogueActivation::Relu,
            Activation::Tanh => EpilogueActivation::Tanh,
            Activation::Identity => EpilogueActivation::Identity,
        }
    }
}

/// Normalisation and activation after a linear map: the part shared with the decoder's first
/// layer, whose linear map is a broadcast-concat one.
#[derive(Clone, Debug)]
pub(crate) struct NormAct {
    pub(crate) bn: Option<BatchNorm1d>,
    pub(crate) act: Activation,
    bn_cache: BatchNormCache,
    /// Activation output.
    pub(crate) out: Vec<f32>,
}

impl NormAct {
    pub(crate) fn new(bn: Option<BatchNorm1d>, act: Activation) -> Self {
        NormAct {
            bn,
            act,
            bn_cache: BatchNormCache::default(),
            out: Vec::new(),
        }
    }

    /// The evaluation-mode map `act(bn(z + bias))` as one [`Epilogue`] over `c_out` channels.
    pub(crate) fn epilogue(
        &self,
        store: &ParamStore,
        bias: Option<&[f32]>,
        c_out: usize,
    ) -> Result<Epilogue> {
        let act = self.act.epilogue();
        Ok(match &self.bn {
            None => Epilogue::bias(bias, c_out, act)?,
            Some(bn) => Epilogue::fold_batch_norm(
                bias,
                store.value(bn.gamma)?,
                store.value(bn.beta)?,
                store.buffer_values(bn.running_mean)?,
                store.buffer_values(bn.running_var)?,
                bn.config.eps,
                act,
            )?,
        })
    }

    /// `out = act(bn(z))` over `z [rows, c]`.
    pub(crate) fn forward(
        &mut self,
        store: &mut ParamStore,
        z: &[f32],
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.out.resize(z.len(), 0.0);
        // The batch norm writes straight into `out` and the activation runs in place: the
        // backward pass reads only the activation's output (and `z`), so the normalised
        // values need no buffer of their own (a third of each layer's cache).
        // With a batch norm the activation runs in its normalising pass (one pass over the
        // layer's output fewer, the same values).
        match &self.bn {
            Some(bn) => {
                let act = self.act.epilogue();
                let cache = &mut self.bn_cache;
                bn.forward_act(store, z, &mut self.out, cache, rows, mode, act, par)?;
            }
            None => {
                self.out.copy_from_slice(z);
                match self.act {
                    Activation::Relu => nn::relu_in_place(&mut self.out, par),
                    Activation::Tanh => nn::tanh_in_place(&mut self.out, par),
                    Activation::Identity => {}
                }
            }
        }
        Ok(())
    }

    /// Writes (not adds) `d_z` from `d_out`, adding the batch norm's parameter gradients.
    /// `bn_scratch` holds the activation's input gradient for the length of the call (the
    /// caller decides whether it outlives it).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward(
        &mut self,
        store: &mut ParamStore,
        z: &[f32],
        d_out: &[f32],
        d_z: &mut Vec<f32>,
        bn_scratch: &mut Vec<f32>,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        d_z.clear();
        d_z.resize(z.len(), 0.0);
        bn_scratch.clear();
        if let (Some(bn), Activation::Relu) = (&self.bn, self.act) {
            // The ReLU's mask is applied inside batch norm's passes: no scratch, one pass fewer.
            let cache = &self.bn_cache;
            return Ok(bn.backward_relu(
                store,
                z,
                &self.out,
                d_out,
                Some(d_z),
                cache,
                rows,
                par,
            )?);
        }
        let d_act_in = match &self.bn {
            Some(_) => {
                bn_scratch.resize(z.len(), 0.0);
                &mut *bn_scratch
            }
            None => &mut *d_z,
        };
        match self.act {
            Activation::Relu => nn::relu_backward(d_act_in, d_out, &self.out, par)?,
            Activation::Tanh => nn::tanh_backward(d_act_in, d_out, &self.out, par)?,
            Activation::Identity => {
                check_shape("d_out", d_out.len(), d_act_in.len(), || {
                    format!("[rows={rows}, c]")
                })?;
                d_act_in.iter_mut().zip(d_out).for_each(|(d, g)| *d += g);
            }
        }
        if let Some(bn) = &self.bn {
            bn.backward(store, z, bn_scratch, Some(d_z), &self.bn_cache, rows, par)?;
        }
        Ok(())
    }
}

/// One `Linear → [BatchNorm1d] → activation` layer and its buffers.
#[derive(Clone, Debug)]
struct Layer {
    linear: Linear,
    post: NormAct,
    /// Linear output.
    z: Vec<f32>,
}

/// A sequence of point-wise layers over `[rows, c_in]`, `rows = batch·points`.
#[derive(Clone, Debug)]
pub(crate) struct PointwiseStack {
    layers: Vec<Layer>,
    /// A copy of the input, unless the caller keeps it ([`forward_borrowed`]).
    input: Vec<f32>,
    /// Whether the last forward pass copied its input.
    owns_input: bool,
    rows: Option<usize>,
    d_z: Vec<f32>,
    d_a: Vec<f32>,
    /// The batch norms' activation-gradient scratch.
    d_act: Vec<f32>,
}

/// How the layers of a stack are registered.
pub(crate) struct StackSpec<'a> {
    /// Name prefix; layer `i` (from 1) registers `{prefix}.conv{i}` and `{prefix}.bn{i}`.
    pub(crate) prefix: &'a str,
    /// Number of the first layer (so a stack can continue another one's numbering).
    pub(crate) first_index: usize,
    /// Input width followed by every layer's output width.
    pub(crate) widths: &'a [usize],
    /// Whether the last layer has batch norm.
    pub(crate) last_bn: bool,
    /// The last layer's activation (the others use ReLU).
    pub(crate) last_act: Activation,
}

impl PointwiseStack {
    pub(crate) fn new(store: &mut ParamStore, spec: StackSpec<'_>) -> Result<Self> {
        if spec.widths.len() < 2 {
            return Err(crate::error::invalid(
                "widths",
                format!(
                    "{}: a stack needs an input and at least one output width",
                    spec.prefix
                ),
            ));
        }
        let n = spec.widths.len() - 1;
        let mut layers = Vec::with_capacity(n);
        for (i, w) in spec.widths.windows(2).enumerate() {
            let idx = spec.first_index + i;
            let last = i + 1 == n;
            let linear = Linear::new(
                store,
                &format!("{}.conv{idx}", spec.prefix),
                w[0],
                w[1],
                true,
            )?;
            let bn = if !last || spec.last_bn {
                Some(BatchNorm1d::new(
                    store,
                    &format!("{}.bn{idx}", spec.prefix),
                    w[1],
                )?)
            } else {
                None
            };
            let act = if last {
                spec.last_act
            } else {
                Activation::Relu
            };
            layers.push(Layer {
                linear,
                post: NormAct::new(bn, act),
                z: Vec::new(),
            });
        }
        Ok(PointwiseStack {
            layers,
            input: Vec::new(),
            owns_input: false,
            rows: None,
            d_z: Vec::new(),
            d_a: Vec::new(),
            d_act: Vec::new(),
        })
    }

    /// The layers in inference form, borrowing their weights from `store`.
    pub(crate) fn frozen<'a>(&self, store: &'a ParamStore) -> Result<Vec<FrozenLayer<'a>>> {
        self.layers
            .iter()
            .map(|l| {
                let bias = l.linear.bias.map(|b| store.value(b)).transpose()?;
                Ok(FrozenLayer {
                    weight: store.value(l.linear.weight)?,
                    c_in: l.linear.c_in,
                    epilogue: l.post.epilogue(store, bias, l.linear.c_out)?,
                })
            })
            .collect()
    }

    pub(crate) fn c_out(&self) -> usize {
        self.layers.last().map_or(0, |l| l.linear.c_out)
    }

    /// Runs the stack over `input [rows, c_in]`; the result is [`output`](Self::output).
    pub(crate) fn forward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.input.clear();
        self.input.extend_from_slice(input);
        self.forward_inner(store, None, rows, mode, par)?;
        self.owns_input = true;
        Ok(())
    }

    /// [`forward`](Self::forward) without copying `input`: the caller keeps it unchanged and
    /// hands it to [`backward_borrowed`](Self::backward_borrowed).
    pub(crate) fn forward_borrowed(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.input = Vec::new();
        self.forward_inner(store, Some(input), rows, mode, par)
    }

    fn forward_inner(
        &mut self,
        store: &mut ParamStore,
        borrowed: Option<&[f32]>,
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.rows = None;
        self.owns_input = false;
        for i in 0..self.layers.len() {
            let (before, rest) = self.layers.split_at_mut(i);
            let layer = &mut rest[0];
            let x: &[f32] = match (before.last(), borrowed) {
                (Some(prev), _) => &prev.post.out,
                (None, Some(input)) => input,
                (None, None) => &self.input,
            };
            layer.z.resize(rows * layer.linear.c_out, 0.0);
            layer.linear.forward(store, x, &mut layer.z, rows, par)?;
            layer.post.forward(store, &layer.z, rows, mode, par)?;
        }
        self.rows = Some(rows);
        Ok(())
    }

    pub(crate) fn output(&self) -> &[f32] {
        self.layers.last().map_or(&[], |l| &l.post.out)
    }

    /// Adds parameter gradients and, if given, the input's gradient into `d_input`, after a
    /// [`forward`](Self::forward).
    pub(crate) fn backward(
        &mut self,
        store: &mut ParamStore,
        d_output: &[f32],
        d_input: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        if !self.owns_input {
            return Err(CompletionError::NoForward {
                what: "PointwiseStack",
            });
        }
        self.backward_inner(store, None, d_output, d_input, par)
    }

    /// [`backward`](Self::backward) after a [`forward_borrowed`](Self::forward_borrowed) over
    /// the same `input`.
    pub(crate) fn backward_borrowed(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        d_output: &[f32],
        d_input: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        if self.owns_input {
            return Err(crate::error::invalid(
                "input",
                "PointwiseStack::backward_borrowed after a forward that copied its input",
            ));
        }
        self.backward_inner(store, Some(input), d_output, d_input, par)
    }

    fn backward_inner(
        &mut self,
        store: &mut ParamStore,
        borrowed: Option<&[f32]>,
        d_output: &[f32],
        d_input: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        let rows = self.rows.ok_or(CompletionError::NoForward {
            what: "PointwiseStack",
        })?;
        if let Some(input) = borrowed {
            let c_in = self.layers.first().map_or(0, |l| l.linear.c_in);
            check_shape("input", input.len(), rows * c_in, || {
                format!("[rows={rows}, c_in={c_in}]")
            })?;
        }
        let mut d_input = d_input;
        let top = self.layers.len().saturating_sub(1);
        for i in (0..self.layers.len()).rev() {
            let (before, rest) = self.layers.split_at_mut(i);
            let layer = &mut rest[0];
            // The top layer reads `d_output` in place: copying it cost a buffer as wide as
            // the stack's output (the encoder's 1024-d head over every point).
            let d_out: &[f32] = if i == top { d_output } else { &self.d_a };
            layer.post.backward(
                store,
                &layer.z,
                d_out,
                &mut self.d_z,
                &mut self.d_act,
                rows,
                par,
            )?;
            let x: &[f32] = match (before.last(), borrowed) {
                (Some(prev), _) => &prev.post.out,
                (None, Some(input)) => input,
                (None, None) => &self.input,
            };
            if i > 0 {
                self.d_a.clear();
                self.d_a.resize(rows * layer.linear.c_in, 0.0);
                layer
                    .linear
                    .backward(store, x, &self.d_z, Some(&mut self.d_a), rows, par)?;
            } else {
                layer
                    .linear
                    .backward(store, x, &self.d_z, d_input.take(), rows, par)?;
            }
        }
        // Gradient scratch is not kept between steps: the forward caches of every layer are
        // live again by the next backward, and these would only add to that peak.
        self.d_z = Vec::new();
        self.d_a = Vec::new();
        self.d_act = Vec::new();
        Ok(())
    }
}
