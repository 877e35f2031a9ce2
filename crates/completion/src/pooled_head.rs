//! An encoder's last layer, `Linear → BatchNorm1d → ReLU → max over each cloud's points`, in
//! training form without its `[batch·points, latent]` activations.
//!
//! Why: at the paper's sizes one such activation is 64 MiB at batch 8. The unfused stack keeps
//! four (linear output, ReLU output, pooled gradient, its scratch), passes over them a dozen
//! times a step and runs two `rows × latent × c_in` products in its backward pass. But the max
//! reads one point per (cloud, channel), and training-mode batch norm's input gradient is,
//! apart from those points, an affine map of the layer's input. With `x̃ = x − x̄`, the centred
//! Gram matrix `C = Σ x̃ x̃ᵀ` (`c_in × c_in`), `α = γ·rstd` and the pooled gradient `g` (after
//! the ReLU's mask) at the chosen rows:
//!
//! - forward: `μ_c = w_c·x̄ + b_c`; the linear map runs in row chunks keeping only each
//!   cloud's per-channel maximum and minimum (and where they are) and `Σ (z − μ)²` (in f64, as
//!   the unfused batch norm sums it, for `var_c`): the ReLU of the affine batch norm peaks
//!   where `z` does when `α > 0` and where it is least when `α < 0`;
//! - backward: `dβ = Σ g`, `dγ = Σ g·x̂`, and the linear output's gradient is
//!   `dz_ic = α_c·g_ic + p_c + q_c·(w_c·x̃_i)` with `p = −α·dβ/N`, `q = −α·rstd·dγ/N`, so
//!   `dW = N·p⊗x̄ + diag(q)·W·C + Σ α·g·x_chosen`, `db = N·p + Σ α·g`, and
//!   `dx = 1⊗Wᵀp + x̃·Wᵀdiag(q)W + Σ α·g·w_c` at the chosen rows.
//!
//! The same function and gradients as the unfused layers, up to float rounding (a test
//! compares them), in `c_in × c_in` products instead of `rows × latent` ones. One difference
//! in ties: where two points' outputs round to the same value but their linear outputs differ,
//! the pooled gradient goes to the point with the larger linear output rather than the first.
//!
//! Parameters are the same [`Linear`] and [`BatchNorm1d`] the unfused stack registers, under the
//! same names, so checkpoints do not change.

use crate::error::{CompletionError, Result, check_shape};
use crate::frozen::FrozenLayer;
use crate::pointwise::{Activation, NormAct};
use nn::gemm::{Op, gemm};
use nn::{BatchNorm1d, Buffer, Linear, Mode, Par, ParamStore, disjoint_mut};
use rayon::prelude::*;

/// Rows per linear-map chunk in the forward pass (`ROW_CHUNK × latent` floats of scratch).
const ROW_CHUNK: usize = 128;

/// `Linear(c_in → latent) → BatchNorm1d → ReLU → max over points`, see the module docs.
#[derive(Clone, Debug)]
pub(crate) struct PooledHead {
    linear: Linear,
    bn: BatchNorm1d,
    cache: Option<Cache>,
}

/// What the backward pass needs from the forward pass.
#[derive(Clone, Debug, Default)]
struct Cache {
    batch: usize,
    points: usize,
    mode: Option<Mode>,
    /// Batch mean of the input, `[c_in]` (training mode).
    input_mean: Vec<f32>,
    /// `x − x̄`, `[rows, c_in]` (training mode).
    centred: Vec<f32>,
    /// `1/√(var + eps)` and the batch norm's scale `γ·rstd` and mean, `[latent]`.
    rstd: Vec<f32>,
    alpha: Vec<f32>,
    mean: Vec<f32>,
    /// The point each (cloud, channel) output was taken from and its linear output,
    /// `[batch, latent]`.
    chosen: Vec<u32>,
    chosen_z: Vec<f32>,
    /// The pooled output, `[batch, latent]`.
    latent: Vec<f32>,
}

/// One cloud's per-channel extremes of the linear output.
struct Extremes {
    max: Vec<f32>,
    argmax: Vec<u32>,
    min: Vec<f32>,
    argmin: Vec<u32>,
    first: Vec<f32>,
    /// `Σ (z − μ)²` per channel (training mode only).
    sq_dev: Vec<f64>,
}

impl PooledHead {
    /// Registers `{prefix}.conv{index}` and `{prefix}.bn{index}`, as the unfused stack does.
    pub(crate) fn new(
        store: &mut ParamStore,
        prefix: &str,
        index: usize,
        c_in: usize,
        latent: usize,
    ) -> Result<Self> {
        let linear = Linear::new(store, &format!("{prefix}.conv{index}"), c_in, latent, true)?;
        let bn = BatchNorm1d::new(store, &format!("{prefix}.bn{index}"), latent)?;
        Ok(PooledHead {
            linear,
            bn,
            cache: None,
        })
    }

    pub(crate) fn latent(&self) -> usize {
        self.linear.c_out
    }

    /// The layer in inference form (batch norm folded, ReLU in the epilogue).
    pub(crate) fn frozen<'a>(&self, store: &'a ParamStore) -> Result<FrozenLayer<'a>> {
        let bias = self.linear.bias.map(|b| store.value(b)).transpose()?;
        let post = NormAct::new(Some(self.bn), Activation::Relu);
        Ok(FrozenLayer {
            weight: store.value(self.linear.weight)?,
            c_in: self.linear.c_in,
            epilogue: post.epilogue(store, bias, self.linear.c_out)?,
        })
    }

    /// The pooled latent `[batch, latent]` of `input [batch·points, c_in]`; in training mode
    /// the batch statistics also update the running ones.
    pub(crate) fn forward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        par: Par,
    ) -> Result<&[f32]> {
        let (c_in, c) = (self.linear.c_in, self.linear.c_out);
        let rows = batch * points;
        check_shape("input", input.len(), rows * c_in, || {
            format!("[batch={batch}, points={points}, c_in={c_in}]")
        })?;
        if points == 0 || u32::try_from(points).is_err() {
            return Err(crate::error::invalid(
                "points",
                format!(
                    "the pooled head needs 1 to {} points per cloud, got {points}",
                    u32::MAX
                ),
            ));
        }
        let mut cache = self.cache.take().unwrap_or_default();
        cache.mode = None;
        let (values, buffers) = store.values_and_buffers_mut();
        let weight = self.linear.weight.of(values)?;
        let bias = match self.linear.bias {
            Some(b) => b.of(values)?.to_vec(),
            None => vec![0.0; c],
        };
        let [rm, rv] = Buffer::disjoint_mut(buffers, [self.bn.running_mean, self.bn.running_var])?;
        let train = mode == Mode::Train;
        if train && rows < 2 {
            return Err(crate::error::invalid(
                "batch",
                format!("batch norm training needs more than 1 point, got {rows}"),
            ));
        }
        let n = rows as f64;
        if train {
            // The batch mean of z is W·x̄ + b; the input is kept centred for the backward pass.
            let mut sum = vec![0.0f64; c_in];
            for row in input.chunks_exact(c_in) {
                sum.iter_mut().zip(row).for_each(|(s, &x)| *s += x as f64);
            }
            let mean_x: Vec<f64> = sum.iter().map(|s| s / n).collect();
            cache.input_mean = mean_x.iter().map(|&m| m as f32).collect();
            cache.centred.resize(rows * c_in, 0.0);
            let rows_of = cache
                .centred
                .chunks_exact_mut(c_in)
                .zip(input.chunks_exact(c_in));
            for (dst, src) in rows_of {
                for ((d, &x), &m) in dst.iter_mut().zip(src).zip(&cache.input_mean) {
                    *d = x - m;
                }
            }
            cache.mean = (0..c)
                .map(|ch| {
                    let w = &weight[ch * c_in..(ch + 1) * c_in];
                    let dot: f64 = w.iter().zip(&mean_x).map(|(&a, &b)| a as f64 * b).sum();
                    (bias[ch] as f64 + dot) as f32
                })
                .collect();
        } else {
            cache.mean = rm.to_vec();
        }
        let mean = &cache.mean;
        let cloud = |b: usize| -> Result<Extremes> {
            let x = &input[b * points * c_in..(b + 1) * points * c_in];
            extremes(x, weight, &bias, points, c_in, train.then_some(&mean[..]))
        };
        let per_cloud: Vec<Result<Extremes>> = if matches!(par, Par::Rayon(_)) && batch > 1 {
            (0..batch).into_par_iter().map(cloud).collect()
        } else {
            (0..batch).map(cloud).collect()
        };
        let per_cloud = per_cloud.into_iter().collect::<Result<Vec<_>>>()?;
        if train {
            // Σ(z − μ)² in f64 over every point, as the unfused batch norm sums it, clouds in
            // order so the result does not depend on the thread count.
            let mut ss = vec![0.0f64; c];
            for e in &per_cloud {
                ss.iter_mut().zip(&e.sq_dev).for_each(|(s, &v)| *s += v);
            }
            let (mo, eps) = (self.bn.config.momentum, self.bn.config.eps as f64);
            cache.rstd = ss
                .iter()
                .map(|&s| (1.0 / (s / n + eps).sqrt()) as f32)
                .collect();
            for ch in 0..c {
                rm[ch] = (1.0 - mo) * rm[ch] + mo * cache.mean[ch];
                rv[ch] = (1.0 - mo) * rv[ch] + mo * (ss[ch] / (n - 1.0)) as f32;
            }
        } else {
            let eps = self.bn.config.eps;
            cache.rstd = rv.iter().map(|&v| 1.0 / (v + eps).sqrt()).collect();
        }
        let gamma = self.bn.gamma.of(values)?;
        let beta = self.bn.beta.of(values)?;
        cache.alpha = gamma.iter().zip(&cache.rstd).map(|(g, r)| g * r).collect();
        let shift: Vec<f32> = (0..c)
            .map(|ch| beta[ch] - cache.mean[ch] * cache.alpha[ch])
            .collect();
        cache.chosen.clear();
        cache.chosen_z.clear();
        cache.latent.clear();
        for e in &per_cloud {
            for (ch, (&a, &shift)) in cache.alpha.iter().zip(&shift).enumerate() {
                // The affine batch norm is monotone in z: its ReLU peaks at z's maximum for
                // α > 0 and at its minimum for α < 0; with α = 0 (or NaN) every point ties and
                // the first is taken, as the unfused max-pool does.
                let (row, z) = if a > 0.0 {
                    (e.argmax[ch], e.max[ch])
                } else if a < 0.0 {
                    (e.argmin[ch], e.min[ch])
                } else {
                    (0, e.first[ch])
                };
                let y = z * a + shift;
                cache.chosen.push(row);
                cache.chosen_z.push(z);
                cache.latent.push(if y > 0.0 { y } else { 0.0 });
            }
        }
        cache.batch = batch;
        cache.points = points;
        cache.mode = Some(mode);
        self.cache = Some(cache);
        Ok(self.cache.as_ref().map_or(&[][..], |c| &c.latent[..]))
    }

    /// Adds the four parameters' gradients for `d_latent [batch, latent]` and, if given, the
    /// input's gradient into `d_input [batch·points, c_in]`. `input` is the forward pass's.
    pub(crate) fn backward(
        &mut self,
        store: &mut ParamStore,
        input: &[f32],
        d_latent: &[f32],
        d_input: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        let Some(cache) = self.cache.as_ref().filter(|c| c.mode.is_some()) else {
            return Err(CompletionError::NoForward { what: "PooledHead" });
        };
        let (c_in, c) = (self.linear.c_in, self.linear.c_out);
        let (batch, points) = (cache.batch, cache.points);
        let rows = batch * points;
        check_shape("input", input.len(), rows * c_in, || {
            format!("[batch={batch}, points={points}, c_in={c_in}]")
        })?;
        check_shape("d_latent", d_latent.len(), batch * c, || {
            format!("[batch={batch}, latent={c}]")
        })?;
        if let Some(d) = &d_input {
            check_shape("d_input", d.len(), rows * c_in, || {
                format!("[batch={batch}, points={points}, c_in={c_in}]")
            })?;
        }
        // The ReLU's mask, as `relu_backward`: gradient only where the output is positive.
        let g: Vec<f32> = d_latent
            .iter()
            .zip(&cache.latent)
            .map(|(&d, &y)| if y > 0.0 { d } else { 0.0 })
            .collect();
        let (mut dbeta, mut dgamma) = (vec![0.0f64; c], vec![0.0f64; c]);
        for b in 0..batch {
            for ch in 0..c {
                let i = b * c + ch;
                if g[i] == 0.0 {
                    continue;
                }
                let xhat = (cache.chosen_z[i] - cache.mean[ch]) * cache.rstd[ch];
                dbeta[ch] += g[i] as f64;
                dgamma[ch] += (g[i] * xhat) as f64;
            }
        }
        let train = cache.mode == Some(Mode::Train);
        let n = rows as f64;
        let (p, q): (Vec<f32>, Vec<f32>) = (0..c)
            .map(|ch| {
                if !train {
                    return (0.0, 0.0);
                }
                let a = cache.alpha[ch] as f64;
                let p = -a * dbeta[ch] / n;
                let q = -a * cache.rstd[ch] as f64 * dgamma[ch] / n;
                (p as f32, q as f32)
            })
            .unzip();
        let (values, grads) = store.values_and_grads_mut();
        let weight = self.linear.weight.of(values)?;
        let params = [self.bn.gamma, self.bn.beta, self.linear.weight];
        let [dg, db_bn, dw] = disjoint_mut(grads, params)?;
        for ch in 0..c {
            dg[ch] += dgamma[ch] as f32;
            db_bn[ch] += dbeta[ch] as f32;
        }
        if train {
            // dW += diag(q)·W·C + N·p ⊗ x̄, C = x̃ᵀx̃.
            let mut gram = vec![0.0f32; c_in * c_in];
            let centred = &cache.centred;
            let shape = (c_in, c_in, rows);
            gemm(
                &mut gram,
                centred,
                Op::T,
                centred,
                Op::N,
                shape,
                1.0,
                false,
                par,
            )?;
            let mut weight_gram = vec![0.0f32; c * c_in];
            let shape = (c, c_in, c_in);
            gemm(
                &mut weight_gram,
                weight,
                Op::N,
                &gram,
                Op::N,
                shape,
                1.0,
                false,
                par,
            )?;
            for ch in 0..c {
                let (t, d) = (
                    &weight_gram[ch * c_in..(ch + 1) * c_in],
                    &mut dw[ch * c_in..(ch + 1) * c_in],
                );
                let np = (n * p[ch] as f64) as f32;
                for ((d, &t), &m) in d.iter_mut().zip(t).zip(&cache.input_mean) {
                    *d += q[ch] * t + np * m;
                }
            }
        }
        // The chosen points' own terms: `α·g` at one point (row) per (cloud, channel).
        let picks: Vec<(usize, usize, f32)> = (0..batch * c)
            .map(|i| {
                let ch = i % c;
                let row = (i / c) * points + cache.chosen[i] as usize;
                (row, ch, cache.alpha[ch] * g[i])
            })
            .filter(|&(_, _, s)| s != 0.0)
            .collect();
        let mut db_lin = vec![0.0f64; c];
        for &(r, ch, s) in &picks {
            db_lin[ch] += s as f64;
            let x = &input[r * c_in..(r + 1) * c_in];
            let d = &mut dw[ch * c_in..(ch + 1) * c_in];
            d.iter_mut().zip(x).for_each(|(d, &x)| *d += s * x);
        }
        if let Some(bias) = self.linear.bias {
            let dbias = bias.of_mut(grads)?;
            for ch in 0..c {
                dbias[ch] += (db_lin[ch] + n * p[ch] as f64) as f32;
            }
        }
        let Some(dx) = d_input else {
            return Ok(());
        };
        if train {
            // dx += x̃·M + 1⊗Wᵀp, M = Wᵀ·diag(q)·W (symmetric, c_in × c_in).
            let scaled: Vec<f32> = weight
                .chunks_exact(c_in)
                .zip(&q)
                .flat_map(|(w, &q)| w.iter().map(move |&x| x * q))
                .collect();
            let mut m = vec![0.0f32; c_in * c_in];
            gemm(
                &mut m,
                weight,
                Op::T,
                &scaled,
                Op::N,
                (c_in, c_in, c),
                1.0,
                false,
                par,
            )?;
            gemm(
                dx,
                &cache.centred,
                Op::N,
                &m,
                Op::N,
                (rows, c_in, c_in),
                1.0,
                true,
                par,
            )?;
            let mut kappa = vec![0.0f32; c_in];
            gemm(
                &mut kappa,
                &p,
                Op::N,
                weight,
                Op::N,
                (1, c_in, c),
                1.0,
                false,
                Par::Seq,
            )?;
            for row in dx.chunks_exact_mut(c_in) {
                row.iter_mut().zip(&kappa).for_each(|(d, &k)| *d += k);
            }
        }
        for &(r, ch, s) in &picks {
            let w = &weight[ch * c_in..(ch + 1) * c_in];
            let d = &mut dx[r * c_in..(r + 1) * c_in];
            d.iter_mut().zip(w).for_each(|(d, &w)| *d += s * w);
        }
        Ok(())
    }
}

/// Per-channel maximum and minimum of `z = x·Wᵀ + b` over one cloud's points and where they
/// are (the first on ties; NaNs never win, because the ReLU after batch norm maps them to 0),
/// computed `ROW_CHUNK` rows at a time; with `mean`, also `Σ (z − mean)²` per channel (f32
/// within a chunk, f64 across chunks, as batch norm's column sums are).
fn extremes(
    x: &[f32],
    weight: &[f32],
    bias: &[f32],
    points: usize,
    c_in: usize,
    mean: Option<&[f32]>,
) -> Result<Extremes> {
    let c = bias.len();
    let mut e = Extremes {
        max: vec![f32::NEG_INFINITY; c],
        argmax: vec![0; c],
        min: vec![f32::INFINITY; c],
        argmin: vec![0; c],
        first: vec![0.0; c],
        sq_dev: vec![0.0; if mean.is_some() { c } else { 0 }],
    };
    let mut z = vec![0.0f32; ROW_CHUNK.min(points) * c];
    let mut sq = vec![0.0f32; e.sq_dev.len()];
    for r0 in (0..points).step_by(ROW_CHUNK) {
        let n = ROW_CHUNK.min(points - r0);
        let z = &mut z[..n * c];
        let xs = &x[r0 * c_in..(r0 + n) * c_in];
        gemm(
            z,
            xs,
            Op::N,
            weight,
            Op::T,
            (n, c, c_in),
            1.0,
            false,
            Par::Seq,
        )?;
        // Σ(z − μ)² of this block in f32, added into the f64 total: the blocks are short.
        sq.fill(0.0);
        let mut ext = nn::ChannelExtremes {
            max: &mut e.max,
            argmax: &mut e.argmax,
            min: &mut e.min,
            argmin: &mut e.argmin,
        };
        let dev = mean.map(|m| (m, &mut sq[..]));
        nn::fold_extremes(z, bias, r0 as u32, &mut ext, dev)?;
        e.sq_dev
            .iter_mut()
            .zip(&sq)
            .for_each(|(t, &v)| *t += v as f64);
        if r0 == 0 {
            e.first.copy_from_slice(&z[..c]);
        }
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pointwise::{PointwiseStack, StackSpec};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const C_IN: usize = 8;
    const LATENT: usize = 16;

    fn unfused(store: &mut ParamStore) -> PointwiseStack {
        let spec = StackSpec {
            prefix: "encoder",
            first_index: 3,
            widths: &[C_IN, LATENT],
            last_bn: true,
            last_act: Activation::Relu,
        };
        PointwiseStack::new(store, spec).unwrap()
    }

    /// Two stores with the same parameters, some batch-norm scales negative (so channels pool
    /// at the linear output's minimum) and one zero.
    fn stores() -> (ParamStore, ParamStore, PointwiseStack, PooledHead) {
        let (mut a, mut b) = (ParamStore::new(5), ParamStore::new(5));
        let stack = unfused(&mut a);
        let head = PooledHead::new(&mut b, "encoder", 3, C_IN, LATENT).unwrap();
        for s in [&mut a, &mut b] {
            let g = s.param("encoder.bn3.weight").unwrap();
            let gamma = s.value_mut(g).unwrap();
            for (i, v) in gamma.iter_mut().enumerate() {
                *v = [1.3, -0.7, 0.4, -1.1][i % 4];
            }
            gamma[5] = 0.0;
            let be = s.param("encoder.bn3.bias").unwrap();
            s.value_mut(be)
                .unwrap()
                .iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = 0.1 * i as f32 - 0.5);
        }
        assert_eq!(a.values(), b.values());
        (a, b, stack, head)
    }

    fn close(got: &[f32], want: &[f32], what: &str) {
        let scale = want.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= 2e-5 * scale,
                "{what}[{i}]: fused {g}, unfused {w} (scale {scale})"
            );
        }
    }

    /// The fused layer against the unfused `Linear → BatchNorm1d → ReLU` stack and max-pool:
    /// latent, running statistics, every parameter gradient and the input gradient, in both
    /// modes, on inputs far from zero mean (the centring matters there).
    #[test]
    fn matches_the_unfused_layers() {
        let (batch, points) = (3, 37);
        let rows = batch * points;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let x: Vec<f32> = (0..rows * C_IN)
            .map(|_| rng.random_range(-1.0..1.0) + 0.3)
            .collect();
        let d_latent: Vec<f32> = (0..batch * LATENT)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        for mode in [Mode::Train, Mode::Eval] {
            let (mut sa, mut sb, mut stack, mut head) = stores();
            if mode == Mode::Eval {
                for s in [&mut sa, &mut sb] {
                    let rm = s.buffer("encoder.bn3.running_mean").unwrap();
                    s.buffer_values_mut(rm)
                        .unwrap()
                        .iter_mut()
                        .enumerate()
                        .for_each(|(i, v)| *v = 3.0 + 0.2 * i as f32);
                    let rv = s.buffer("encoder.bn3.running_var").unwrap();
                    s.buffer_values_mut(rv)
                        .unwrap()
                        .iter_mut()
                        .enumerate()
                        .for_each(|(i, v)| *v = 0.5 + 0.1 * i as f32);
                }
            }
            stack
                .forward_borrowed(&mut sa, &x, rows, mode, Par::Seq)
                .unwrap();
            let (mut want, mut argmax) = (vec![0.0; batch * LATENT], Vec::new());
            nn::max_pool_points_forward(
                &mut want,
                &mut argmax,
                stack.output(),
                batch,
                points,
                LATENT,
                Par::Seq,
            )
            .unwrap();
            let got = head
                .forward(&mut sb, &x, batch, points, mode, Par::Seq)
                .unwrap()
                .to_vec();
            close(&got, &want, "latent");
            assert!(got.iter().any(|&v| v > 0.0) && got.contains(&0.0));
            close(sb.buffers(), sa.buffers(), "running statistics");

            sa.zero_grad();
            sb.zero_grad();
            let mut d_pool = vec![0.0; rows * LATENT];
            nn::max_pool_points_backward(&mut d_pool, &d_latent, &argmax, batch, points, LATENT)
                .unwrap();
            let mut dx_want = vec![0.0; rows * C_IN];
            stack
                .backward_borrowed(&mut sa, &x, &d_pool, Some(&mut dx_want), Par::Seq)
                .unwrap();
            let mut dx_got = vec![0.0; rows * C_IN];
            head.backward(&mut sb, &x, &d_latent, Some(&mut dx_got), Par::Seq)
                .unwrap();
            compare_grads(&sb, &sa, mode);
            close(&dx_got, &dx_want, "input gradient");
            assert!(dx_got.iter().any(|&v| v != 0.0));
        }
    }

    /// Every parameter gradient of `got` against `want`; in training mode the linear bias's
    /// true gradient is 0 (batch norm removes the mean), so there both must be rounding noise.
    fn compare_grads(got: &ParamStore, want: &ParamStore, mode: Mode) {
        let dbeta = want.grad(want.param("encoder.bn3.bias").unwrap()).unwrap();
        let noise = 1e-5 * dbeta.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for e in want.param_entries() {
            let p = want.param(&e.name).unwrap();
            let (g, w) = (got.grad(p).unwrap(), want.grad(p).unwrap());
            if mode == Mode::Train && e.name == "encoder.conv3.bias" {
                assert!(
                    g.iter().chain(w).all(|v| v.abs() <= noise),
                    "{e:?}: {g:?} {w:?}"
                );
            } else {
                close(g, w, &e.name);
            }
        }
    }

    /// Batch norm makes the layer blind to a constant added to its input (the latent and every
    /// gradient stay the same); the fused layer centres its input, so it keeps that to float
    /// precision even far from zero mean, where the unfused products lose digits.
    #[test]
    fn is_translation_invariant_in_training() {
        let (batch, points) = (2, 50);
        let rows = batch * points;
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let x: Vec<f32> = (0..rows * C_IN)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let shifted: Vec<f32> = x
            .iter()
            .enumerate()
            .map(|(i, v)| v + 20.0 + (i % C_IN) as f32)
            .collect();
        let d_latent: Vec<f32> = (0..batch * LATENT)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let run = |x: &[f32]| {
            let (_, mut s, _, mut head) = stores();
            let latent = head
                .forward(&mut s, x, batch, points, Mode::Train, Par::Seq)
                .unwrap()
                .to_vec();
            s.zero_grad();
            let mut dx = vec![0.0; rows * C_IN];
            head.backward(&mut s, x, &d_latent, Some(&mut dx), Par::Seq)
                .unwrap();
            (latent, s, dx)
        };
        let (l0, s0, dx0) = run(&x);
        let (l1, s1, dx1) = run(&shifted);
        close(&l1, &l0, "latent");
        compare_grads(&s1, &s0, Mode::Train);
        close(&dx1, &dx0, "input gradient");
    }

    #[test]
    fn backward_needs_a_forward_and_checks_shapes() {
        let (_, mut sb, _, mut head) = stores();
        let err = head.backward(&mut sb, &[0.0; 2 * C_IN], &[0.0; LATENT], None, Par::Seq);
        assert!(
            matches!(err, Err(CompletionError::NoForward { .. })),
            "{err:?}"
        );
        let x = vec![0.5; 2 * 4 * C_IN];
        assert!(
            head.forward(&mut sb, &x[1..], 2, 4, Mode::Train, Par::Seq)
                .is_err()
        );
        head.forward(&mut sb, &x, 2, 4, Mode::Train, Par::Seq)
            .unwrap();
        let err = head
            .backward(&mut sb, &x, &[0.0; LATENT], None, Par::Seq)
            .unwrap_err();
        assert!(err.to_string().contains("d_latent"), "{err}");
    }
}
