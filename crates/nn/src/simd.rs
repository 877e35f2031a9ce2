//! Vector kernels for the few element-wise loops that are compute-bound (the attention
//! softmax), compiled for AVX-512 and AVX2+FMA as well as the baseline target and chosen at
//! run time, since a portable build only gets SSE2.
//!
//! The portable kernels are plain loops the compiler vectorises; they use only correctly
//! rounded operations (add, multiply, fused multiply-add via `mul_add`, compare, integer bit
//! tricks), so a value computed by the vector body and by the scalar tail is the same bit
//! pattern. Where AVX-512 is present the softmax kernels instead run on explicit 16-lane
//! registers (partial vectors masked) with an `exp` built on `vrndscaleps`/`vscalefps`, which
//! needs about a quarter fewer operations than the portable bit tricks. Every softmax function
//! makes the same choice on a given CPU, so recomputing a softmax in the backward pass
//! reproduces the forward pass exactly either way.

/// Defines a function three times (AVX-512, AVX2+FMA, baseline) and dispatches on the CPU.
/// Helpers the body calls must be `#[inline(always)]` so they are compiled with its features.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,fma")]
                fn avx512($($arg: $ty),*) $body
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) $body
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the running CPU supports the features `avx512` was compiled for.
                    unsafe { avx512($($arg),*) };
                    return;
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above, for AVX2 and FMA.
                    unsafe { avx2($($arg),*) };
                    return;
                }
            }
            #[inline(always)]
            fn baseline($($arg: $ty),*) $body
            baseline($($arg),*)
        }
    };
}

/// Lanes of the independent accumulators used in reductions (one AVX-512 register).
const LANES: usize = 16;

/// `e^x` to about 2 ulp, NaN in ⇒ NaN out, saturating near the ends of f32's range
/// (`x < −87` gives ≈ 1.6e−38 instead of a subnormal, `x > 88` gives ≈ 1.7e38).
///
/// Written with `mul_add`, which is one instruction wherever FMA exists (the AVX2 and AVX-512
/// builds, aarch64) and a correctly rounded library call on the x86 baseline — slow there but
/// the same value, so every build computes the same function.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    // Cody–Waite reduction x = n·ln2 + f with |f| ≤ ln2/2, Cephes' degree-5 minimax
    // polynomial for (e^f − 1 − f)/f², and 2ⁿ assembled in the exponent bits.
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding 1.5·2²³ rounds any |t| < 2²² to an integer, which then sits in the low mantissa
    // bits of the sum.
    const ROUND: f32 = 12_582_912.0;
    let x = if x < -87.0 { -87.0 } else { x };
    let x = if x > 88.0 { 88.0 } else { x };
    let r = x.mul_add(LOG2E, ROUND);
    let n = r - ROUND;
    let f = n.mul_add(-LN2_LO, n.mul_add(-LN2_HI, x));
    let p = 1.987_569_2e-4f32;
    let p = p.mul_add(f, 1.398_199_9e-3);
    let p = p.mul_add(f, 8.333_452e-3);
    let p = p.mul_add(f, 4.166_579_6e-2);
    let p = p.mul_add(f, 1.666_666_5e-1);
    let p = p.mul_add(f, 0.5);
    let e = p.mul_add(f * f, f) + 1.0;
    let bits = (r.to_bits() as i32 - ROUND.to_bits() as i32 + 127) << 23;
    e * f32::from_bits(bits as u32)
}

/// `Σ term(i)` for `i < len` with `LANES` independent partial sums, added together at the end:
/// one running sum is a chain of dependent adds the compiler must keep in order, while
/// independent lanes vectorise. A fixed order, so the same inputs give the same bits.
#[inline(always)]
pub(crate) fn lane_sum(len: usize, term: impl Fn(usize) -> f32) -> f32 {
    let mut acc = [0.0f32; LANES];
    let full = len / LANES * LANES;
    for i in (0..full).step_by(LANES) {
        for (j, a) in acc.iter_mut().enumerate() {
            *a += term(i + j);
        }
    }
    let mut tail = 0.0f32;
    for i in full..len {
        tail += term(i);
    }
    acc.iter().sum::<f32>() + tail
}

/// Largest element (−∞ for an empty slice; NaNs are skipped here and surface through `exp`).
#[inline(always)]
fn max_of(row: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for c in &mut chunks {
        for j in 0..LANES {
            acc[j] = if c[j] > acc[j] { c[j] } else { acc[j] };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for &v in acc.iter().chain(chunks.remainder()) {
        m = if v > m { v } else { m };
    }
    m
}

/// Replaces each element by `exp(v − m)` and returns their sum.
#[inline(always)]
fn exp_shifted_sum(row: &mut [f32], m: f32) -> f32 {
    let mut acc = [0.0f32; LANES];
    let mut chunks = row.chunks_exact_mut(LANES);
    for c in &mut chunks {
        for j in 0..LANES {
            let e = exp(c[j] - m);
            c[j] = e;
            acc[j] += e;
        }
    }
    let mut tail = 0.0f32;
    for v in chunks.into_remainder() {
        *v = exp(*v - m);
        tail += *v;
    }
    acc.iter().sum::<f32>() + tail
}

multiversion! {
    /// Row-wise softmax of `s` (`rows` rows of `n` floats, `ld` apart, in place), recording each row's maximum and the
    /// reciprocal of its sum of exponentials so that the backward pass can recompute it.
    fn softmax_rows_portable(s: &mut [f32], n: usize, ld: usize, row_max: &mut [f32], row_inv_sum: &mut [f32]) {
        for ((row, m_out), inv_out) in s.chunks_mut(ld).zip(row_max.iter_mut()).zip(row_inv_sum.iter_mut()) {
            let row = &mut row[..n];
            let m = max_of(row);
            let inv = 1.0 / exp_shifted_sum(row, m);
            for v in row.iter_mut() {
                *v *= inv;
            }
            *m_out = m;
            *inv_out = inv;
        }
    }
}

multiversion! {
    /// The numerators of a row-wise softmax: `s ← exp(s − max)` in place, `row_inv_sum ←
    /// 1/Σ exp(s − max)`, the division left to the caller (inference scales the `d_head`-wide
    /// output rows instead of the `n`-wide probability rows: one pass over `s` fewer).
    fn softmax_rows_unnormalized_portable(s: &mut [f32], n: usize, ld: usize, row_inv_sum: &mut [f32]) {
        for (row, inv_out) in s.chunks_mut(ld).zip(row_inv_sum.iter_mut()) {
            let row = &mut row[..n];
            let m = max_of(row);
            *inv_out = 1.0 / exp_shifted_sum(row, m);
        }
    }
}

multiversion! {
    /// The numerators of a row-wise softmax whose row maxima are already known:
    /// `s ← exp(s − row_max)` in place, `row_inv_sum ← 1/Σ exp(s − row_max)`.
    fn exp_rows_given_max_portable(s: &mut [f32], n: usize, ld: usize, row_max: &[f32], row_inv_sum: &mut [f32]) {
        for ((row, &m), inv_out) in s.chunks_mut(ld).zip(row_max).zip(row_inv_sum.iter_mut()) {
            *inv_out = 1.0 / exp_shifted_sum(&mut row[..n], m);
        }
    }
}

multiversion! {
    /// Recomputes the softmax of `s` (`[rows, n]`, in place) from the recorded statistics,
    /// bit-identical to [`softmax_rows`].
    fn softmax_rows_recompute_portable(s: &mut [f32], n: usize, ld: usize, row_max: &[f32], row_inv_sum: &[f32]) {
        for ((row, &m), &inv) in s.chunks_mut(ld).zip(row_max).zip(row_inv_sum) {
            for v in row[..n].iter_mut() {
                *v = exp(*v - m) * inv;
            }
        }
    }
}

multiversion! {
    /// Softmax backward: `dp ← p ∘ (dp − δ)` row-wise, where `δ_i = Σ_j p_ij dp_ij`
    /// is given as `row_dot` (computed from the output as `Σ dO ∘ O`).
    pub(crate) fn softmax_rows_backward(dp: &mut [f32], p: &[f32], n: usize, ld: usize, row_dot: &[f32]) {
        for ((g, pr), &d) in dp.chunks_mut(ld).zip(p.chunks(ld)).zip(row_dot) {
            for (gv, &pv) in g[..n].iter_mut().zip(&pr[..n]) {
                *gv = pv * (*gv - d);
            }
        }
    }
}

/// `act(x·scale + shift)` with `scale`/`shift` per channel, in place.
#[inline(always)]
fn affine_act_row(row: &mut [f32], scale: &[f32], shift: &[f32], act: crate::EpilogueActivation) {
    use crate::EpilogueActivation as A;
    let it = row.iter_mut().zip(scale).zip(shift);
    match act {
        // `if y > 0 { y } else { 0 }`, not `max`: NaN becomes 0, as in `relu_in_place`.
        A::Relu => it.for_each(|((v, &s), &t)| {
            let y = *v * s + t;
            *v = if y > 0.0 { y } else { 0.0 };
        }),
        A::Tanh => it.for_each(|((v, &s), &t)| *v = (*v * s + t).tanh()),
        A::Identity => it.for_each(|((v, &s), &t)| *v = *v * s + t),
    }
}

/// `max[c] = max(max[c], row[c])`, a NaN winning.
#[inline(always)]
fn max_into_row(max: &mut [f32], row: &[f32]) {
    for (m, &v) in max.iter_mut().zip(row) {
        if v > *m || (v.is_nan() && !m.is_nan()) {
            *m = v;
        }
    }
}

multiversion! {
    /// An inference epilogue over every `scale.len()`-wide row of `x`, in place.
    pub(crate) fn affine_act_rows(x: &mut [f32], scale: &[f32], shift: &[f32], act: crate::EpilogueActivation) {
        for row in x.chunks_exact_mut(scale.len().max(1)) {
            affine_act_row(row, scale, shift, act);
        }
    }
}

multiversion! {
    /// [`affine_act_rows`], then every row folded into the column maxima `max`.
    pub(crate) fn affine_act_rows_max(x: &mut [f32], scale: &[f32], shift: &[f32], act: crate::EpilogueActivation, max: &mut [f32]) {
        for row in x.chunks_exact_mut(scale.len().max(1)) {
            affine_act_row(row, scale, shift, act);
            max_into_row(max, row);
        }
    }
}

multiversion! {
    /// `max[c] = max(max[c], row[c])`, a NaN winning.
    pub(crate) fn max_into(max: &mut [f32], row: &[f32]) {
        max_into_row(max, row);
    }
}

multiversion! {
    /// Adds `bias` to each `c`-wide row of `z` (in place), then folds the rows, whose point
    /// indices start at `idx0`, into the per-channel maxima and minima and where they are
    /// (strict comparisons: the first point wins ties and a NaN never wins); with a non-empty
    /// `mean`, adds `Σ (z − mean)²` per channel into `sq` (f32: callers keep blocks short).
    pub(crate) fn fold_extremes_rows(z: &mut [f32], bias: &[f32], idx0: u32, ext: &mut crate::ChannelExtremes<'_>, mean: &[f32], sq: &mut [f32]) {
        let c = bias.len().max(1);
        for (k, row) in z.chunks_exact_mut(c).enumerate() {
            let idx = idx0 + k as u32;
            row.iter_mut().zip(bias).for_each(|(v, &b)| *v += b);
            let it = row.iter().zip(ext.max.iter_mut()).zip(ext.argmax.iter_mut());
            for ((&v, m), a) in it {
                if v > *m {
                    *m = v;
                    *a = idx;
                }
            }
            let it = row.iter().zip(ext.min.iter_mut()).zip(ext.argmin.iter_mut());
            for ((&v, m), a) in it {
                if v < *m {
                    *m = v;
                    *a = idx;
                }
            }
            if !mean.is_empty() {
                for ((s, &v), &m) in sq.iter_mut().zip(&*row).zip(mean) {
                    *s += (v - m) * (v - m);
                }
            }
        }
    }
}

/// Where a block of rows of the per-point kernels below sits: its first row `row0` in a buffer
/// of clouds of `points` rows, `c_out` output and `cl` local channels wide.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RowSpan {
    pub(crate) row0: usize,
    pub(crate) points: usize,
    pub(crate) c_out: usize,
    pub(crate) cl: usize,
}

multiversion! {
    /// The per-point half of a broadcast-concat product with a narrow local input: row `i` of
    /// `out` (`c_out` wide, global row `row0 + i`) becomes its cloud's row of `g` plus
    /// `Σ_j local[i, j] · wl_t[j]`, where `wl_t` is `[cl, c_out]` (the local weight columns
    /// transposed) and a cloud has `points` rows; then a ReLU if `relu`. A `k = cl` matrix
    /// product would stream the output once per column of depth and pay faer's packing for a
    /// depth of two.
    pub(crate) fn broadcast_plus_local_rows(out: &mut [f32], g: &[f32], local: &[f32], wl_t: &[f32], rows: RowSpan, relu: bool) {
        let RowSpan { row0, points, c_out, cl } = rows;
        let (c, points) = (c_out.max(1), points.max(1));
        for (i, orow) in out.chunks_exact_mut(c).enumerate() {
            let b = (row0 + i) / points;
            orow.copy_from_slice(&g[b * c..(b + 1) * c]);
            for (j, &l) in local[i * cl..(i + 1) * cl].iter().enumerate() {
                for (o, &w) in orow.iter_mut().zip(&wl_t[j * c..(j + 1) * c]) {
                    *o += l * w;
                }
            }
            if relu {
                // `if y > 0 { y } else { 0 }`, not `max`: NaN becomes 0, as in `relu_in_place`.
                orow.iter_mut().for_each(|v| *v = if *v > 0.0 { *v } else { 0.0 });
            }
        }
    }
}

multiversion! {
    /// One block of `w` columns (from column `c0`) of the backward pass that
    /// [`broadcast_plus_local_rows`] needs: adds each cloud's column sums of `dout` (`[rows,
    /// c_out]`, clouds of `points` rows) into `sums [batch, w]` and `Σ_r dout[r, c]·local[r, j]`
    /// into `wsum [cl, w]`, in row order, in one pass over `dout`. With a non-empty `mask` (the
    /// same shape as `dout`: a ReLU's output) only entries whose mask is positive count.
    pub(crate) fn point_sums_and_local_products(sums: &mut [f32], wsum: &mut [f32], dout: &[f32], mask: &[f32], local: &[f32], cols: (usize, usize), rows: RowSpan) {
        let (c0, w) = cols;
        let RowSpan { c_out, cl, points, .. } = rows;
        let rows = dout.len() / c_out.max(1);
        let points = points.max(1);
        let mut masked = vec![0.0f32; if mask.is_empty() { 0 } else { w }];
        for r in 0..rows {
            let span = r * c_out + c0..r * c_out + c0 + w;
            let row = if mask.is_empty() {
                &dout[span]
            } else {
                for ((m, &g), &y) in masked.iter_mut().zip(&dout[span.clone()]).zip(&mask[span]) {
                    *m = if y > 0.0 { g } else { 0.0 };
                }
                &masked[..]
            };
            let b = r / points;
            for (a, &v) in sums[b * w..(b + 1) * w].iter_mut().zip(row) {
                *a += v;
            }
            for (j, &l) in local[r * cl..(r + 1) * cl].iter().enumerate() {
                for (a, &v) in wsum[j * w..(j + 1) * w].iter_mut().zip(row) {
                    *a += v * l;
                }
            }
        }
    }
}

/// Whether the AVX-512 softmax kernels run on this CPU. Every softmax function below makes the
/// same choice, so a forward pass and its recomputation always use the same `exp`.
#[cfg(target_arch = "x86_64")]
fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// Row-wise softmax of `s` (`rows` rows of `n` floats, `ld` apart, in place), recording each
/// row's maximum and the reciprocal of its sum of exponentials so that the backward pass can
/// recompute it.
pub(crate) fn softmax_rows(
    s: &mut [f32],
    n: usize,
    ld: usize,
    row_max: &mut [f32],
    row_inv_sum: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: AVX-512F is present.
        return unsafe { avx512::softmax_rows(s, n, ld, row_max, row_inv_sum) };
    }
    softmax_rows_portable(s, n, ld, row_max, row_inv_sum)
}

/// The numerators of a row-wise softmax: `s ← exp(s − max)` in place, `row_inv_sum ←
/// 1/Σ exp(s − max)`, the division left to the caller.
pub(crate) fn softmax_rows_unnormalized(
    s: &mut [f32],
    n: usize,
    ld: usize,
    row_inv_sum: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: AVX-512F is present.
        return unsafe { avx512::softmax_rows_unnormalized(s, n, ld, row_inv_sum) };
    }
    softmax_rows_unnormalized_portable(s, n, ld, row_inv_sum)
}

/// [`softmax_rows_unnormalized`] with the row maxima already known.
pub(crate) fn exp_rows_given_max(
    s: &mut [f32],
    n: usize,
    ld: usize,
    row_max: &[f32],
    row_inv_sum: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: AVX-512F is present.
        return unsafe { avx512::exp_rows_given_max(s, n, ld, row_max, row_inv_sum) };
    }
    exp_rows_given_max_portable(s, n, ld, row_max, row_inv_sum)
}

/// Recomputes the softmax of `s` from the recorded statistics, bit-identical to
/// [`softmax_rows`] (and to [`exp_rows_given_max`]'s numerators times the inverse sum).
pub(crate) fn softmax_rows_recompute(
    s: &mut [f32],
    n: usize,
    ld: usize,
    row_max: &[f32],
    row_inv_sum: &[f32],
) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: AVX-512F is present.
        return unsafe { avx512::softmax_rows_recompute(s, n, ld, row_max, row_inv_sum) };
    }
    softmax_rows_recompute_portable(s, n, ld, row_max, row_inv_sum)
}

/// The softmax kernels on 16-lane registers, partial last vectors masked, with an `exp` built
/// from `vrndscaleps` and `vscalefps` and a degree-6 polynomial in Horner form (14 operations
/// a vector against about 19 for the portable one's bit tricks).
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    use std::arch::x86_64::*;

    /// Lanes of the last, partial vector of a row `len` long starting at a multiple of 16.
    pub(crate) fn tail_mask(len: usize) -> __mmask16 {
        if len >= 16 {
            0xffff
        } else {
            ((1u32 << len) - 1) as __mmask16
        }
    }

    /// `e^x` in each lane for the softmax's `x = s − max ≤ 0`, within 1.5e-7 relative (the
    /// test measures 8e-8); NaN stays NaN and `x < −87` gives `e^−87`, as the portable
    /// [`super::exp`].
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(crate) fn exp16(x: __m512) -> __m512 {
        // vmaxps returns its second operand when either is NaN: the clamp keeps NaNs.
        let x = _mm512_max_ps(_mm512_set1_ps(-87.0), x);
        let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::LOG2_E)),
        );
        let f = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693_359_4), x);
        let f = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.121_944_4e-4), f);
        // e^f on |f| ≤ ln2/2 as 1 + f·P(f), P of degree 5 fitted for relative error (Lawson
        // iterations on Chebyshev nodes: 2e-9 in exact arithmetic, 1e-7 evaluated in f32).
        let mut p = _mm512_set1_ps(1.384_365_1e-3);
        for c in [
            8.374_155_5e-3,
            4.166_8e-2,
            1.666_643_2e-1,
            0.499_999_94,
            1.0,
        ] {
            p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(c));
        }
        _mm512_scalef_ps(_mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0)), n)
    }

    /// `row ← exp(row − m)`, returning the sum.
    #[target_feature(enable = "avx512f")]
    unsafe fn exp_shifted_sum(row: &mut [f32], m: f32) -> f32 {
        let mv = _mm512_set1_ps(m);
        let mut acc = _mm512_setzero_ps();
        let mut chunks = row.chunks_exact_mut(16);
        for c in &mut chunks {
            // SAFETY: `c` is 16 floats.
            unsafe {
                let e = exp16(_mm512_sub_ps(_mm512_loadu_ps(c.as_ptr()), mv));
                _mm512_storeu_ps(c.as_mut_ptr(), e);
                acc = _mm512_add_ps(acc, e);
            }
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let k = tail_mask(rest.len());
            // SAFETY: the mask covers exactly the `rest.len() < 16` floats.
            unsafe {
                let x = _mm512_maskz_loadu_ps(k, rest.as_ptr());
                let e = exp16(_mm512_sub_ps(x, mv));
                _mm512_mask_storeu_ps(rest.as_mut_ptr(), k, e);
                acc = _mm512_mask_add_ps(acc, k, acc, e);
            }
        }
        _mm512_reduce_add_ps(acc)
    }

    /// Largest element, NaNs skipped (they surface through `exp`).
    #[target_feature(enable = "avx512f")]
    unsafe fn max_of(row: &[f32]) -> f32 {
        let mut acc = _mm512_set1_ps(f32::NEG_INFINITY);
        let mut chunks = row.chunks_exact(16);
        for c in &mut chunks {
            // SAFETY: `c` is 16 floats.
            acc = _mm512_max_ps(unsafe { _mm512_loadu_ps(c.as_ptr()) }, acc);
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let k = tail_mask(rest.len());
            // SAFETY: the mask covers exactly the remaining floats.
            let x = unsafe { _mm512_maskz_loadu_ps(k, rest.as_ptr()) };
            acc = _mm512_mask_max_ps(acc, k, x, acc);
        }
        _mm512_reduce_max_ps(acc)
    }

    /// `row ← exp(row − m)·inv`.
    #[target_feature(enable = "avx512f")]
    unsafe fn exp_scaled(row: &mut [f32], m: f32, inv: f32) {
        let (mv, iv) = (_mm512_set1_ps(m), _mm512_set1_ps(inv));
        let mut chunks = row.chunks_exact_mut(16);
        for c in &mut chunks {
            // SAFETY: `c` is 16 floats.
            unsafe {
                let e = exp16(_mm512_sub_ps(_mm512_loadu_ps(c.as_ptr()), mv));
                _mm512_storeu_ps(c.as_mut_ptr(), _mm512_mul_ps(e, iv));
            }
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let k = tail_mask(rest.len());
            // SAFETY: the mask covers exactly the remaining floats.
            unsafe {
                let e = exp16(_mm512_sub_ps(_mm512_maskz_loadu_ps(k, rest.as_ptr()), mv));
                _mm512_mask_storeu_ps(rest.as_mut_ptr(), k, _mm512_mul_ps(e, iv));
            }
        }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn softmax_rows(
        s: &mut [f32],
        n: usize,
        ld: usize,
        row_max: &mut [f32],
        row_inv_sum: &mut [f32],
    ) {
        for ((row, m_out), inv_out) in s
            .chunks_mut(ld)
            .zip(row_max.iter_mut())
            .zip(row_inv_sum.iter_mut())
        {
            let row = &mut row[..n];
            // SAFETY: AVX-512F is present (this function's contract).
            unsafe {
                let m = max_of(row);
                let inv = 1.0 / exp_shifted_sum(row, m);
                scale(row, inv);
                *m_out = m;
                *inv_out = inv;
            }
        }
    }

    /// `row ← row·inv` (the normalisation after [`exp_shifted_sum`]).
    #[target_feature(enable = "avx512f")]
    unsafe fn scale(row: &mut [f32], inv: f32) {
        for v in row.iter_mut() {
            *v *= inv;
        }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn softmax_rows_unnormalized(
        s: &mut [f32],
        n: usize,
        ld: usize,
        row_inv_sum: &mut [f32],
    ) {
        for (row, inv_out) in s.chunks_mut(ld).zip(row_inv_sum.iter_mut()) {
            let row = &mut row[..n];
            // SAFETY: AVX-512F is present (this function's contract).
            unsafe {
                let m = max_of(row);
                *inv_out = 1.0 / exp_shifted_sum(row, m);
            }
        }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn exp_rows_given_max(
        s: &mut [f32],
        n: usize,
        ld: usize,
        row_max: &[f32],
        row_inv_sum: &mut [f32],
    ) {
        for ((row, &m), inv_out) in s.chunks_mut(ld).zip(row_max).zip(row_inv_sum.iter_mut()) {
            // SAFETY: AVX-512F is present (this function's contract).
            *inv_out = 1.0 / unsafe { exp_shifted_sum(&mut row[..n], m) };
        }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn softmax_rows_recompute(
        s: &mut [f32],
        n: usize,
        ld: usize,
        row_max: &[f32],
        row_inv_sum: &[f32],
    ) {
        for ((row, &m), &inv) in s.chunks_mut(ld).zip(row_max).zip(row_inv_sum) {
            // SAFETY: AVX-512F is present (this function's contract).
            unsafe { exp_scaled(&mut row[..n], m, inv) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate_over_the_softmax_range() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let want = (x as f64).exp();
            let got = exp(x) as f64;
            worst = worst.max(((got - want) / want).abs());
            x += 0.00731;
        }
        assert!(worst < 4e-7, "worst relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(f32::NAN).is_nan());
        assert!(exp(f32::NEG_INFINITY) < 2e-38);
    }

    /// The AVX-512 `exp` over the softmax's range, against f64, and its ends.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_exp_is_accurate_over_the_softmax_range() {
        use std::arch::x86_64::*;
        if !avx512() {
            eprintln!("no AVX-512 here: the vector exp is not used");
            return;
        }
        let run = |xs: &[f32; 16]| -> [f32; 16] {
            let mut out = [0.0f32; 16];
            // SAFETY: AVX-512F is present; both arrays are 16 floats.
            unsafe {
                #[target_feature(enable = "avx512f")]
                unsafe fn go(xs: &[f32; 16], out: &mut [f32; 16]) {
                    // SAFETY: 16 floats each.
                    unsafe {
                        _mm512_storeu_ps(
                            out.as_mut_ptr(),
                            avx512::exp16(_mm512_loadu_ps(xs.as_ptr())),
                        )
                    }
                }
                go(xs, &mut out);
            }
            out
        };
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x <= 0.0 {
            let xs: [f32; 16] = std::array::from_fn(|i| (x + i as f32 * 0.000_37).min(0.0));
            for (&xi, &got) in xs.iter().zip(&run(&xs)) {
                let want = (xi as f64).exp();
                worst = worst.max(((got as f64 - want) / want).abs());
            }
            x += 0.0173;
        }
        eprintln!("vector exp: worst relative error {worst:.2e}");
        assert!(worst < 1.5e-7, "worst relative error {worst}");
        let ends = run(&[
            0.0,
            f32::NAN,
            f32::NEG_INFINITY,
            -1e30,
            -87.0,
            -0.5,
            -1.0,
            -2.0,
            -3.0,
            -4.0,
            -5.0,
            -6.0,
            -7.0,
            -8.0,
            -9.0,
            -10.0,
        ]);
        assert_eq!(ends[0], 1.0);
        assert!(ends[1].is_nan());
        assert!(ends[2] > 0.0 && ends[2] < 2e-38 && ends[3] == ends[2]);
    }

    #[test]
    fn softmax_matches_f64_and_recompute_is_bit_identical() {
        let n = 37;
        let rows = 3;
        let s0: Vec<f32> = (0..rows * n)
            .map(|i| ((i * 7919) % 101) as f32 * 0.13 - 6.0)
            .collect();
        let mut s = s0.clone();
        let (mut m, mut inv) = (vec![0.0; rows], vec![0.0; rows]);
        softmax_rows(&mut s, n, n, &mut m, &mut inv);
        for r in 0..rows {
            let row = &s0[r * n..(r + 1) * n];
            let mx = row.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b as f64));
            let z: f64 = row.iter().map(|&v| (v as f64 - mx).exp()).sum();
            for j in 0..n {
                let want = (row[j] as f64 - mx).exp() / z;
                assert!((s[r * n + j] as f64 - want).abs() < 1e-6 * want.max(1e-3));
            }
        }
        let mut again = s0.clone();
        softmax_rows_recompute(&mut again, n, n, &m, &inv);
        assert_eq!(
            again.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            s.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
}
