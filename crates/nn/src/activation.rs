//! Element-wise layers: ReLU, tanh and dropout. Backward passes read the forward *output*
//! (ReLU's mask is `out > 0`, tanh's derivative is `1 − out²`), so the input need not be kept.

use crate::Mode;
use crate::error::{NnError, Result, check_len};
use crate::par::chunks_mut;
use faer::Par;
use rand::Rng;

/// Elements per parallel chunk of element-wise loops.
const CHUNK: usize = 1 << 15;

fn same_len(op: &'static str, names: [&'static str; 2], a: usize, b: usize) -> Result<()> {
    check_len(op, names[1], b, a, || format!("[{a}] like `{}`", names[0]))
}

/// `out = max(inp, 0)`.
pub fn relu_forward(out: &mut [f32], inp: &[f32], par: Par) -> Result<()> {
    same_len("relu_forward", ["inp", "out"], inp.len(), out.len())?;
    chunks_mut(par, out, CHUNK, |i, oc| {
        for (o, &x) in oc.iter_mut().zip(&inp[i * CHUNK..]) {
            *o = if x > 0.0 { x } else { 0.0 };
        }
    });
    Ok(())
}

/// `dinp += dout` where `out > 0` (PyTorch's convention: the derivative at 0 is 0).
pub fn relu_backward(dinp: &mut [f32], dout: &[f32], out: &[f32], par: Par) -> Result<()> {
    same_len("relu_backward", ["out", "dout"], out.len(), dout.len())?;
    same_len("relu_backward", ["out", "dinp"], out.len(), dinp.len())?;
    chunks_mut(par, dinp, CHUNK, |i, dc| {
        let s = i * CHUNK;
        for ((d, &g), &y) in dc.iter_mut().zip(&dout[s..]).zip(&out[s..]) {
            *d += if y > 0.0 { g } else { 0.0 };
        }
    });
    Ok(())
}

/// The ReLU's backward pass in place: `d ← d` where `out > 0`, else 0 (what [`relu_backward`]
/// adds into a zero buffer), for a caller that no longer needs the output gradient.
pub fn relu_backward_in_place(d: &mut [f32], out: &[f32], par: Par) -> Result<()> {
    same_len("relu_backward_in_place", ["out", "d"], out.len(), d.len())?;
    chunks_mut(par, d, CHUNK, |i, dc| {
        for (g, &y) in dc.iter_mut().zip(&out[i * CHUNK..]) {
            *g = if y > 0.0 { *g } else { 0.0 };
        }
    });
    Ok(())
}

/// ReLU in place: `x ← max(x, 0)`, the same values as [`relu_forward`] (NaN becomes 0), for
/// callers that need not keep the activation's input (it saves a buffer of the input's size).
pub fn relu_in_place(x: &mut [f32], par: Par) {
    chunks_mut(par, x, CHUNK, |_, c| {
        for v in c.iter_mut() {
            *v = if *v > 0.0 { *v } else { 0.0 };
        }
    });
}

/// tanh in place, the same values as [`tanh_forward`].
pub fn tanh_in_place(x: &mut [f32], par: Par) {
    chunks_mut(par, x, CHUNK, |_, c| {
        for v in c.iter_mut() {
            *v = v.tanh();
        }
    });
}

/// `out = tanh(inp)`.
pub fn tanh_forward(out: &mut [f32], inp: &[f32], par: Par) -> Result<()> {
    same_len("tanh_forward", ["inp", "out"], inp.len(), out.len())?;
    chunks_mut(par, out, CHUNK, |i, oc| {
        for (o, &x) in oc.iter_mut().zip(&inp[i * CHUNK..]) {
            *o = x.tanh();
        }
    });
    Ok(())
}

/// `dinp += dout · (1 − out²)`.
pub fn tanh_backward(dinp: &mut [f32], dout: &[f32], out: &[f32], par: Par) -> Result<()> {
    same_len("tanh_backward", ["out", "dout"], out.len(), dout.len())?;
    same_len("tanh_backward", ["out", "dinp"], out.len(), dinp.len())?;
    chunks_mut(par, dinp, CHUNK, |i, dc| {
        let s = i * CHUNK;
        for ((d, &g), &y) in dc.iter_mut().zip(&dout[s..]).zip(&out[s..]) {
            *d += g * (1.0 - y * y);
        }
    });
    Ok(())
}

/// Inverted dropout: in training mode each element is zeroed with probability `p` and the
/// survivors scaled by `1/(1 − p)`, so evaluation mode is the identity. `mask` receives the
/// factor (0 or `1/(1 − p)`) applied to each element; it is drawn from `rng` in element order,
/// so the same seed gives the same mask whatever the thread count.
pub fn dropout_forward(
    out: &mut [f32],
    mask: &mut Vec<f32>,
    inp: &[f32],
    p: f32,
    mode: Mode,
    rng: &mut impl Rng,
) -> Result<()> {
    let op = "dropout_forward";
    same_len(op, ["inp", "out"], inp.len(), out.len())?;
    draw_mask(op, mask, inp.len(), p, mode, rng)?;
    apply_mask(out, inp, mask)
}

/// [`dropout_forward`] followed by a residual connection, in one parallel pass: `out = inp ∘
/// mask + residual` (the same values as the two steps).
#[allow(clippy::too_many_arguments)]
pub fn dropout_residual_forward(
    out: &mut [f32],
    mask: &mut Vec<f32>,
    inp: &[f32],
    residual: &[f32],
    p: f32,
    mode: Mode,
    rng: &mut impl Rng,
    par: Par,
) -> Result<()> {
    let op = "dropout_residual_forward";
    same_len(op, ["inp", "out"], inp.len(), out.len())?;
    same_len(op, ["inp", "residual"], inp.len(), residual.len())?;
    draw_mask(op, mask, inp.len(), p, mode, rng)?;
    chunks_mut(par, out, CHUNK, |i, oc| {
        let s = i * CHUNK;
        for (((o, &x), &m), &r) in oc
            .iter_mut()
            .zip(&inp[s..])
            .zip(&mask[s..])
            .zip(&residual[s..])
        {
            *o = x * m + r;
        }
    });
    Ok(())
}

/// Words drawn from the generator at a time: one bulk `fill` costs far less than a call per
/// element, and hands out the same words in the same order.
const MASK_WORDS: usize = 4096;

/// Fills `mask` with `n` dropout factors: all 1 in evaluation mode or for `p = 0`, else for
/// each element in order `0` if `random::<f32>() < p` and `1/(1 − p)` otherwise, where the
/// uniform number is rand's `(next_u32() >> 8)·2⁻²⁴`, computed from words drawn in bulk.
fn draw_mask(
    op: &'static str,
    mask: &mut Vec<f32>,
    n: usize,
    p: f32,
    mode: Mode,
    rng: &mut impl Rng,
) -> Result<()> {
    if !(0.0..1.0).contains(&p) {
        return Err(NnError::InvalidParameter {
            op,
            name: "p",
            message: format!("dropout probability must be in [0, 1), got {p}"),
        });
    }
    mask.clear();
    if mode == Mode::Eval || p == 0.0 {
        mask.resize(n, 1.0);
        return Ok(());
    }
    let keep = 1.0 / (1.0 - p);
    let scale = 1.0 / (1u32 << 24) as f32;
    let mut words = [0u32; MASK_WORDS];
    let mut left = n;
    while left > 0 {
        let w = &mut words[..left.min(MASK_WORDS)];
        rng.fill(&mut *w);
        mask.extend(w.iter().map(|&x| {
            if scale * ((x >> 8) as f32) < p {
                0.0
            } else {
                keep
            }
        }));
        left -= w.len();
    }
    Ok(())
}

/// Applies a given mask: `out = inp ∘ mask` (the forward pass with a fixed mask).
pub fn apply_mask(out: &mut [f32], inp: &[f32], mask: &[f32]) -> Result<()> {
    same_len("apply_mask", ["inp", "out"], inp.len(), out.len())?;
    same_len("apply_mask", ["inp", "mask"], inp.len(), mask.len())?;
    for ((o, &x), &m) in out.iter_mut().zip(inp).zip(mask) {
        *o = x * m;
    }
    Ok(())
}

/// `dinp += dout ∘ mask`.
pub fn dropout_backward(dinp: &mut [f32], dout: &[f32], mask: &[f32], par: Par) -> Result<()> {
    same_len("dropout_backward", ["mask", "dout"], mask.len(), dout.len())?;
    same_len("dropout_backward", ["mask", "dinp"], mask.len(), dinp.len())?;
    chunks_mut(par, dinp, CHUNK, |i, dc| {
        let s = i * CHUNK;
        for ((d, &g), &m) in dc.iter_mut().zip(&dout[s..]).zip(&mask[s..]) {
            *d += g * m;
        }
    });
    Ok(())
}
