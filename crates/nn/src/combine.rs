//! Layers that combine buffers: channel concatenation, residual addition, broadcasting a
//! per-cloud vector to all of a cloud's points (the decoder's latent ⊕ per-point seed), and
//! max-pooling over points.

use crate::error::{Result, check_len, check_nonzero};
use crate::par::rows_per_chunk;
use faer::Par;

/// `out[r] = a[r] ⊕ b[r]`: `a [rows, ca]`, `b [rows, cb]` → `out [rows, ca + cb]`.
pub fn concat_forward(
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    rows: usize,
    ca: usize,
    cb: usize,
) -> Result<()> {
    let op = "concat_forward";
    let shape = || format!("[rows={rows}, ca={ca}, cb={cb}]");
    check_len(op, "a", a.len(), rows * ca, shape)?;
    check_len(op, "b", b.len(), rows * cb, shape)?;
    check_len(op, "out", out.len(), rows * (ca + cb), shape)?;
    let c = ca + cb;
    if c == 0 {
        return Ok(());
    }
    for (r, orow) in out.chunks_exact_mut(c).enumerate() {
        orow[..ca].copy_from_slice(&a[r * ca..(r + 1) * ca]);
        orow[ca..].copy_from_slice(&b[r * cb..(r + 1) * cb]);
    }
    Ok(())
}

/// Backward of [`concat_forward`]: splits `dout` and adds the halves into `da` and `db`
/// (either may be `None` when that input needs no gradient).
pub fn concat_backward(
    da: Option<&mut [f32]>,
    db: Option<&mut [f32]>,
    dout: &[f32],
    rows: usize,
    ca: usize,
    cb: usize,
) -> Result<()> {
    let op = "concat_backward";
    let shape = || format!("[rows={rows}, ca={ca}, cb={cb}]");
    let c = ca + cb;
    check_len(op, "dout", dout.len(), rows * c, shape)?;
    if let Some(da) = da {
        check_len(op, "da", da.len(), rows * ca, shape)?;
        for (r, d) in da.chunks_exact_mut(ca.max(1)).enumerate() {
            add_into(d, &dout[r * c..r * c + ca]);
        }
    }
    if let Some(db) = db {
        check_len(op, "db", db.len(), rows * cb, shape)?;
        for (r, d) in db.chunks_exact_mut(cb.max(1)).enumerate() {
            add_into(d, &dout[r * c + ca..(r + 1) * c]);
        }
    }
    Ok(())
}

fn add_into(acc: &mut [f32], x: &[f32]) {
    for (a, &v) in acc.iter_mut().zip(x) {
        *a += v;
    }
}

/// Residual connection: `out = a + b` (same shape). Its backward is adding `dout` into both
/// inputs' gradients; [`add_backward`] does that for one of them.
pub fn add_forward(out: &mut [f32], a: &[f32], b: &[f32]) -> Result<()> {
    check_len("add_forward", "b", b.len(), a.len(), || {
        format!("[{}]", a.len())
    })?;
    check_len("add_forward", "out", out.len(), a.len(), || {
        format!("[{}]", a.len())
    })?;
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = x + y;
    }
    Ok(())
}

/// `dx += dout`, the gradient of either input of [`add_forward`] (or of any identity branch).
pub fn add_backward(dx: &mut [f32], dout: &[f32]) -> Result<()> {
    check_len("add_backward", "dx", dx.len(), dout.len(), || {
        format!("[{}]", dout.len())
    })?;
    add_into(dx, dout);
    Ok(())
}

/// Copies each cloud's vector to all its points: `v [batch, c]` → `out [batch, points, c]`.
pub fn broadcast_points_forward(
    out: &mut [f32],
    v: &[f32],
    batch: usize,
    points: usize,
    c: usize,
) -> Result<()> {
    let op = "broadcast_points_forward";
    let shape = || format!("[batch={batch}, points={points}, c={c}]");
    check_len(op, "v", v.len(), batch * c, shape)?;
    check_len(op, "out", out.len(), batch * points * c, shape)?;
    if c == 0 {
        return Ok(());
    }
    for (r, orow) in out.chunks_exact_mut(c).enumerate() {
        let b = r / points;
        orow.copy_from_slice(&v[b * c..(b + 1) * c]);
    }
    Ok(())
}

/// Backward of [`broadcast_points_forward`]: `dv[b] += Σ_n dout[b, n]`.
pub fn broadcast_points_backward(
    dv: &mut [f32],
    dout: &[f32],
    batch: usize,
    points: usize,
    c: usize,
) -> Result<()> {
    let op = "broadcast_points_backward";
    let shape = || format!("[batch={batch}, points={points}, c={c}]");
    check_len(op, "dv", dv.len(), batch * c, shape)?;
    check_len(op, "dout", dout.len(), batch * points * c, shape)?;
    sum_points(dv, dout, batch, points, c);
    Ok(())
}

/// `acc[b] += Σ_n x[b, n]` in f64, per channel.
pub(crate) fn sum_points(acc: &mut [f32], x: &[f32], batch: usize, points: usize, c: usize) {
    let mut s = vec![0.0f64; c];
    for b in 0..batch {
        s.fill(0.0);
        for n in 0..points {
            let row = &x[(b * points + n) * c..(b * points + n + 1) * c];
            for (a, &v) in s.iter_mut().zip(row) {
                *a += v as f64;
            }
        }
        for (a, &v) in acc[b * c..(b + 1) * c].iter_mut().zip(&s) {
            *a = (*a as f64 + v) as f32;
        }
    }
}

/// Per-channel extremes of a set of rows and the (point) indices where they occur, as a fused
/// max-pool keeps them; see [`fold_extremes`].
#[derive(Debug)]
pub struct ChannelExtremes<'a> {
    /// Running maxima, start at `-∞`.
    pub max: &'a mut [f32],
    /// Index of each maximum.
    pub argmax: &'a mut [u32],
    /// Running minima, start at `+∞`.
    pub min: &'a mut [f32],
    /// Index of each minimum.
    pub argmin: &'a mut [u32],
}

/// Adds `bias` to every `c`-wide row of `z` in place (`c = bias.len()`), then folds the rows,
/// numbered from `first_index`, into `ext` (strict comparisons: the first row wins a tie and a
/// NaN never wins), and with `dev = Some((mean, sq))` adds `Σ (z − mean)²` per channel into
/// `sq`, summed in f32: keep the blocks short (a few hundred rows) and combine them in f64.
/// Vectorised for AVX-512 and AVX2 where present.
pub fn fold_extremes(
    z: &mut [f32],
    bias: &[f32],
    first_index: u32,
    ext: &mut ChannelExtremes<'_>,
    dev: Option<(&[f32], &mut [f32])>,
) -> Result<()> {
    let op = "fold_extremes";
    let c = bias.len();
    check_nonzero(op, "channels", c)?;
    let rows = z.len() / c;
    let shape = || format!("[rows={rows}, channels={c}]");
    check_len(op, "z", z.len(), rows * c, shape)?;
    for (name, len) in [
        ("max", ext.max.len()),
        ("argmax", ext.argmax.len()),
        ("min", ext.min.len()),
        ("argmin", ext.argmin.len()),
    ] {
        check_len(op, name, len, c, shape)?;
    }
    let (mean, sq) = match dev {
        Some((m, s)) => {
            check_len(op, "mean", m.len(), c, shape)?;
            check_len(op, "sq", s.len(), c, shape)?;
            (m, s)
        }
        None => (&[][..], &mut [][..]),
    };
    crate::simd::fold_extremes_rows(z, bias, first_index, ext, mean, sq);
    Ok(())
}

/// The decoder's input: each point's features are its cloud's vector followed by the point's
/// own features, `global [batch, cg]` ⊕ `local [batch, points, cl]` → `out [batch, points,
/// cg + cl]`.
#[allow(clippy::too_many_arguments)]
pub fn broadcast_concat_forward(
    out: &mut [f32],
    global: &[f32],
    local: &[f32],
    batch: usize,
    points: usize,
    cg: usize,
    cl: usize,
) -> Result<()> {
    let op = "broadcast_concat_forward";
    let shape = || format!("[batch={batch}, points={points}, cg={cg}, cl={cl}]");
    check_len(op, "global", global.len(), batch * cg, shape)?;
    check_len(op, "local", local.len(), batch * points * cl, shape)?;
    check_len(op, "out", out.len(), batch * points * (cg + cl), shape)?;
    let c = cg + cl;
    if c == 0 {
        return Ok(());
    }
    for (r, orow) in out.chunks_exact_mut(c).enumerate() {
        let b = r / points;
        orow[..cg].copy_from_slice(&global[b * cg..(b + 1) * cg]);
        orow[cg..].copy_from_slice(&local[r * cl..(r + 1) * cl]);
    }
    Ok(())
}

/// Backward of [`broadcast_concat_forward`]: `dglobal[b] += Σ_n dout[b, n, :cg]`,
/// `dlocal += dout[.., cg..]` (either may be `None`).
#[allow(clippy::too_many_arguments)]
pub fn broadcast_concat_backward(
    dglobal: Option<&mut [f32]>,
    dlocal: Option<&mut [f32]>,
    dout: &[f32],
    batch: usize,
    points: usize,
    cg: usize,
    cl: usize,
) -> Result<()> {
    let op = "broadcast_concat_backward";
    let shape = || format!("[batch={batch}, points={points}, cg={cg}, cl={cl}]");
    let c = cg + cl;
    check_len(op, "dout", dout.len(), batch * points * c, shape)?;
    if let Some(dg) = dglobal {
        check_len(op, "dglobal", dg.len(), batch * cg, shape)?;
        let mut s = vec![0.0f64; cg];
        for b in 0..batch {
            s.fill(0.0);
            for n in 0..points {
                let r = b * points + n;
                for (a, &v) in s.iter_mut().zip(&dout[r * c..r * c + cg]) {
                    *a += v as f64;
                }
            }
            for (a, &v) in dg[b * cg..(b + 1) * cg].iter_mut().zip(&s) {
                *a = (*a as f64 + v) as f32;
            }
        }
    }
    if let Some(dl) = dlocal {
        check_len(op, "dlocal", dl.len(), batch * points * cl, shape)?;
        for (r, d) in dl.chunks_exact_mut(cl.max(1)).enumerate() {
            add_into(d, &dout[r * c + cg..(r + 1) * c]);
        }
    }
    Ok(())
}

/// Max over the points of each cloud: `inp [batch, points, c]` → `out [batch, c]`, recording
/// in `argmax [batch, c]` the winning point (the first one on ties; a NaN wins, so NaNs
/// propagate as in `torch.max`).
pub fn max_pool_points_forward(
    out: &mut [f32],
    argmax: &mut Vec<u32>,
    inp: &[f32],
    batch: usize,
    points: usize,
    c: usize,
    par: Par,
) -> Result<()> {
    let op = "max_pool_points_forward";
    check_nonzero(op, "points", points)?;
    let shape = || format!("[batch={batch}, points={points}, c={c}]");
    check_len(op, "inp", inp.len(), batch * points * c, shape)?;
    check_len(op, "out", out.len(), batch * c, shape)?;
    if u32::try_from(points).is_err() {
        return Err(crate::NnError::InvalidParameter {
            op,
            name: "points",
            message: format!("at most {} points per cloud, got {points}", u32::MAX),
        });
    }
    argmax.clear();
    argmax.resize(batch * c, 0);
    if c == 0 {
        return Ok(());
    }
    let run = |b: usize, best: &mut [f32], idx: &mut [u32]| {
        let cloud = &inp[b * points * c..(b + 1) * points * c];
        best.copy_from_slice(&cloud[..c]);
        idx.fill(0);
        for (n, row) in cloud.chunks_exact(c).enumerate().skip(1) {
            for ((bv, iv), &v) in best.iter_mut().zip(idx.iter_mut()).zip(row) {
                if v > *bv || (v.is_nan() && !bv.is_nan()) {
                    *bv = v;
                    *iv = n as u32;
                }
            }
        }
    };
    let rpc = rows_per_chunk(points * c).max(1);
    crate::par::chunks2_mut(par, out, rpc * c, argmax, rpc * c, |chunk, oc, ic| {
        for (k, (best, idx)) in oc
            .chunks_exact_mut(c)
            .zip(ic.chunks_exact_mut(c))
            .enumerate()
        {
            run(chunk * rpc + k, best, idx);
        }
    });
    Ok(())
}

/// Backward of [`max_pool_points_forward`]: `dinp[b, argmax[b, ch], ch] += dout[b, ch]`.
pub fn max_pool_points_backward(
    dinp: &mut [f32],
    dout: &[f32],
    argmax: &[u32],
    batch: usize,
    points: usize,
    c: usize,
) -> Result<()> {
    let op = "max_pool_points_backward";
    let shape = || format!("[batch={batch}, points={points}, c={c}]");
    check_len(op, "dinp", dinp.len(), batch * points * c, shape)?;
    check_len(op, "dout", dout.len(), batch * c, shape)?;
    check_len(op, "argmax", argmax.len(), batch * c, shape)?;
    // Validate before writing, so a bad index leaves `dinp` untouched.
    if let Some(pos) = argmax.iter().position(|&n| n as usize >= points) {
        return Err(crate::NnError::InvalidParameter {
            op,
            name: "argmax",
            message: format!(
                "index {} at [{}, {}] is not below points = {points}",
                argmax[pos],
                pos / c.max(1),
                pos % c.max(1)
            ),
        });
    }
    for (i, (&n, &g)) in argmax.iter().zip(dout).enumerate() {
        let (b, ch) = (i / c, i % c);
        dinp[(b * points + n as usize) * c + ch] += g;
    }
    Ok(())
}
