//! `LayerNorm` over the channels of each row of a `[rows, channels]` buffer (biased variance,
//! `eps` inside the square root, affine γ and β), as `torch.nn.LayerNorm(channels)`.

use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::init::Init;
use crate::par::{chunks_mut, chunks3_mut, column_reduce, rows_per_chunk};
use crate::params::{Param, ParamStore, disjoint_mut};
use crate::simd::lane_sum;
use faer::Par;

/// Per-row statistics [`layer_norm_forward`] keeps for the backward pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LayerNormCache {
    /// Mean of each row.
    pub mean: Vec<f32>,
    /// `1/√(var + eps)` of each row.
    pub rstd: Vec<f32>,
}

fn check(
    op: &'static str,
    rows: usize,
    c: usize,
    lens: &[(&'static str, usize, usize)],
) -> Result<()> {
    check_nonzero(op, "channels", c)?;
    for &(name, got, want) in lens {
        check_len(op, name, got, want, || {
            format!("[rows={rows}, channels={c}]")
        })?;
    }
    Ok(())
}

/// Forward: `out[r] = (inp[r] − μ_r)·rstd_r·γ + β`, filling `cache` with μ and rstd.
#[allow(clippy::too_many_arguments)]
pub fn layer_norm_forward(
    out: &mut [f32],
    cache: &mut LayerNormCache,
    inp: &[f32],
    gamma: &[f32],
    beta: &[f32],
    rows: usize,
    channels: usize,
    eps: f32,
    par: Par,
) -> Result<()> {
    let c = channels;
    let op = "layer_norm_forward";
    check(
        op,
        rows,
        c,
        &[
            ("inp", inp.len(), rows * c),
            ("out", out.len(), rows * c),
            ("gamma", gamma.len(), c),
            ("beta", beta.len(), c),
        ],
    )?;
    if eps.is_nan() || eps <= 0.0 {
        return Err(NnError::InvalidParameter {
            op,
            name: "eps",
            message: format!("must be positive, got {eps}"),
        });
    }
    cache.mean.resize(rows, 0.0);
    cache.rstd.resize(rows, 0.0);
    let rpc = rows_per_chunk(c);
    chunks3_mut(
        par,
        out,
        rpc * c,
        &mut cache.mean,
        rpc,
        &mut cache.rstd,
        rpc,
        |chunk, oc, mc, sc| {
            let base = chunk * rpc * c;
            for (r, orow) in oc.chunks_exact_mut(c).enumerate() {
                let x = &inp[base + r * c..base + (r + 1) * c];
                let mean = lane_sum(c, |i| x[i]) / c as f32;
                let var = lane_sum(c, |i| (x[i] - mean) * (x[i] - mean)) / c as f32;
                let rstd = 1.0 / (var + eps).sqrt();
                for (((o, &xv), &g), &b) in orow.iter_mut().zip(x).zip(gamma).zip(beta) {
                    *o = (xv - mean) * rstd * g + b;
                }
                mc[r] = mean;
                sc[r] = rstd;
            }
        },
    );
    Ok(())
}

/// Backward of [`layer_norm_forward`]: adds into `dgamma`, `dbeta` and (if given) `dinp`.
#[allow(clippy::too_many_arguments)]
pub fn layer_norm_backward(
    dinp: Option<&mut [f32]>,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    dout: &[f32],
    inp: &[f32],
    gamma: &[f32],
    cache: &LayerNormCache,
    rows: usize,
    channels: usize,
    par: Par,
) -> Result<()> {
    let c = channels;
    let op = "layer_norm_backward";
    check(
        op,
        rows,
        c,
        &[
            ("inp", inp.len(), rows * c),
            ("dout", dout.len(), rows * c),
            ("gamma", gamma.len(), c),
            ("dgamma", dgamma.len(), c),
            ("dbeta", dbeta.len(), c),
            ("cache.mean", cache.mean.len(), rows),
            ("cache.rstd", cache.rstd.len(), rows),
            (
                "dinp",
                dinp.as_ref().map_or(rows * c, |d| d.len()),
                rows * c,
            ),
        ],
    )?;
    let (mean, rstd) = (&cache.mean, &cache.rstd);
    let mut sums = vec![0.0f64; 2 * c];
    column_reduce(par, rows, 2 * c, &mut sums, |r, acc| {
        let (sb, sg) = acc.split_at_mut(c);
        let x = &inp[r * c..(r + 1) * c];
        let dy = &dout[r * c..(r + 1) * c];
        let (m, s) = (mean[r], rstd[r]);
        // Zipped rather than indexed, so that the loops vectorise.
        for (a, &g) in sb.iter_mut().zip(dy) {
            *a += g;
        }
        for ((a, &g), &xv) in sg.iter_mut().zip(dy).zip(x) {
            *a += g * (xv - m) * s;
        }
    });
    for ch in 0..c {
        dbeta[ch] = (dbeta[ch] as f64 + sums[ch]) as f32;
        dgamma[ch] = (dgamma[ch] as f64 + sums[c + ch]) as f32;
    }
    let Some(dinp) = dinp else { return Ok(()) };
    let rpc = rows_per_chunk(c);
    chunks_mut(par, dinp, rpc * c, |chunk, dc| {
        let r0 = chunk * rpc;
        for (r, drow) in dc.chunks_exact_mut(c).enumerate() {
            let row = r0 + r;
            let x = &inp[row * c..(row + 1) * c];
            let dy = &dout[row * c..(row + 1) * c];
            let (m, s) = (mean[row], rstd[row]);
            // dx = rstd·(g − mean(g) − x̂·mean(g·x̂)) with g = γ·dy.
            let mut g_mean = 0.0f32;
            let mut gx_mean = 0.0f32;
            for ch in 0..c {
                let g = gamma[ch] * dy[ch];
                g_mean += g;
                gx_mean += g * (x[ch] - m) * s;
            }
            g_mean /= c as f32;
            gx_mean /= c as f32;
            for (((d, &xv), &g), &ga) in drow.iter_mut().zip(x).zip(dy).zip(gamma) {
                let xhat = (xv - m) * s;
                *d += s * (ga * g - g_mean - xhat * gx_mean);
            }
        }
    });
    Ok(())
}

/// A layer-norm layer: `{name}.weight` (γ, ones) and `{name}.bias` (β, zeros), `[channels]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerNorm {
    /// Scale γ.
    pub gamma: Param,
    /// Shift β.
    pub beta: Param,
    /// Channels normalised over.
    pub channels: usize,
    /// Added to the variance (PyTorch's default 1e-5).
    pub eps: f32,
}

impl LayerNorm {
    /// Registers a layer with `eps = 1e-5`.
    pub fn new(store: &mut ParamStore, name: &str, channels: usize) -> Result<Self> {
        check_nonzero("LayerNorm::new", "channels", channels)?;
        Ok(LayerNorm {
            gamma: store.add_param(&format!("{name}.weight"), &[channels], Init::Ones)?,
            beta: store.add_param(&format!("{name}.bias"), &[channels], Init::Zeros)?,
            channels,
            eps: 1e-5,
        })
    }

    /// Forward over `inp [rows, channels]`.
    pub fn forward(
        &self,
        store: &ParamStore,
        inp: &[f32],
        out: &mut [f32],
        cache: &mut LayerNormCache,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let g = store.value(self.gamma)?;
        let b = store.value(self.beta)?;
        layer_norm_forward(out, cache, inp, g, b, rows, self.channels, self.eps, par)
    }

    /// Backward: adds into the store's γ and β gradients and, if given, `dinp`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        dout: &[f32],
        dinp: Option<&mut [f32]>,
        cache: &LayerNormCache,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let (values, grads) = store.values_and_grads_mut();
        let gamma = self.gamma.of(values)?;
        let [dg, db] = disjoint_mut(grads, [self.gamma, self.beta])?;
        layer_norm_backward(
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
}
