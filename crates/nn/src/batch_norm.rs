//! `BatchNorm1d` over point features: per channel, statistics over all `rows = batch·points`
//! rows of a `[rows, channels]` buffer (PyTorch's `BatchNorm1d` on `[batch, channels, points]`
//! normalises over batch and points alike), or over the batch of a `[batch, channels]` buffer.
//!
//! Training mode normalises with the batch's mean and biased variance and updates the running
//! statistics as PyTorch does: `running = (1 − momentum)·running + momentum·batch`, with the
//! *unbiased* variance `Σ(x − μ)² / (rows − 1)` going into `running_var`. Evaluation mode
//! normalises with the running statistics.

use crate::Mode;
use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::infer::EpilogueActivation;
use crate::init::Init;
use crate::par::{chunks_mut, column_reduce, rows_per_chunk};
use crate::params::{Buffer, Param, ParamStore, disjoint_mut};
use faer::Par;

/// What [`batch_norm_forward`] keeps for the backward pass: per channel, the mean and
/// `1/√(var + eps)` it normalised with, and the mode (which decides whether gradients flow
/// through the statistics).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchNormCache {
    /// Mean used, per channel.
    pub mean: Vec<f32>,
    /// Reciprocal standard deviation used, per channel.
    pub rstd: Vec<f32>,
    /// Mode of the forward pass.
    pub mode: Option<Mode>,
}

/// Settings of a batch-norm layer (PyTorch's defaults: `eps = 1e-5`, `momentum = 0.1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatchNormConfig {
    /// Added to the variance.
    pub eps: f32,
    /// Weight of the new batch in the running statistics.
    pub momentum: f32,
}

impl Default for BatchNormConfig {
    fn default() -> Self {
        BatchNormConfig {
            eps: 1e-5,
            momentum: 0.1,
        }
    }
}

/// The trainable and running tensors a batch-norm pass reads.
pub struct BatchNormTensors<'a> {
    /// Scale `[channels]`.
    pub gamma: &'a [f32],
    /// Shift `[channels]`.
    pub beta: &'a [f32],
    /// Running mean `[channels]` (updated in training mode).
    pub running_mean: &'a mut [f32],
    /// Running variance `[channels]` (updated in training mode).
    pub running_var: &'a mut [f32],
}

/// Forward: normalises `inp [rows, channels]` into `out`, filling `cache`.
///
/// Training mode needs `rows ≥ 2` (PyTorch's "expected more than 1 value per channel").
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_forward(
    out: &mut [f32],
    cache: &mut BatchNormCache,
    t: BatchNormTensors<'_>,
    inp: &[f32],
    rows: usize,
    channels: usize,
    config: BatchNormConfig,
    mode: Mode,
    par: Par,
) -> Result<()> {
    batch_norm_act_forward(
        out,
        cache,
        t,
        inp,
        rows,
        channels,
        config,
        mode,
        EpilogueActivation::Identity,
        par,
    )
}

/// [`batch_norm_forward`] followed by `act` in the same pass over `out`: the same values as
/// the batch norm and then [`crate::relu_in_place`] or [`crate::tanh_in_place`], one memory
/// pass fewer.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_act_forward(
    out: &mut [f32],
    cache: &mut BatchNormCache,
    t: BatchNormTensors<'_>,
    inp: &[f32],
    rows: usize,
    channels: usize,
    config: BatchNormConfig,
    mode: Mode,
    act: EpilogueActivation,
    par: Par,
) -> Result<()> {
    let op = "batch_norm_forward";
    let c = channels;
    check_nonzero(op, "channels", c)?;
    let shape = || format!("[rows={rows}, channels={c}]");
    check_len(op, "inp", inp.len(), rows * c, shape)?;
    check_len(op, "out", out.len(), rows * c, shape)?;
    for (name, len) in [
        ("gamma", t.gamma.len()),
        ("beta", t.beta.len()),
        ("running_mean", t.running_mean.len()),
        ("running_var", t.running_var.len()),
    ] {
        check_len(op, name, len, c, shape)?;
    }
    if !(config.eps > 0.0 && (0.0..=1.0).contains(&config.momentum)) {
        return Err(NnError::InvalidParameter {
            op,
            name: "config",
            message: format!("need eps > 0 and momentum in [0, 1], got {config:?}"),
        });
    }
    cache.mean.resize(c, 0.0);
    cache.rstd.resize(c, 0.0);
    cache.mode = Some(mode);
    match mode {
        Mode::Train => {
            if rows < 2 {
                return Err(NnError::InvalidParameter {
                    op,
                    name: "rows",
                    message: format!("training needs more than 1 value per channel, got {rows}"),
                });
            }
            let mut sum = vec![0.0f64; c];
            column_reduce(par, rows, c, &mut sum, |r, acc| {
                for (a, &x) in acc.iter_mut().zip(&inp[r * c..(r + 1) * c]) {
                    *a += x;
                }
            });
            let mean: Vec<f32> = sum.iter().map(|s| (s / rows as f64) as f32).collect();
            let mut sq = vec![0.0f64; c];
            column_reduce(par, rows, c, &mut sq, |r, acc| {
                for ((a, &x), &m) in acc.iter_mut().zip(&inp[r * c..(r + 1) * c]).zip(&mean) {
                    *a += (x - m) * (x - m);
                }
            });
            let mo = config.momentum;
            for ch in 0..c {
                let var = sq[ch] / rows as f64;
                let unbiased = sq[ch] / (rows - 1) as f64;
                cache.mean[ch] = mean[ch];
                cache.rstd[ch] = (1.0 / (var + config.eps as f64).sqrt()) as f32;
                t.running_mean[ch] = (1.0 - mo) * t.running_mean[ch] + mo * mean[ch];
                t.running_var[ch] = (1.0 - mo) * t.running_var[ch] + mo * unbiased as f32;
            }
        }
        Mode::Eval => {
            for ch in 0..c {
                cache.mean[ch] = t.running_mean[ch];
                cache.rstd[ch] = 1.0 / (t.running_var[ch] + config.eps).sqrt();
            }
        }
    }
    // y = x·α + β' with α = γ·rstd and β' = β − μ·α, the form PyTorch's CPU kernel uses.
    let alpha: Vec<f32> = (0..c).map(|ch| t.gamma[ch] * cache.rstd[ch]).collect();
    let shift: Vec<f32> = (0..c)
        .map(|ch| t.beta[ch] - cache.mean[ch] * alpha[ch])
        .collect();
    match act {
        EpilogueActivation::Identity => affine_rows(out, inp, &alpha, &shift, par, |y| y),
        // `if y > 0 { y } else { 0 }`, not `max`: NaN becomes 0, as in `relu_in_place`.
        EpilogueActivation::Relu => {
            affine_rows(
                out,
                inp,
                &alpha,
                &shift,
                par,
                |y| {
                    if y > 0.0 { y } else { 0.0 }
                },
            )
        }
        EpilogueActivation::Tanh => affine_rows(out, inp, &alpha, &shift, par, f32::tanh),
    }
    Ok(())
}

/// `out[r, ch] = act(inp[r, ch]·alpha[ch] + shift[ch])`, rows in parallel chunks.
#[inline(always)]
fn affine_rows(
    out: &mut [f32],
    inp: &[f32],
    alpha: &[f32],
    shift: &[f32],
    par: Par,
    act: impl Fn(f32) -> f32 + Sync,
) {
    let c = alpha.len();
    let rpc = rows_per_chunk(c);
    chunks_mut(par, out, rpc * c, |chunk, oc| {
        let base = chunk * rpc * c;
        for (r, orow) in oc.chunks_exact_mut(c).enumerate() {
            let x = &inp[base + r * c..base + (r + 1) * c];
            for (((o, &xv), &a), &s) in orow.iter_mut().zip(x).zip(alpha).zip(shift) {
                *o = act(xv * a + s);
            }
        }
    });
}

/// Backward of [`batch_norm_forward`]: adds into `dgamma`, `dbeta` and (if given) `dinp`.
/// In training mode the gradient flows through the batch statistics; in evaluation mode the
/// statistics are constants.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_backward(
    dinp: Option<&mut [f32]>,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    dout: &[f32],
    inp: &[f32],
    gamma: &[f32],
    cache: &BatchNormCache,
    rows: usize,
    channels: usize,
    par: Par,
) -> Result<()> {
    let t = BackwardTensors {
        dout,
        relu_out: None,
        inp,
        gamma,
        cache,
    };
    backward_impl::<false>(dinp, dgamma, dbeta, t, rows, channels, par)
}

/// Backward of `relu(batch_norm(inp))` given the ReLU's output `out` (as kept by
/// [`batch_norm_act_forward`] with ReLU) and its gradient `dout`: the same values as
/// [`crate::relu_backward`] into a zeroed buffer followed by [`batch_norm_backward`], with the
/// ReLU's mask applied inside batch norm's two passes instead of in a pass (and a buffer) of
/// its own.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_relu_backward(
    dinp: Option<&mut [f32]>,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    dout: &[f32],
    out: &[f32],
    inp: &[f32],
    gamma: &[f32],
    cache: &BatchNormCache,
    rows: usize,
    channels: usize,
    par: Par,
) -> Result<()> {
    let t = BackwardTensors {
        dout,
        relu_out: Some(out),
        inp,
        gamma,
        cache,
    };
    backward_impl::<true>(dinp, dgamma, dbeta, t, rows, channels, par)
}

struct BackwardTensors<'a> {
    dout: &'a [f32],
    relu_out: Option<&'a [f32]>,
    inp: &'a [f32],
    gamma: &'a [f32],
    cache: &'a BatchNormCache,
}

/// The ReLU's gradient mask: `g` where the output is positive, else 0 (as `relu_backward`).
#[inline(always)]
fn masked<const RELU: bool>(g: f32, y: f32) -> f32 {
    if !RELU || y > 0.0 { g } else { 0.0 }
}

fn backward_impl<const RELU: bool>(
    dinp: Option<&mut [f32]>,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    t: BackwardTensors<'_>,
    rows: usize,
    channels: usize,
    par: Par,
) -> Result<()> {
    let BackwardTensors {
        dout,
        relu_out,
        inp,
        gamma,
        cache,
    } = t;
    let op = if RELU {
        "batch_norm_relu_backward"
    } else {
        "batch_norm_backward"
    };
    let c = channels;
    check_nonzero(op, "channels", c)?;
    let shape = || format!("[rows={rows}, channels={c}]");
    check_len(op, "inp", inp.len(), rows * c, shape)?;
    check_len(op, "dout", dout.len(), rows * c, shape)?;
    for (name, len) in [
        ("gamma", gamma.len()),
        ("dgamma", dgamma.len()),
        ("dbeta", dbeta.len()),
        ("cache.mean", cache.mean.len()),
        ("cache.rstd", cache.rstd.len()),
    ] {
        check_len(op, name, len, c, shape)?;
    }
    if let Some(d) = &dinp {
        check_len(op, "dinp", d.len(), rows * c, shape)?;
    }
    // Without the ReLU the mask is never read; `dout` stands in so both zip the same way.
    let out = relu_out.unwrap_or(dout);
    check_len(op, "out", out.len(), rows * c, shape)?;
    let Some(mode) = cache.mode else {
        return Err(NnError::InvalidParameter {
            op,
            name: "cache",
            message: "the cache was not filled by a forward pass".into(),
        });
    };
    let (mean, rstd) = (&cache.mean, &cache.rstd);
    // Σ dy and Σ dy·x̂ per channel, side by side in one reduction.
    let mut sums = vec![0.0f64; 2 * c];
    column_reduce(par, rows, 2 * c, &mut sums, |r, acc| {
        let (sd, sdx) = acc.split_at_mut(c);
        let x = &inp[r * c..(r + 1) * c];
        let dy = &dout[r * c..(r + 1) * c];
        let y = &out[r * c..(r + 1) * c];
        // Zipped rather than indexed, so that the loops vectorise.
        for ((a, &g), &yv) in sd.iter_mut().zip(dy).zip(y) {
            *a += masked::<RELU>(g, yv);
        }
        for (((((a, &g), &yv), &xv), &m), &s) in
            sdx.iter_mut().zip(dy).zip(y).zip(x).zip(mean).zip(rstd)
        {
            *a += masked::<RELU>(g, yv) * (xv - m) * s;
        }
    });
    for ch in 0..c {
        dbeta[ch] = (dbeta[ch] as f64 + sums[ch]) as f32;
        dgamma[ch] = (dgamma[ch] as f64 + sums[c + ch]) as f32;
    }
    let Some(dinp) = dinp else { return Ok(()) };
    let scale: Vec<f32> = (0..c).map(|ch| gamma[ch] * rstd[ch]).collect();
    let (mean_dy, mean_dyx): (Vec<f32>, Vec<f32>) = match mode {
        Mode::Train => (0..c)
            .map(|ch| {
                (
                    (sums[ch] / rows as f64) as f32,
                    (sums[c + ch] / rows as f64) as f32,
                )
            })
            .unzip(),
        Mode::Eval => (vec![0.0; c], vec![0.0; c]),
    };
    let rpc = rows_per_chunk(c);
    chunks_mut(par, dinp, rpc * c, |chunk, dc| {
        let base = chunk * rpc * c;
        for (r, drow) in dc.chunks_exact_mut(c).enumerate() {
            let x = &inp[base + r * c..base + (r + 1) * c];
            let dy = &dout[base + r * c..base + (r + 1) * c];
            let y = &out[base + r * c..base + (r + 1) * c];
            let per_channel = mean
                .iter()
                .zip(rstd)
                .zip(&scale)
                .zip(&mean_dy)
                .zip(&mean_dyx);
            for ((((d, &xv), &g), &yv), ((((&m, &s), &sc), &md), &mdx)) in
                drow.iter_mut().zip(x).zip(dy).zip(y).zip(per_channel)
            {
                let xhat = (xv - m) * s;
                *d += sc * (masked::<RELU>(g, yv) - md - xhat * mdx);
            }
        }
    });
    Ok(())
}

/// A batch-norm layer: `{name}.weight`, `{name}.bias` (trainable, `[channels]`) and buffers
/// `{name}.running_mean`, `{name}.running_var`, under PyTorch's names and initial values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatchNorm1d {
    /// Scale γ, initially 1.
    pub gamma: Param,
    /// Shift β, initially 0.
    pub beta: Param,
    /// Running mean, initially 0.
    pub running_mean: Buffer,
    /// Running variance, initially 1.
    pub running_var: Buffer,
    /// Channels.
    pub channels: usize,
    /// `eps` and `momentum`.
    pub config: BatchNormConfig,
}

impl BatchNorm1d {
    /// Registers a layer with PyTorch's defaults.
    pub fn new(store: &mut ParamStore, name: &str, channels: usize) -> Result<Self> {
        Self::with_config(store, name, channels, BatchNormConfig::default())
    }

    /// Registers a layer with the given `eps` and `momentum`.
    pub fn with_config(
        store: &mut ParamStore,
        name: &str,
        channels: usize,
        config: BatchNormConfig,
    ) -> Result<Self> {
        check_nonzero("BatchNorm1d::new", "channels", channels)?;
        Ok(BatchNorm1d {
            gamma: store.add_param(&format!("{name}.weight"), &[channels], Init::Ones)?,
            beta: store.add_param(&format!("{name}.bias"), &[channels], Init::Zeros)?,
            running_mean: store.add_buffer(
                &format!("{name}.running_mean"),
                &[channels],
                Init::Zeros,
            )?,
            running_var: store.add_buffer(
                &format!("{name}.running_var"),
                &[channels],
                Init::Ones,
            )?,
            channels,
            config,
        })
    }

    /// Forward over `inp [rows, channels]`; updates the running statistics in training mode.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        out: &mut [f32],
        cache: &mut BatchNormCache,
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        let id = EpilogueActivation::Identity;
        self.forward_act(store, inp, out, cache, rows, mode, id, par)
    }

    /// [`forward`](Self::forward) with `act` applied in the same pass
    /// ([`batch_norm_act_forward`]).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_act(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        out: &mut [f32],
        cache: &mut BatchNormCache,
        rows: usize,
        mode: Mode,
        act: EpilogueActivation,
        par: Par,
    ) -> Result<()> {
        // Not `parts_mut`: that would allocate the gradients an inference never needs.
        let (values, buffers) = store.values_and_buffers_mut();
        let [running_mean, running_var] =
            Buffer::disjoint_mut(buffers, [self.running_mean, self.running_var])?;
        let t = BatchNormTensors {
            gamma: self.gamma.of(values)?,
            beta: self.beta.of(values)?,
            running_mean,
            running_var,
        };
        batch_norm_act_forward(
            out,
            cache,
            t,
            inp,
            rows,
            self.channels,
            self.config,
            mode,
            act,
            par,
        )
    }

    /// Backward: adds into the store's γ and β gradients and, if given, `dinp`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        dout: &[f32],
        dinp: Option<&mut [f32]>,
        cache: &BatchNormCache,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let (values, grads) = store.values_and_grads_mut();
        let gamma = self.gamma.of(values)?;
        let [dg, db] = disjoint_mut(grads, [self.gamma, self.beta])?;
        batch_norm_backward(
            dinp,
            dg,
            db,
            dout,
            inp,
            gamma,
            cache,
            rows,
            self.channels,
            par,
        )
    }

    /// Backward of [`forward_act`](Self::forward_act) with ReLU, given its output `out`
    /// ([`batch_norm_relu_backward`]).
    #[allow(clippy::too_many_arguments)]
    pub fn backward_relu(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        out: &[f32],
        dout: &[f32],
        dinp: Option<&mut [f32]>,
        cache: &BatchNormCache,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let (values, grads) = store.values_and_grads_mut();
        let gamma = self.gamma.of(values)?;
        let [dg, db] = disjoint_mut(grads, [self.gamma, self.beta])?;
        batch_norm_relu_backward(
            dinp,
            dg,
            db,
            dout,
            out,
            inp,
            gamma,
            cache,
            rows,
            self.channels,
            par,
        )
    }
}
