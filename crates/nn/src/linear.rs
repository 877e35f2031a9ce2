//! Point-wise linear layers: PyTorch's `Linear`, and `Conv1d` with kernel size 1, applied to
//! every row of a `[rows, c_in]` buffer (`rows = batch·points` for point clouds) as one matrix
//! product with the weight `[c_out, c_in]`.

use crate::error::{Result, check_len, check_nonzero};
use crate::gemm::{Op, gemm};
use crate::init::Init;
use crate::par::{chunks_mut, column_reduce, rows_per_chunk};
use crate::params::{Param, ParamStore, disjoint_mut};
use faer::Par;

fn check_linear(
    op: &'static str,
    rows: usize,
    c_in: usize,
    c_out: usize,
    inp: usize,
    weight: usize,
    out: usize,
) -> Result<()> {
    check_nonzero(op, "c_in", c_in)?;
    check_nonzero(op, "c_out", c_out)?;
    let shape = || format!("[rows={rows}, c_in={c_in}, c_out={c_out}]");
    check_len(op, "inp", inp, rows * c_in, shape)?;
    check_len(op, "weight", weight, c_out * c_in, shape)?;
    check_len(op, "out", out, rows * c_out, shape)
}

/// `out[r, :] = weight · inp[r, :] + bias` for every row: `out = inp · weightᵀ + bias`.
///
/// Shapes: `inp [rows, c_in]`, `weight [c_out, c_in]`, `bias [c_out]`, `out [rows, c_out]`.
#[allow(clippy::too_many_arguments)]
pub fn linear_forward(
    out: &mut [f32],
    inp: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    rows: usize,
    c_in: usize,
    c_out: usize,
    par: Par,
) -> Result<()> {
    let op = "linear_forward";
    check_linear(op, rows, c_in, c_out, inp.len(), weight.len(), out.len())?;
    if let Some(b) = bias {
        check_len(op, "bias", b.len(), c_out, || format!("[c_out={c_out}]"))?;
    }
    if let Some(b) = bias {
        // In parallel chunks: serial, this fill was a few ms a training step at the paper's
        // sizes (every point-wise layer's output, written once more before its product).
        let per_chunk = rows_per_chunk(c_out) * c_out;
        chunks_mut(par, out, per_chunk, |_, chunk| {
            for row in chunk.chunks_exact_mut(c_out) {
                row.copy_from_slice(b);
            }
        });
    }
    gemm(
        out,
        inp,
        Op::N,
        weight,
        Op::T,
        (rows, c_out, c_in),
        1.0,
        bias.is_some(),
        par,
    )
}

/// Backward of [`linear_forward`]: adds `doutᵀ · inp` into `dweight`, the column sums of
/// `dout` into `dbias`, and `dout · weight` into `dinp` (skipped when `None`, e.g. for the
/// first layer whose input is data).
#[allow(clippy::too_many_arguments)]
pub fn linear_backward(
    dinp: Option<&mut [f32]>,
    dweight: &mut [f32],
    dbias: Option<&mut [f32]>,
    dout: &[f32],
    inp: &[f32],
    weight: &[f32],
    rows: usize,
    c_in: usize,
    c_out: usize,
    par: Par,
) -> Result<()> {
    let op = "linear_backward";
    check_linear(op, rows, c_in, c_out, inp.len(), weight.len(), dout.len())?;
    let shape = || format!("[rows={rows}, c_in={c_in}, c_out={c_out}]");
    check_len(op, "dweight", dweight.len(), c_out * c_in, shape)?;
    if let Some(d) = &dinp {
        check_len(op, "dinp", d.len(), rows * c_in, shape)?;
    }
    if let Some(d) = &dbias {
        check_len(op, "dbias", d.len(), c_out, shape)?;
    }
    gemm(
        dweight,
        dout,
        Op::T,
        inp,
        Op::N,
        (c_out, c_in, rows),
        1.0,
        true,
        par,
    )?;
    if let Some(db) = dbias {
        add_column_sums(db, dout, rows, c_out, par);
    }
    if let Some(di) = dinp {
        gemm(
            di,
            dout,
            Op::N,
            weight,
            Op::N,
            (rows, c_in, c_out),
            1.0,
            true,
            par,
        )?;
    }
    Ok(())
}

/// `acc[c] += Σ_r m[r, c]` over a row-major `[rows, cols]` matrix, deterministically.
pub(crate) fn add_column_sums(acc: &mut [f32], m: &[f32], rows: usize, cols: usize, par: Par) {
    let mut sums = vec![0.0f64; cols];
    column_reduce(par, rows, cols, &mut sums, |r, a| {
        for (x, &v) in a.iter_mut().zip(&m[r * cols..(r + 1) * cols]) {
            *x += v;
        }
    });
    for (a, s) in acc.iter_mut().zip(sums) {
        *a = (*a as f64 + s) as f32;
    }
}

/// A point-wise linear layer with parameters `{name}.weight [c_out, c_in]` and optionally
/// `{name}.bias [c_out]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    /// Weight `[c_out, c_in]`.
    pub weight: Param,
    /// Bias `[c_out]`, if any.
    pub bias: Option<Param>,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
}

impl Linear {
    /// Registers a layer with PyTorch's default initialisation: weight and bias uniform on
    /// `±1/√c_in`.
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        c_in: usize,
        c_out: usize,
        bias: bool,
    ) -> Result<Self> {
        let b = 1.0 / (c_in.max(1) as f32).sqrt();
        let bias_init = bias.then_some(Init::Uniform { low: -b, high: b });
        Self::with_init(store, name, c_in, c_out, Init::TorchDefault, bias_init)
    }

    /// Registers a layer with the given initialisers (no bias when `bias_init` is `None`).
    pub fn with_init(
        store: &mut ParamStore,
        name: &str,
        c_in: usize,
        c_out: usize,
        weight_init: Init,
        bias_init: Option<Init>,
    ) -> Result<Self> {
        check_nonzero("Linear::new", "c_in", c_in)?;
        check_nonzero("Linear::new", "c_out", c_out)?;
        let weight = store.add_param(&format!("{name}.weight"), &[c_out, c_in], weight_init)?;
        let bias = match bias_init {
            Some(init) => Some(store.add_param(&format!("{name}.bias"), &[c_out], init)?),
            None => None,
        };
        Ok(Linear {
            weight,
            bias,
            c_in,
            c_out,
        })
    }

    /// Forward over `inp [rows, c_in]` into `out [rows, c_out]`.
    pub fn forward(
        &self,
        store: &ParamStore,
        inp: &[f32],
        out: &mut [f32],
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let w = store.value(self.weight)?;
        let b = self.bias.map(|b| store.value(b)).transpose()?;
        linear_forward(out, inp, w, b, rows, self.c_in, self.c_out, par)
    }

    /// Backward: adds parameter gradients into the store and, if given, `dinp`.
    pub fn backward(
        &self,
        store: &mut ParamStore,
        inp: &[f32],
        dout: &[f32],
        dinp: Option<&mut [f32]>,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let (values, grads) = store.values_and_grads_mut();
        let w = self.weight.of(values)?;
        match self.bias {
            Some(b) => {
                let [dw, db] = disjoint_mut(grads, [self.weight, b])?;
                linear_backward(
                    dinp,
                    dw,
                    Some(db),
                    dout,
                    inp,
                    w,
                    rows,
                    self.c_in,
                    self.c_out,
                    par,
                )
            }
            None => {
                let dw = self.weight.of_mut(grads)?;
                linear_backward(
                    dinp, dw, None, dout, inp, w, rows, self.c_in, self.c_out, par,
                )
            }
        }
    }
}
