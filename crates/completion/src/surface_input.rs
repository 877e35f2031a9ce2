//! The first layer of a decoder surface, `ReLU(BatchNorm(W·[latent ⊕ seed] + b))`, trained
//! without ever forming its `[rows, c]` pre-activation.
//!
//! Row `r` of cloud `b` has pre-activation `z_r = G_b + W_s·s_r` with `G_b = W_g·latent_b + b`
//! (one product per cloud) and a 2- or 3-D seed `s_r`. Everything batch norm needs from the
//! `[rows, c]` matrix `z` is a function of `G` and a few seed moments: with centred seeds
//! `s'_r = s_r − s̄` and `u_b = G_b + W_s·s̄ − μ` (so that `z_r − μ = u_b + W_s·s'_r`), per
//! channel
//!
//! ```text
//! μ          = mean_b G_b + W_s·s̄
//! Σ_r (z−μ)² = P·Σ_b u_b² + 2·Σ_b u_b·(W_s·S'_b) + W_sᵀ·C·W_s
//! ```
//!
//! where `P` is points per cloud, `S'_b = Σ_{r∈b} s'_r` and `C = Σ_r s'_r·s'_rᵀ`. Every term is
//! a sum of squares or a small cross term, so the variance is as well conditioned as the
//! two-pass one; it is formed in f64. The forward pass is then one pass writing the ReLU's
//! output `a_r = ReLU(α·(G_b − μ) + β + α·W_s·s_r)`, `α = γ/σ`.
//!
//! The backward pass needs only each cloud's sums of the masked output gradient `D_b =
//! Σ_{r∈b} [a_r > 0]·da_r` and the seed-weighted sums `E = Σ_r [a_r > 0]·da_r·s_r`, one pass
//! over `da`. With `k = γ/σ`, `m₁ = mean(dy)`, `m₂ = mean(dy·x̂)` (both zero in evaluation
//! mode) and `x̂_r = (z_r − μ)/σ`, the pre-activation gradient `dz_r = k·(dy_r − m₁ − m₂·x̂_r)`
//! reaches the parameters and the latent only through `Σ_{r∈b} dz_r` and `Σ_r dz_r·s_r`, and
//! both follow from `D`, `E`, `u` and the seed moments in closed form. Same maths as
//! [`BroadcastConcatLinear`] then [`BatchNorm1d`] then a ReLU (the same parameters, the same
//! running-statistics update); rounding differs, which the unit tests and the PyTorch parity
//! fixture bound.

use crate::error::{CompletionError, Result, check_shape};
use nn::gemm::{Op, Strided, gemm_strided};
use nn::{
    BatchNorm1d, BroadcastConcatLinear, Epilogue, EpilogueActivation, Mode, Par, ParamStore,
    PointShape, broadcast_plus_local, point_sums_and_local_products,
};

/// A decoder surface's fused `Linear(latent ⊕ seed) → BatchNorm1d → ReLU`.
#[derive(Clone, Debug)]
pub(crate) struct SurfaceInput {
    pub(crate) linear: BroadcastConcatLinear,
    pub(crate) bn: BatchNorm1d,
    state: Option<State>,
    /// The ReLU's output of the last forward pass, `[rows, c_out]`.
    pub(crate) out: Vec<f32>,
}

/// What the backward pass keeps of the forward one: all `O(batch·c + seed_dim²)`.
#[derive(Clone, Debug)]
struct State {
    batch: usize,
    points: usize,
    mode: Mode,
    /// `u[b, c] = G_bc + W_s·s̄ − μ_c`.
    u: Vec<f64>,
    /// `1/σ_c` (batch statistics in training, running ones in evaluation).
    rstd: Vec<f64>,
    moments: SeedMoments,
    /// The latent less its mean over the batch, then that mean: `[batch + 1, cg]`.
    latent_split: Vec<f32>,
}

/// Seed moments over all `rows` seeds, f64.
#[derive(Clone, Debug)]
struct SeedMoments {
    /// `s̄ [sd]`.
    mean: Vec<f64>,
    /// `Σ_{r∈b} s_r`, `[batch, sd]`.
    sums: Vec<f64>,
    /// `Σ_{r∈b} s'_r = sums − P·s̄`, `[batch, sd]`.
    centred_sums: Vec<f64>,
    /// `C = Σ_r s'_r·s'_rᵀ`, `[sd, sd]`.
    cov: Vec<f64>,
}

impl SeedMoments {
    fn of(seeds: &[f32], batch: usize, points: usize, sd: usize) -> Self {
        let rows = (batch * points).max(1);
        let mut sums = vec![0.0f64; batch * sd];
        for (r, s) in seeds.chunks_exact(sd.max(1)).enumerate() {
            let b = r / points.max(1);
            for (a, &v) in sums[b * sd..(b + 1) * sd].iter_mut().zip(s) {
                *a += v as f64;
            }
        }
        let mut mean = vec![0.0f64; sd];
        for row in sums.chunks_exact(sd.max(1)) {
            mean.iter_mut().zip(row).for_each(|(m, &v)| *m += v);
        }
        mean.iter_mut().for_each(|m| *m /= rows as f64);
        let centred_sums: Vec<f64> = sums
            .iter()
            .enumerate()
            .map(|(i, &v)| v - points as f64 * mean[i % sd])
            .collect();
        let mut cov = vec![0.0f64; sd * sd];
        for s in seeds.chunks_exact(sd.max(1)) {
            for j in 0..sd {
                let dj = s[j] as f64 - mean[j];
                for k in 0..sd {
                    cov[j * sd + k] += dj * (s[k] as f64 - mean[k]);
                }
            }
        }
        SeedMoments {
            mean,
            sums,
            centred_sums,
            cov,
        }
    }
}

/// The rows of `x [rows, width]` less their mean, then the mean: `[rows + 1, width]`, so one
/// product gives both the centred part and the common part.
fn centre_rows(x: &[f32], width: usize) -> Vec<f32> {
    let w = width.max(1);
    let mut mean = vec![0.0f64; width];
    let rows = x.len() / w;
    for row in x.chunks_exact(w) {
        mean.iter_mut().zip(row).for_each(|(m, &v)| *m += v as f64);
    }
    mean.iter_mut().for_each(|m| *m /= rows.max(1) as f64);
    let mut split: Vec<f32> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| (v as f64 - mean[i % w]) as f32)
        .collect();
    split.extend(mean.iter().map(|&m| m as f32));
    split
}

impl SurfaceInput {
    pub(crate) fn new(linear: BroadcastConcatLinear, bn: BatchNorm1d) -> Self {
        SurfaceInput {
            linear,
            bn,
            state: None,
            out: Vec::new(),
        }
    }

    fn dims(&self) -> (usize, usize, usize) {
        (self.linear.cg, self.linear.cl, self.linear.c_out)
    }

    /// The evaluation-mode map `ReLU(bn(z + bias))` as one [`Epilogue`].
    pub(crate) fn epilogue(&self, store: &ParamStore) -> Result<Epilogue> {
        let bias = self.linear.bias.map(|b| store.value(b)).transpose()?;
        Ok(Epilogue::fold_batch_norm(
            bias,
            store.value(self.bn.gamma)?,
            store.value(self.bn.beta)?,
            store.buffer_values(self.bn.running_mean)?,
            store.buffer_values(self.bn.running_var)?,
            self.bn.config.eps,
            EpilogueActivation::Relu,
        )?)
    }

    /// `out = ReLU(bn(W·[latent ⊕ seed] + b))` for `latent [batch, cg]` and `seeds [batch,
    /// points, cl]`; training mode updates the running statistics.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn forward(
        &mut self,
        store: &mut ParamStore,
        latent: &[f32],
        seeds: &[f32],
        batch: usize,
        points: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.state = None;
        let (lw, sd, c) = self.dims();
        let rows = batch * points;
        check_shape("latent", latent.len(), batch * lw, || {
            format!("[batch={batch}, latent={lw}]")
        })?;
        check_shape("seeds", seeds.len(), rows * sd, || {
            format!("[batch={batch}, points={points}, seed_dim={sd}]")
        })?;
        if mode == Mode::Train && rows < 2 {
            return Err(crate::error::invalid(
                "batch",
                format!("training batch norm needs more than 1 row per channel, got {rows}"),
            ));
        }
        let ld = lw + sd;
        let (values, buffers) = store.values_and_buffers_mut();
        let w = self.linear.weight.of(values)?;
        let (gamma, beta) = (self.bn.gamma.of(values)?, self.bn.beta.of(values)?);
        // The per-cloud part as G_b = Ḡ + W_g·(latent_b − l̄): only the centred product enters
        // the normalised output, so a latent with a large common part costs no precision there.
        let latent_split = centre_rows(latent, lw);
        let mut g = vec![0.0f32; (batch + 1) * c];
        gemm_strided(
            Strided::new(&mut g, c),
            Strided::new(&latent_split, lw),
            Op::N,
            Strided::new(w, ld),
            Op::T,
            (batch + 1, c, lw),
            1.0,
            false,
            par,
        )?;
        // Ḡ = W_g·l̄ + b, the last row.
        let mut g_common = g.split_off(batch * c);
        if let Some(b) = self.linear.bias {
            g_common
                .iter_mut()
                .zip(b.of(values)?)
                .for_each(|(x, &v)| *x += v);
        }
        let moments = SeedMoments::of(seeds, batch, points, sd);
        let w_s = |ch: usize| &w[ch * ld + lw..(ch + 1) * ld];
        let dot = |a: &[f32], b: &[f64]| a.iter().zip(b).map(|(&x, &y)| x as f64 * y).sum::<f64>();
        let mut u = vec![0.0f64; batch * c];
        let mut rstd = vec![0.0f64; c];
        let mut mean = vec![0.0f64; c];
        // μ − Ḡ: the centred per-cloud part less it is G_b − μ.
        let mut shift = vec![0.0f64; c];
        match mode {
            Mode::Train => {
                let [running_mean, running_var] =
                    nn::Buffer::disjoint_mut(buffers, [self.bn.running_mean, self.bn.running_var])?;
                let (n, mo) = (rows as f64, self.bn.config.momentum);
                for ch in 0..c {
                    let ws = w_s(ch);
                    let g_mean =
                        (0..batch).map(|b| g[b * c + ch] as f64).sum::<f64>() / batch as f64;
                    let s_term = dot(ws, &moments.mean);
                    mean[ch] = g_common[ch] as f64 + g_mean + s_term;
                    shift[ch] = g_mean + s_term;
                    let mut ss = 0.0f64;
                    for b in 0..batch {
                        let ub = g[b * c + ch] as f64 - g_mean;
                        u[b * c + ch] = ub;
                        let cross = dot(ws, &moments.centred_sums[b * sd..(b + 1) * sd]);
                        ss += points as f64 * ub * ub + 2.0 * ub * cross;
                    }
                    for j in 0..sd {
                        for k in 0..sd {
                            ss += ws[j] as f64 * moments.cov[j * sd + k] * ws[k] as f64;
                        }
                    }
                    // Rounding can leave a zero variance a hair below zero.
                    let ss = ss.max(0.0);
                    rstd[ch] = 1.0 / (ss / n + self.bn.config.eps as f64).sqrt();
                    let unbiased = ss / (n - 1.0);
                    running_mean[ch] = (1.0 - mo) * running_mean[ch] + mo * mean[ch] as f32;
                    running_var[ch] = (1.0 - mo) * running_var[ch] + mo * unbiased as f32;
                }
            }
            Mode::Eval => {
                let running_mean = self.bn.running_mean.of(buffers)?;
                let running_var = self.bn.running_var.of(buffers)?;
                for ch in 0..c {
                    mean[ch] = running_mean[ch] as f64;
                    rstd[ch] = (1.0 / (running_var[ch] + self.bn.config.eps).sqrt()) as f64;
                    shift[ch] = mean[ch] - g_common[ch] as f64;
                    let s_term = dot(w_s(ch), &moments.mean);
                    for b in 0..batch {
                        u[b * c + ch] = g[b * c + ch] as f64 - shift[ch] + s_term;
                    }
                }
            }
        }
        // a_r = ReLU(α·(G_b − μ) + β + α·W_s·s_r): the per-cloud part and the scaled seed
        // columns, transposed so each seed coordinate adds one contiguous row.
        let alpha: Vec<f64> = (0..c).map(|ch| gamma[ch] as f64 * rstd[ch]).collect();
        let mut g2 = vec![0.0f32; batch * c];
        for b in 0..batch {
            for ch in 0..c {
                let centred = g[b * c + ch] as f64 - shift[ch];
                g2[b * c + ch] = (alpha[ch] * centred + beta[ch] as f64) as f32;
            }
        }
        let mut wl_t = vec![0.0f32; sd * c];
        for ch in 0..c {
            for (j, &wv) in w_s(ch).iter().enumerate() {
                wl_t[j * c + ch] = (alpha[ch] * wv as f64) as f32;
            }
        }
        self.out.resize(rows * c, 0.0);
        let shape = PointShape {
            batch,
            points,
            cl: sd,
            c_out: c,
        };
        broadcast_plus_local(&mut self.out, &g2, seeds, &wl_t, shape, true, par)?;
        self.state = Some(State {
            batch,
            points,
            mode,
            u,
            rstd,
            moments,
            latent_split,
        });
        Ok(())
    }

    /// Adds the gradients of the linear map and the batch norm into the store, and the
    /// latent's into `d_latent [batch, cg]` when given, for `d_out [rows, c_out]`. `seeds` are
    /// the forward pass's.
    pub(crate) fn backward(
        &self,
        store: &mut ParamStore,
        seeds: &[f32],
        d_out: &[f32],
        d_latent: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        let st = self.state.as_ref().ok_or(CompletionError::NoForward {
            what: "SurfaceInput",
        })?;
        let (lw, sd, c) = self.dims();
        let (batch, points) = (st.batch, st.points);
        let rows = batch * points;
        check_shape("d_out", d_out.len(), rows * c, || {
            format!("[rows={rows}, channels={c}]")
        })?;
        check_shape("seeds", seeds.len(), rows * sd, || {
            format!("[batch={batch}, points={points}, seed_dim={sd}]")
        })?;
        if let Some(d) = &d_latent {
            check_shape("d_latent", d.len(), batch * lw, || {
                format!("[batch={batch}, latent={lw}]")
            })?;
        }
        let shape = PointShape {
            batch,
            points,
            cl: sd,
            c_out: c,
        };
        let (mut d_sums, mut e) = (vec![0.0f32; batch * c], vec![0.0f32; sd * c]);
        point_sums_and_local_products(
            &mut d_sums,
            &mut e,
            d_out,
            Some(&self.out),
            seeds,
            shape,
            par,
        )?;
        let ld = lw + sd;
        let (values, grads) = store.values_and_grads_mut();
        let w = self.linear.weight.of(values)?;
        let gamma = self.bn.gamma.of(values)?;
        let m = &st.moments;
        let (n, p) = (rows as f64, points as f64);
        // Σ_{r∈b} dz_r, [batch, c], and per channel: dγ, dβ and Σ_r dz_r·s_r.
        let mut s_b = vec![0.0f64; batch * c];
        let (mut d_gamma, mut d_beta) = (vec![0.0f64; c], vec![0.0f64; c]);
        let mut t = vec![0.0f64; sd * c];
        // Per-channel scratch, reused: the seed weights and the centred seed-weighted sums.
        let (mut ws, mut e_c) = (vec![0.0f64; sd], vec![0.0f64; sd]);
        for ch in 0..c {
            for (x, &v) in ws.iter_mut().zip(&w[ch * ld + lw..(ch + 1) * ld]) {
                *x = v as f64;
            }
            let rs = st.rstd[ch];
            let u = |b: usize| st.u[b * c + ch];
            let d = |b: usize| d_sums[b * c + ch] as f64;
            let db: f64 = (0..batch).map(d).sum();
            // Σ_r dy_r·s'_r = E − s̄·Σ dy.
            for (j, x) in e_c.iter_mut().enumerate() {
                *x = e[j * c + ch] as f64 - m.mean[j] * db;
            }
            let dg = rs
                * ((0..batch).map(|b| u(b) * d(b)).sum::<f64>()
                    + ws.iter().zip(&e_c).map(|(a, b)| a * b).sum::<f64>());
            d_beta[ch] = db;
            d_gamma[ch] = dg;
            let k = gamma[ch] as f64 * rs;
            let (m1, m2) = match st.mode {
                Mode::Train => (db / n, dg / n),
                Mode::Eval => (0.0, 0.0),
            };
            for b in 0..batch {
                let cross: f64 = (0..sd).map(|j| ws[j] * m.centred_sums[b * sd + j]).sum();
                let x_sum = rs * (p * u(b) + cross);
                s_b[b * c + ch] = k * (d(b) - p * m1 - m2 * x_sum);
            }
            for j in 0..sd {
                // Σ_r x̂_r·s_rj = σ⁻¹·(Σ_b u_b·Σ_{r∈b} s_rj + Σ_k w_k·C_kj).
                let xs = rs
                    * ((0..batch).map(|b| u(b) * m.sums[b * sd + j]).sum::<f64>()
                        + (0..sd).map(|q| ws[q] * m.cov[q * sd + j]).sum::<f64>());
                t[j * c + ch] = k * (e[j * c + ch] as f64 - m1 * n * m.mean[j] - m2 * xs);
            }
        }
        // Σ_b S_b, the bias gradient; it is 0 up to rounding in training mode.
        let s_total: Vec<f64> = (0..c)
            .map(|ch| (0..batch).map(|b| s_b[b * c + ch]).sum())
            .collect();
        let add = |dst: &mut [f32], src: &[f64]| {
            dst.iter_mut()
                .zip(src)
                .for_each(|(a, &v)| *a = (*a as f64 + v) as f32);
        };
        add(self.bn.gamma.of_mut(grads)?, &d_gamma);
        add(self.bn.beta.of_mut(grads)?, &d_beta);
        if let Some(bias) = self.linear.bias {
            add(bias.of_mut(grads)?, &s_total);
        }
        let dw = self.linear.weight.of_mut(grads)?;
        for ch in 0..c {
            for j in 0..sd {
                let a = &mut dw[ch * ld + lw + j];
                *a = (*a as f64 + t[j * c + ch]) as f32;
            }
        }
        // dW_g += Sᵀ·latent, as Sᵀ·(latent − l̄) + (Σ_b S_b)·l̄ᵀ: the clouds' sums S_b cancel
        // (exactly, in training mode), so against a latent with a large common part the
        // direct product would mostly add up rounding.
        // One product of depth batch + 1 against the split latent.
        let s_b32: Vec<f32> = s_b.iter().chain(&s_total).map(|&v| v as f32).collect();
        gemm_strided(
            Strided::new(&mut *dw, ld),
            Strided::new(&s_b32, c),
            Op::T,
            Strided::new(&st.latent_split, lw),
            Op::N,
            (c, lw, batch + 1),
            1.0,
            true,
            par,
        )?;
        // d_latent += S·W_g.
        if let Some(dl) = d_latent {
            gemm_strided(
                Strided::new(dl, lw),
                Strided::new(&s_b32, c),
                Op::N,
                Strided::new(w, ld),
                Op::N,
                (batch, lw, c),
                1.0,
                true,
                par,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pointwise::{Activation, NormAct};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const LATENT: usize = 12;
    const C: usize = 20;

    /// One store, the fused layer and the unfused pair over the same parameters: some batch
    /// norm scales negative, one zero, and one channel whose weight row is zero (a constant
    /// pre-activation, variance 0).
    fn setup(sd: usize) -> (ParamStore, SurfaceInput, NormAct) {
        let mut store = ParamStore::new(4);
        let lin = BroadcastConcatLinear::new(&mut store, "d.conv1", LATENT, sd, C, true).unwrap();
        let bn = BatchNorm1d::new(&mut store, "d.bn1", C).unwrap();
        let w = store.value_mut(lin.weight).unwrap();
        w[3 * (LATENT + sd)..4 * (LATENT + sd)].fill(0.0);
        let gamma = store.value_mut(bn.gamma).unwrap();
        for (i, v) in gamma.iter_mut().enumerate() {
            *v = [1.3, -0.7, 0.4, -1.1][i % 4];
        }
        gamma[5] = 0.0;
        let beta = store.value_mut(bn.beta).unwrap();
        beta.iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = 0.1 * i as f32 - 0.5);
        (
            store,
            SurfaceInput::new(lin, bn),
            NormAct::new(Some(bn), Activation::Relu),
        )
    }

    fn close(got: &[f32], want: &[f32], tol: f32, what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: lengths");
        let scale = want.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= tol * scale,
                "{what}[{i}]: fused {g}, unfused {w} (scale {scale})"
            );
        }
    }

    /// `ReLU(bn(z))` in f64 from the materialised pre-activation, batch statistics in
    /// training mode and the running ones in evaluation mode.
    fn reference(
        store: &ParamStore,
        layer: &SurfaceInput,
        latent: &[f32],
        seeds: &[f32],
        points: usize,
        mode: Mode,
        d_out: &[f32],
    ) -> (Vec<f64>, Reference) {
        let (lw, sd, c) = layer.dims();
        let rows = seeds.len() / sd;
        let w = store.value(layer.linear.weight).unwrap();
        let bias = store.value(layer.linear.bias.unwrap()).unwrap();
        let gamma = store.value(layer.bn.gamma).unwrap();
        let beta = store.value(layer.bn.beta).unwrap();
        let rm = store.buffer_values(layer.bn.running_mean).unwrap();
        let rv = store.buffer_values(layer.bn.running_var).unwrap();
        let ld = lw + sd;
        let z = |r: usize, ch: usize| {
            let b = r / points;
            let mut v = bias[ch] as f64;
            for i in 0..lw {
                v += w[ch * ld + i] as f64 * latent[b * lw + i] as f64;
            }
            for j in 0..sd {
                v += w[ch * ld + lw + j] as f64 * seeds[r * sd + j] as f64;
            }
            v
        };
        let mut out = vec![0.0f64; rows * c];
        let batch = rows / points;
        let mut g = Reference {
            weight: vec![0.0; c * ld],
            bias: vec![0.0; c],
            gamma: vec![0.0; c],
            beta: vec![0.0; c],
            latent: vec![0.0; batch * lw],
        };
        for ch in 0..c {
            let col: Vec<f64> = (0..rows).map(|r| z(r, ch)).collect();
            let (mean, var) = match mode {
                Mode::Train => {
                    let m = col.iter().sum::<f64>() / rows as f64;
                    let v = col.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / rows as f64;
                    (m, v)
                }
                Mode::Eval => (rm[ch] as f64, rv[ch] as f64),
            };
            let rstd = 1.0 / (var + layer.bn.config.eps as f64).sqrt();
            let xhat: Vec<f64> = col.iter().map(|x| (x - mean) * rstd).collect();
            let mut dy = vec![0.0f64; rows];
            for r in 0..rows {
                let y = (xhat[r] * gamma[ch] as f64 + beta[ch] as f64).max(0.0);
                out[r * c + ch] = y;
                dy[r] = if y > 0.0 {
                    d_out[r * c + ch] as f64
                } else {
                    0.0
                };
            }
            let n = rows as f64;
            let (m1, m2) = match mode {
                Mode::Train => (
                    dy.iter().sum::<f64>() / n,
                    dy.iter().zip(&xhat).map(|(a, b)| a * b).sum::<f64>() / n,
                ),
                Mode::Eval => (0.0, 0.0),
            };
            g.beta[ch] = dy.iter().sum();
            g.gamma[ch] = dy.iter().zip(&xhat).map(|(a, b)| a * b).sum();
            for r in 0..rows {
                let dz = gamma[ch] as f64 * rstd * (dy[r] - m1 - m2 * xhat[r]);
                let b = r / points;
                g.bias[ch] += dz;
                for i in 0..lw {
                    g.weight[ch * ld + i] += dz * latent[b * lw + i] as f64;
                    g.latent[b * lw + i] += dz * w[ch * ld + i] as f64;
                }
                for j in 0..sd {
                    g.weight[ch * ld + lw + j] += dz * seeds[r * sd + j] as f64;
                }
            }
        }
        (out, g)
    }

    /// f64 gradients of [`reference`].
    struct Reference {
        weight: Vec<f64>,
        bias: Vec<f64>,
        gamma: Vec<f64>,
        beta: Vec<f64>,
        latent: Vec<f64>,
    }

    fn close64(got: &[f32], want: &[f64], tol: f64, what: &str) {
        let want: Vec<f32> = want.iter().map(|&v| v as f32).collect();
        close(got, &want, tol as f32, what);
    }

    /// The fused layer against `BroadcastConcatLinear → BatchNorm1d → ReLU`: output, running
    /// statistics, every parameter gradient and the latent's, in both modes, for 2- and 3-D
    /// seeds, with a latent far from zero mean (the per-cloud part then dominates `z`, where a
    /// careless variance formula cancels).
    #[test]
    fn matches_the_unfused_layers() {
        let (batch, points) = (3, 29);
        let rows = batch * points;
        for sd in [2, 3] {
            for mode in [Mode::Train, Mode::Eval] {
                let mut rng = ChaCha8Rng::seed_from_u64(sd as u64);
                let latent: Vec<f32> = (0..batch * LATENT)
                    .map(|_| rng.random_range(-1.0..1.0) + 20.0)
                    .collect();
                let seeds: Vec<f32> = (0..rows * sd).map(|_| rng.random::<f32>()).collect();
                let d_out: Vec<f32> = (0..rows * C).map(|_| rng.random_range(-1.0..1.0)).collect();
                let (mut sa, mut fused, _) = setup(sd);
                let (mut sb, _, mut post) = setup(sd);
                if mode == Mode::Eval {
                    for s in [&mut sa, &mut sb] {
                        let rm = s.buffer("d.bn1.running_mean").unwrap();
                        let rm = s.buffer_values_mut(rm).unwrap();
                        rm.iter_mut()
                            .enumerate()
                            .for_each(|(i, v)| *v = 2.0 - 0.3 * i as f32);
                        let rv = s.buffer("d.bn1.running_var").unwrap();
                        let rv = s.buffer_values_mut(rv).unwrap();
                        rv.iter_mut()
                            .enumerate()
                            .for_each(|(i, v)| *v = 0.5 + 0.1 * i as f32);
                    }
                }
                fused
                    .forward(&mut sa, &latent, &seeds, batch, points, mode, Par::Seq)
                    .unwrap();
                let lin = fused.linear;
                let mut z = vec![0.0; rows * C];
                lin.forward(&sb, &latent, &seeds, &mut z, batch, points, Par::Seq)
                    .unwrap();
                post.forward(&mut sb, &z, rows, mode, Par::Seq).unwrap();
                // The reference reads the parameters and running statistics before this pass.
                let (want, grads) = reference(&sb, &fused, &latent, &seeds, points, mode, &d_out);
                close64(&fused.out, &want, 1e-5, "output against f64");
                // The unfused pair rounds `z` (mean about 15, spread 0.1) to f32 before centring
                // it, which costs it about 1e-5 relative after normalising.
                close(&fused.out, &post.out, 1e-4, "output against unfused");
                close(sa.buffers(), sb.buffers(), 1e-5, "running statistics");

                let mut dl_a = vec![0.0; batch * LATENT];
                fused
                    .backward(&mut sa, &seeds, &d_out, Some(&mut dl_a), Par::Seq)
                    .unwrap();
                let (mut dz, mut scratch) = (Vec::new(), Vec::new());
                post.backward(&mut sb, &z, &d_out, &mut dz, &mut scratch, rows, Par::Seq)
                    .unwrap();
                let mut dl_b = vec![0.0; batch * LATENT];
                lin.backward(
                    &mut sb,
                    &latent,
                    &seeds,
                    &dz,
                    Some(&mut dl_b),
                    None,
                    batch,
                    points,
                    Par::Seq,
                )
                .unwrap();
                let l = fused.linear;
                let what = |n: &str| format!("{n} gradient ({mode:?}, seed dim {sd})");
                for (p, want, name) in [
                    (l.weight, &grads.weight, "weight"),
                    (l.bias.unwrap(), &grads.bias, "bias"),
                    (fused.bn.gamma, &grads.gamma, "gamma"),
                    (fused.bn.beta, &grads.beta, "beta"),
                ] {
                    close64(sa.grad(p).unwrap(), want, 1e-5, &what(name));
                    // The unfused pair sums f32 `dz` against a latent of about 20 whose common
                    // part cancels in exact arithmetic: it is the less accurate one here. The
                    // bias gradient is Σ dz, exactly 0 with batch statistics: the unfused
                    // pair's is its rounding alone.
                    if !(name == "bias" && mode == Mode::Train) {
                        close(sa.grad(p).unwrap(), sb.grad(p).unwrap(), 5e-3, &what(name));
                    }
                }
                close64(&dl_a, &grads.latent, 1e-5, &what("latent"));
                close(&dl_a, &dl_b, 5e-3, &what("latent"));
            }
        }
    }

    #[test]
    fn backward_needs_a_forward_and_shapes_are_checked() {
        let (mut store, mut layer, _) = setup(2);
        let err = layer
            .backward(&mut store, &[0.0; 4], &[0.0; 2 * C], None, Par::Seq)
            .unwrap_err();
        assert!(matches!(err, CompletionError::NoForward { .. }), "{err}");
        let err = layer
            .forward(
                &mut store,
                &[0.0; LATENT],
                &[0.0; 3],
                1,
                2,
                Mode::Train,
                Par::Seq,
            )
            .unwrap_err();
        assert!(err.to_string().contains("seeds"), "{err}");
        let err = layer
            .forward(
                &mut store,
                &[0.0; LATENT],
                &[0.0; 2],
                1,
                1,
                Mode::Train,
                Par::Seq,
            )
            .unwrap_err();
        assert!(err.to_string().contains("more than 1 row"), "{err}");
        layer
            .forward(
                &mut store,
                &[0.5; LATENT],
                &[0.25; 4],
                1,
                2,
                Mode::Train,
                Par::Seq,
            )
            .unwrap();
        let err = layer
            .backward(&mut store, &[0.25; 4], &[0.0; C], None, Par::Seq)
            .unwrap_err();
        assert!(err.to_string().contains("d_out"), "{err}");
    }
}
