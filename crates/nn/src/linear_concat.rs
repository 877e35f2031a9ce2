//! A point-wise linear layer applied to `global[b] ⊕ local[b, n]` (the decoder's latent vector
//! concatenated with each point's seed) without building the concatenation.
//!
//! With the weight split by columns as `[W_g | W_l]`, the layer is
//! `out[b, n] = W_g·global[b] + W_l·local[b, n] + bias`: the `W_g` product is computed once per
//! cloud instead of once per point, which for a 1024-wide latent and a 2-D seed removes almost
//! all of the first decoder layer's work. Parameters are those of a [`crate::Linear`] with
//! `c_in = cg + cl` (same names, same layout), so checkpoints do not care which is used.

use crate::combine::sum_points;
use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::gemm::{Op, Strided, gemm_strided};
use crate::init::Init;
use crate::linear::{Linear, add_column_sums};
use crate::par::{chunks_mut, rows_per_chunk};
use crate::params::{Param, ParamStore, disjoint_mut};
use crate::simd::{self, RowSpan, broadcast_plus_local_rows};
use faer::Par;
use rayon::prelude::*;

/// Local widths up to this run the per-point half as row updates instead of a matrix product
/// of depth `cl` (the decoder's seeds are 2- or 3-D).
const NARROW_LOCAL: usize = 8;

/// Columns per task of [`point_sums_and_local_products`]: its accumulators stay in L1.
const COLUMN_BLOCK: usize = 128;

/// Sizes of the per-point half of a broadcast-concat layer: `batch` clouds of `points` rows,
/// `cl` local channels, `c_out` outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PointShape {
    /// Clouds.
    pub batch: usize,
    /// Rows per cloud.
    pub points: usize,
    /// Local (per-point) input channels.
    pub cl: usize,
    /// Output channels.
    pub c_out: usize,
}

impl PointShape {
    fn check(&self, op: &'static str, bufs: &[(&'static str, usize, usize)]) -> Result<()> {
        check_nonzero(op, "c_out", self.c_out)?;
        check_lengths(op, bufs, self)
    }
}

/// Each `(name, got, want)` buffer length, the error naming the buffer and `shape`.
fn check_lengths(
    op: &'static str,
    bufs: &[(&'static str, usize, usize)],
    shape: &impl std::fmt::Debug,
) -> Result<()> {
    for &(name, got, want) in bufs {
        check_len(op, name, got, want, || format!("{shape:?}"))?;
    }
    Ok(())
}

/// `out[r] = act(g[b] + Σ_j local[r, j]·wl_t[j])` for every row `r` of cloud `b`, `act` a ReLU
/// when `relu` and the identity otherwise: the per-point half of a broadcast-concat layer
/// whose per-cloud half `g [batch, c_out]` is already computed. `wl_t [cl, c_out]` holds the
/// local weight columns transposed, `local` is `[batch·points, cl]` and `out` `[batch·points,
/// c_out]`. Rows run in parallel chunks; every value is computed the same way whatever the
/// thread count.
pub fn broadcast_plus_local(
    out: &mut [f32],
    g: &[f32],
    local: &[f32],
    wl_t: &[f32],
    s: PointShape,
    relu: bool,
    par: Par,
) -> Result<()> {
    let rows = s.batch * s.points;
    let op = "broadcast_plus_local";
    s.check(op, &[("out", out.len(), rows * s.c_out)])?;
    broadcast_plus_local_from(out, g, local, wl_t, (s, 0), relu, par)
}

/// [`broadcast_plus_local`] for the rows `first_row ..` of the batch that `out` (and `local`,
/// the same rows' local inputs) cover: a piece of a larger pass, e.g. one chunk of an
/// evaluation-mode surface.
pub fn broadcast_plus_local_from(
    out: &mut [f32],
    g: &[f32],
    local: &[f32],
    wl_t: &[f32],
    (s, first_row): (PointShape, usize),
    relu: bool,
    par: Par,
) -> Result<()> {
    let PointShape {
        batch,
        points,
        cl,
        c_out,
    } = s;
    let op = "broadcast_plus_local";
    check_nonzero(op, "c_out", c_out)?;
    let nr = out.len() / c_out;
    let rows = batch * points;
    if first_row + nr > rows {
        return Err(NnError::InvalidParameter {
            op,
            name: "first_row",
            message: format!(
                "rows {first_row}..{} lie outside the batch's {rows}",
                first_row + nr
            ),
        });
    }
    s.check(
        op,
        &[
            ("out", out.len(), nr * c_out),
            ("g", g.len(), batch * c_out),
            ("local", local.len(), nr * cl),
            ("wl_t", wl_t.len(), cl * c_out),
        ],
    )?;
    let per_chunk = rows_per_chunk(c_out);
    chunks_mut(par, out, per_chunk * c_out, |i, chunk| {
        let (row0, nr) = (i * per_chunk, chunk.len() / c_out);
        let l = &local[row0 * cl..(row0 + nr) * cl];
        let span = RowSpan {
            row0: first_row + row0,
            points,
            c_out,
            cl,
        };
        broadcast_plus_local_rows(chunk, g, l, wl_t, span, relu);
    });
    Ok(())
}

/// Writes each cloud's column sums of `dout [batch·points, c_out]` into `sums [batch, c_out]`
/// and `Σ_r dout[r, c]·local[r, j]` into `products [cl, c_out]`, counting only entries whose
/// `mask` (a ReLU's output, same shape as `dout`) is positive when one is given: what the
/// backward pass of [`broadcast_plus_local`] (and of a ReLU after it) needs, in one pass over
/// `dout` split by column blocks. Each column is summed in row order by one task, so the
/// result does not depend on the thread count.
#[allow(clippy::too_many_arguments)]
pub fn point_sums_and_local_products(
    sums: &mut [f32],
    products: &mut [f32],
    dout: &[f32],
    mask: Option<&[f32]>,
    local: &[f32],
    s: PointShape,
    par: Par,
) -> Result<()> {
    let PointShape {
        batch,
        points,
        cl,
        c_out,
    } = s;
    let rows = batch * points;
    s.check(
        "point_sums_and_local_products",
        &[
            ("sums", sums.len(), batch * c_out),
            ("products", products.len(), cl * c_out),
            ("dout", dout.len(), rows * c_out),
            (
                "mask",
                mask.map_or(rows * c_out, <[f32]>::len),
                rows * c_out,
            ),
            ("local", local.len(), rows * cl),
        ],
    )?;
    let mask = mask.unwrap_or(&[]);
    let width = |k: usize| COLUMN_BLOCK.min(c_out - k * COLUMN_BLOCK);
    let task = |k: usize| {
        let (w, c0) = (width(k), k * COLUMN_BLOCK);
        let (mut sm, mut pr) = (vec![0.0f32; batch * w], vec![0.0f32; cl * w]);
        let span = RowSpan {
            row0: 0,
            points,
            c_out,
            cl,
        };
        simd::point_sums_and_local_products(&mut sm, &mut pr, dout, mask, local, (c0, w), span);
        (sm, pr)
    };
    let blocks = c_out.div_ceil(COLUMN_BLOCK);
    let parts: Vec<(Vec<f32>, Vec<f32>)> = match par {
        Par::Seq => (0..blocks).map(task).collect(),
        Par::Rayon(_) => (0..blocks).into_par_iter().map(task).collect(),
    };
    for (k, (sm, pr)) in parts.into_iter().enumerate() {
        let (c0, w) = (k * COLUMN_BLOCK, width(k));
        for b in 0..batch {
            sums[b * c_out + c0..b * c_out + c0 + w].copy_from_slice(&sm[b * w..(b + 1) * w]);
        }
        for j in 0..cl {
            products[j * c_out + c0..j * c_out + c0 + w].copy_from_slice(&pr[j * w..(j + 1) * w]);
        }
    }
    Ok(())
}

/// The local columns `cg..cg + cl` of a `[c_out, cg + cl]` weight, transposed to `[cl, c_out]`
/// (optionally each output row scaled), for [`broadcast_plus_local`].
pub fn local_columns_transposed(
    weight: &[f32],
    cg: usize,
    cl: usize,
    row_scale: Option<&[f32]>,
) -> Vec<f32> {
    let c_in = cg + cl;
    let c_out = weight.len().checked_div(c_in).unwrap_or(0);
    let mut wl_t = vec![0.0f32; cl * c_out];
    for c in 0..c_out {
        let a = row_scale.map_or(1.0, |r| r[c]);
        for j in 0..cl {
            wl_t[j * c_out + c] = weight[c * c_in + cg + j] * a;
        }
    }
    wl_t
}

/// Sizes of a [`broadcast_concat_linear_forward`] call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConcatShape {
    /// Clouds.
    pub batch: usize,
    /// Points per cloud.
    pub points: usize,
    /// Channels of the per-cloud vector.
    pub cg: usize,
    /// Channels of the per-point features.
    pub cl: usize,
    /// Output channels.
    pub c_out: usize,
}

impl ConcatShape {
    fn check(&self, op: &'static str, bufs: &[(&'static str, usize, usize)]) -> Result<()> {
        check_nonzero(op, "c_out", self.c_out)?;
        check_nonzero(op, "cg + cl", self.cg + self.cl)?;
        check_lengths(op, bufs, self)
    }
}

/// `out [batch, points, c_out] = [global[b] ⊕ local[b, n]] · weightᵀ + bias` with
/// `global [batch, cg]`, `local [batch, points, cl]`, `weight [c_out, cg + cl]`.
pub fn broadcast_concat_linear_forward(
    out: &mut [f32],
    global: &[f32],
    local: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    s: ConcatShape,
    par: Par,
) -> Result<()> {
    let ConcatShape {
        batch,
        points,
        cg,
        cl,
        c_out,
    } = s;
    let (rows, c_in) = (batch * points, cg + cl);
    s.check(
        "broadcast_concat_linear_forward",
        &[
            ("out", out.len(), rows * c_out),
            ("global", global.len(), batch * cg),
            ("local", local.len(), rows * cl),
            ("weight", weight.len(), c_out * c_in),
            ("bias", bias.map_or(c_out, <[f32]>::len), c_out),
        ],
    )?;
    // Per-cloud part, bias included: g[b] = W_g·global[b] + bias.
    let mut g = vec![0.0f32; batch * c_out];
    if let Some(b) = bias {
        for row in g.chunks_exact_mut(c_out) {
            row.copy_from_slice(b);
        }
    }
    gemm_strided(
        Strided::new(&mut g, c_out),
        Strided::new(global, cg),
        Op::N,
        Strided::new(weight, c_in),
        Op::T,
        (batch, c_out, cg),
        1.0,
        true,
        par,
    )?;
    if points == 0 {
        return Ok(());
    }
    if cl <= NARROW_LOCAL {
        let wl_t = local_columns_transposed(weight, cg, cl, None);
        let ps = PointShape {
            batch,
            points,
            cl,
            c_out,
        };
        return broadcast_plus_local(out, &g, local, &wl_t, ps, false, par);
    }
    // Per-point part: out[b, n] = g[b] + W_l·local[b, n].
    for (r, orow) in out.chunks_exact_mut(c_out).enumerate() {
        let b = r / points;
        orow.copy_from_slice(&g[b * c_out..(b + 1) * c_out]);
    }
    gemm_strided(
        Strided::new(out, c_out),
        Strided::new(local, cl),
        Op::N,
        Strided::new(&weight[cg..], c_in),
        Op::T,
        (rows, c_out, cl),
        1.0,
        true,
        par,
    )
}

/// Backward of [`broadcast_concat_linear_forward`]: adds into `dweight`, `dbias`, and (when
/// given) `dglobal [batch, cg]` and `dlocal [batch, points, cl]`.
#[allow(clippy::too_many_arguments)]
pub fn broadcast_concat_linear_backward(
    dglobal: Option<&mut [f32]>,
    dlocal: Option<&mut [f32]>,
    dweight: &mut [f32],
    dbias: Option<&mut [f32]>,
    dout: &[f32],
    global: &[f32],
    local: &[f32],
    weight: &[f32],
    s: ConcatShape,
    par: Par,
) -> Result<()> {
    let ConcatShape {
        batch,
        points,
        cg,
        cl,
        c_out,
    } = s;
    let (rows, c_in) = (batch * points, cg + cl);
    s.check(
        "broadcast_concat_linear_backward",
        &[
            ("dout", dout.len(), rows * c_out),
            ("global", global.len(), batch * cg),
            ("local", local.len(), rows * cl),
            ("weight", weight.len(), c_out * c_in),
            ("dweight", dweight.len(), c_out * c_in),
            ("dbias", dbias.as_ref().map_or(c_out, |d| d.len()), c_out),
            (
                "dglobal",
                dglobal.as_ref().map_or(batch * cg, |d| d.len()),
                batch * cg,
            ),
            (
                "dlocal",
                dlocal.as_ref().map_or(rows * cl, |d| d.len()),
                rows * cl,
            ),
        ],
    )?;
    // Σ over each cloud's points of dout: the gradient reaching the per-cloud part.
    let mut sum = vec![0.0f32; batch * c_out];
    let narrow = cl <= NARROW_LOCAL;
    if narrow {
        let ps = PointShape {
            batch,
            points,
            cl,
            c_out,
        };
        let mut products = vec![0.0f32; cl * c_out];
        point_sums_and_local_products(&mut sum, &mut products, dout, None, local, ps, par)?;
        for j in 0..cl {
            for (c, &v) in products[j * c_out..(j + 1) * c_out].iter().enumerate() {
                dweight[c * c_in + cg + j] += v;
            }
        }
    } else {
        sum_points(&mut sum, dout, batch, points, c_out);
    }
    if let Some(db) = dbias {
        add_column_sums(db, &sum, batch, c_out, par);
    }
    // dW_g += sumᵀ · global
    gemm_strided(
        Strided::new(&mut *dweight, c_in),
        Strided::new(&sum, c_out),
        Op::T,
        Strided::new(global, cg),
        Op::N,
        (c_out, cg, batch),
        1.0,
        true,
        par,
    )?;
    // dW_l += doutᵀ · local
    if !narrow {
        gemm_strided(
            Strided::new(&mut dweight[cg..], c_in),
            Strided::new(dout, c_out),
            Op::T,
            Strided::new(local, cl),
            Op::N,
            (c_out, cl, rows),
            1.0,
            true,
            par,
        )?;
    }
    if let Some(dg) = dglobal {
        gemm_strided(
            Strided::new(dg, cg),
            Strided::new(&sum, c_out),
            Op::N,
            Strided::new(weight, c_in),
            Op::N,
            (batch, cg, c_out),
            1.0,
            true,
            par,
        )?;
    }
    if let Some(dl) = dlocal {
        gemm_strided(
            Strided::new(dl, cl),
            Strided::new(dout, c_out),
            Op::N,
            Strided::new(&weight[cg..], c_in),
            Op::N,
            (rows, cl, c_out),
            1.0,
            true,
            par,
        )?;
    }
    Ok(())
}

/// A [`Linear`] over `global ⊕ local` evaluated without the concatenation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BroadcastConcatLinear {
    /// Weight `[c_out, cg + cl]`.
    pub weight: Param,
    /// Bias `[c_out]`, if any.
    pub bias: Option<Param>,
    /// Per-cloud channels.
    pub cg: usize,
    /// Per-point channels.
    pub cl: usize,
    /// Output channels.
    pub c_out: usize,
}

impl BroadcastConcatLinear {
    /// Registers the layer as [`Linear::new`] would a `(cg + cl) → c_out` layer.
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        cg: usize,
        cl: usize,
        c_out: usize,
        bias: bool,
    ) -> Result<Self> {
        Ok(Self::from_linear(
            Linear::new(store, name, cg + cl, c_out, bias)?,
            cg,
        ))
    }

    /// Registers the layer with the given initialisers.
    pub fn with_init(
        store: &mut ParamStore,
        name: &str,
        (cg, cl, c_out): (usize, usize, usize),
        weight_init: Init,
        bias_init: Option<Init>,
    ) -> Result<Self> {
        let l = Linear::with_init(store, name, cg + cl, c_out, weight_init, bias_init)?;
        Ok(Self::from_linear(l, cg))
    }

    /// Views an existing `Linear` as acting on `[cg channels] ⊕ [c_in − cg channels]`.
    pub fn from_linear(l: Linear, cg: usize) -> Self {
        BroadcastConcatLinear {
            weight: l.weight,
            bias: l.bias,
            cg: cg.min(l.c_in),
            cl: l.c_in - cg.min(l.c_in),
            c_out: l.c_out,
        }
    }

    fn shape(&self, batch: usize, points: usize) -> ConcatShape {
        ConcatShape {
            batch,
            points,
            cg: self.cg,
            cl: self.cl,
            c_out: self.c_out,
        }
    }

    /// Forward: `global [batch, cg]`, `local [batch, points, cl]` → `out [batch, points, c_out]`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        store: &ParamStore,
        global: &[f32],
        local: &[f32],
        out: &mut [f32],
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<()> {
        let w = store.value(self.weight)?;
        let b = self.bias.map(|b| store.value(b)).transpose()?;
        let s = self.shape(batch, points);
        broadcast_concat_linear_forward(out, global, local, w, b, s, par)
    }

    /// Backward: adds parameter gradients into the store and input gradients where given.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        store: &mut ParamStore,
        global: &[f32],
        local: &[f32],
        dout: &[f32],
        dglobal: Option<&mut [f32]>,
        dlocal: Option<&mut [f32]>,
        batch: usize,
        points: usize,
        par: Par,
    ) -> Result<()> {
        let s = self.shape(batch, points);
        let (values, grads) = store.values_and_grads_mut();
        let w = self.weight.of(values)?;
        match self.bias {
            Some(b) => {
                let [dw, db] = disjoint_mut(grads, [self.weight, b])?;
                broadcast_concat_linear_backward(
                    dglobal,
                    dlocal,
                    dw,
                    Some(db),
                    dout,
                    global,
                    local,
                    w,
                    s,
                    par,
                )
            }
            None => {
                let dw = self.weight.of_mut(grads)?;
                broadcast_concat_linear_backward(
                    dglobal, dlocal, dw, None, dout, global, local, w, s, par,
                )
            }
        }
    }
}
