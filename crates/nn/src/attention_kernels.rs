//! The three matrix-product shapes inside attention, for heads 16 or 32 channels wide, as
//! AVX-512 register-tiled loops.
//!
//! Why not faer: with `d_head` = 16 the score product `q·kᵀ` has depth 16 and the value
//! product `p·v` has 16 output columns. faer tiles the first with its depth too short to
//! amortise packing and the second with its 16×4 micro-kernel, whose four accumulators leave
//! the FMA units waiting on latency: the whole forward attention core, softmax included, ran
//! at about 81 GF/s on two cores, 30 % of their FMA peak (`cargo bench -p transsc-nn --bench
//! layers -- attention_core`; docs/PERFORMANCE.md, session 7). Here a head row is exactly one (or two) 512-bit registers, so each shape gets a tile of
//! 16 independent accumulators that stays in registers for the whole depth and needs no packing.
//!
//! Each kernel is sequential and sums in a fixed order, so results depend only on the inputs,
//! never on threads; the forward and the backward pass call the same score kernel and so
//! recompute identical probabilities. [`HeadKernels::new`] returns `None` (and callers use faer)
//! on CPUs without AVX-512 or for other head widths.

#[cfg(target_arch = "x86_64")]
use crate::simd::avx512::{exp16, tail_mask};
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// The AVX-512 attention products for one head width (`16 · vectors` channels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct HeadKernels {
    vectors: usize,
}

impl HeadKernels {
    /// Kernels for `d_head` channels, when this CPU has AVX-512 and `d_head` is 16 or 32.
    pub(crate) fn new(d_head: usize) -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        {
            if (d_head == 16 || d_head == 32) && std::arch::is_x86_feature_detected!("avx512f") {
                return Some(HeadKernels {
                    vectors: d_head / 16,
                });
            }
        }
        let _ = d_head;
        None
    }

    fn d_head(self) -> usize {
        16 * self.vectors
    }

    /// `s[rows, n] = a[rows, d_head] · bt[d_head, n]` (`bt` is the right operand transposed,
    /// so each of its rows is `n` contiguous keys; callers fold a scale into it when they
    /// transpose). `s` and `bt` are [`Rows`].
    ///
    /// With `row_max`, each row's maximum over its `n` scores is also folded into
    /// `row_max[row]` (start it at −∞); NaN scores are skipped.
    pub(crate) fn scores(
        self,
        s: Rows<&mut [f32]>,
        a: &[f32],
        bt: Rows<&[f32]>,
        row_max: Option<&mut [f32]>,
    ) {
        let dh = self.d_head();
        let (rows, n) = (s.rows(), s.n);
        assert!(a.len() == rows * dh && bt.rows() == dh && bt.n == n);
        if let Some(m) = &row_max {
            assert!(m.len() == rows);
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `new` checked AVX-512F; the shapes were asserted above (and by `Rows`) and
        // every access below stays inside them.
        unsafe {
            let (sp, ap, bp) = (s.data.as_mut_ptr(), a.as_ptr(), bt.data.as_ptr());
            let sh = Shape {
                n,
                lda: s.ld,
                ldb: bt.ld,
            };
            match self.vectors {
                1 => scores_avx512::<16>(sp, ap, bp, rows, sh, row_max, Fused::None),
                _ => scores_avx512::<32>(sp, ap, bp, rows, sh, row_max, Fused::None),
            }
        }
    }

    /// `p = exp(a·btᵀ − max)·inv` row-wise (one maximum and one reciprocal sum per row): the
    /// attention backward's recomputed probabilities, the exponential applied to each tile
    /// while it is in registers. The same values, bit for bit, as [`scores`](Self::scores)
    /// followed by `simd::softmax_rows_recompute`, hence as the forward pass's.
    pub(crate) fn scores_softmax(
        self,
        p: Rows<&mut [f32]>,
        a: &[f32],
        bt: Rows<&[f32]>,
        row_max: &[f32],
        row_inv_sum: &[f32],
    ) {
        let dh = self.d_head();
        let (rows, n) = (p.rows(), p.n);
        assert!(a.len() == rows * dh && bt.rows() == dh && bt.n == n);
        assert!(row_max.len() == rows && row_inv_sum.len() == rows);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `new` checked AVX-512F; the shapes were asserted above, so the statistics
        // cover every row, as `s` and `bt` do in `scores`.
        unsafe {
            let (sp, ap, bp) = (p.data.as_mut_ptr(), a.as_ptr(), bt.data.as_ptr());
            let sh = Shape {
                n,
                lda: p.ld,
                ldb: bt.ld,
            };
            let fused = Fused::Softmax(row_max.as_ptr(), row_inv_sum.as_ptr());
            match self.vectors {
                1 => scores_avx512::<16>(sp, ap, bp, rows, sh, None, fused),
                _ => scores_avx512::<32>(sp, ap, bp, rows, sh, None, fused),
            }
        }
    }

    /// `ds = p ∘ (a·btᵀ − δ)` row-wise (`δ` one value per row): the score product of the
    /// attention backward (`dP = dO·Vᵀ`) with the softmax backward applied to each tile while
    /// it is in registers, so `dP` never makes a trip through memory. The same values, bit for
    /// bit, as [`scores`](Self::scores) followed by `simd::softmax_rows_backward`.
    pub(crate) fn scores_softmax_grad(
        self,
        ds: Rows<&mut [f32]>,
        a: &[f32],
        bt: Rows<&[f32]>,
        p: Rows<&[f32]>,
        delta: &[f32],
    ) {
        let dh = self.d_head();
        let (rows, n) = (ds.rows(), ds.n);
        assert!(a.len() == rows * dh && bt.rows() == dh && bt.n == n);
        assert!(p.n == n && p.rows() == rows && delta.len() == rows);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `new` checked AVX-512F; the shapes were asserted above, so `p` and `delta`
        // cover every row and key the kernel reads, as `s` and `bt` do in `scores`.
        unsafe {
            let (sp, ap, bp) = (ds.data.as_mut_ptr(), a.as_ptr(), bt.data.as_ptr());
            let sh = Shape {
                n,
                lda: ds.ld,
                ldb: bt.ld,
            };
            let grad = Fused::Grad(p.data.as_ptr(), p.ld, delta.as_ptr());
            match self.vectors {
                1 => scores_avx512::<16>(sp, ap, bp, rows, sh, None, grad),
                _ => scores_avx512::<32>(sp, ap, bp, rows, sh, None, grad),
            }
        }
    }

    /// `c[rows, d_head] = alpha · p[rows, n] · v[n, d_head]`, or `c += …` when `accumulate`.
    pub(crate) fn weighted_values(
        self,
        c: &mut [f32],
        p: Rows<&[f32]>,
        v: &[f32],
        alpha: f32,
        accumulate: bool,
    ) {
        let dh = self.d_head();
        let (rows, n) = (p.rows(), p.n);
        assert!(c.len() == rows * dh && v.len() == n * dh);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in `scores`.
        unsafe {
            let (c, v, ld) = (c.as_mut_ptr(), v.as_ptr(), p.ld);
            let p = p.data.as_ptr();
            match self.vectors {
                1 => weighted_values_avx512::<1>(c, p, v, rows, n, ld, alpha, accumulate),
                _ => weighted_values_avx512::<2>(c, p, v, rows, n, ld, alpha, accumulate),
            }
        }
    }

    /// `c[d_head, n] += alpha · a[rows, d_head]ᵀ · p[rows, n]`.
    pub(crate) fn transposed_times(
        self,
        c: Rows<&mut [f32]>,
        a: &[f32],
        p: Rows<&[f32]>,
        alpha: f32,
    ) {
        let dh = self.d_head();
        let (rows, n) = (p.rows(), p.n);
        assert!(c.rows() == dh && c.n == n && a.len() == rows * dh);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in `scores`.
        unsafe {
            let sh = Shape {
                n,
                lda: c.ld,
                ldb: p.ld,
            };
            let (cp, ap, pp) = (c.data.as_mut_ptr(), a.as_ptr(), p.data.as_ptr());
            transposed_times_avx512(cp, ap, pp, rows, sh, dh, alpha)
        }
    }
}

/// The row stride of attention's score scratch: [`padded_stride`] where the kernels run, the
/// plain `n` faer expects otherwise.
pub(crate) fn scratch_stride(kernels: Option<HeadKernels>, n: usize) -> usize {
    if kernels.is_some() {
        padded_stride(n)
    } else {
        n
    }
}

/// Row stride of the scratch matrices the kernels read and write: rows of `n` floats padded so
/// that consecutive rows do not start a multiple of 4 KiB apart. At 2048 points an unpadded row
/// is 8 KiB, so the 16 rows of a transposed head, or the rows of a score tile, all fall in one
/// L1 set and evict each other.
pub(crate) fn padded_stride(n: usize) -> usize {
    n.div_ceil(16) * 16 + 16
}

/// A row-major matrix of `n` columns whose rows start `ld` floats apart (`ld ≥ n`).
#[derive(Debug)]
pub(crate) struct Rows<S> {
    pub(crate) data: S,
    pub(crate) n: usize,
    pub(crate) ld: usize,
}

impl<S: AsRef<[f32]>> Rows<S> {
    /// Wraps `data` as rows `ld` apart; it must hold whole rows (the last may stop at `n`).
    pub(crate) fn new(data: S, n: usize, ld: usize) -> Self {
        let len = data.as_ref().len();
        assert!(n >= 1 && ld >= n && (len % ld == 0 || len % ld == n));
        Rows { data, n, ld }
    }

    pub(crate) fn rows(&self) -> usize {
        self.data.as_ref().len().div_ceil(self.ld)
    }
}

/// Columns and the two operands' row strides.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Shape {
    n: usize,
    lda: usize,
    ldb: usize,
}

/// `dst[d, n] = scale · src[n, d]ᵀ`, `dst`'s rows `ld` apart.
pub(crate) fn transpose_into(
    dst: &mut [f32],
    ld: usize,
    src: &[f32],
    (n, d): (usize, usize),
    scale: f32,
) {
    for (j, row) in src.chunks_exact(d).take(n).enumerate() {
        for (c, &x) in row.iter().enumerate() {
            dst[c * ld + j] = x * scale;
        }
    }
}

/// `dst[n, d] += src[d, n]ᵀ`, `src`'s rows `ld` apart.
pub(crate) fn add_transposed(dst: &mut [f32], src: &[f32], ld: usize, n: usize, d: usize) {
    for (j, row) in dst.chunks_exact_mut(d).take(n).enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x += src[c * ld + j];
        }
    }
}

/// One `R`-row by `16·T`-key tile of the score product (`T` full vectors, or a masked last one
/// when `mask` is partial).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn scores_tile<const DH: usize, const R: usize, const T: usize>(
    s: *mut f32,
    a: *const f32,
    bt: *const f32,
    sh: Shape,
    i: usize,
    j: usize,
    mask: __mmask16,
    epi: TileEpilogue,
) {
    // SAFETY (whole body): the caller guarantees rows i..i+R and keys j..j+16·T (the last
    // vector limited to `mask`) lie inside `s`, `a` and `bt`, and rows i..i+R of 16 lanes
    // each inside `row_max` unless it is null.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); T]; R];
        for c in 0..DH {
            let mut b = [_mm512_setzero_ps(); T];
            for (t, b) in b.iter_mut().enumerate() {
                let m = if t + 1 == T { mask } else { 0xffff };
                *b = _mm512_maskz_loadu_ps(m, bt.add(c * sh.ldb + j + 16 * t));
            }
            for (r, acc) in acc.iter_mut().enumerate() {
                let x = _mm512_set1_ps(*a.add((i + r) * DH + c));
                for t in 0..T {
                    acc[t] = _mm512_fmadd_ps(x, b[t], acc[t]);
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            if let TileEpilogue::Softmax {
                row_max,
                row_inv_sum,
            } = epi
            {
                // The recomputed probabilities `exp(s − max)·(1/Σ)`, the same operations as
                // `simd::softmax_rows_recompute`, so they equal the forward pass's bit for bit.
                let (mv, iv) = (
                    _mm512_set1_ps(*row_max.add(i + r)),
                    _mm512_set1_ps(*row_inv_sum.add(i + r)),
                );
                for (t, &v) in acc.iter().enumerate() {
                    let m = if t + 1 == T { mask } else { 0xffff };
                    let e = _mm512_mul_ps(exp16(_mm512_sub_ps(v, mv)), iv);
                    _mm512_mask_storeu_ps(s.add((i + r) * sh.lda + j + 16 * t), m, e);
                }
                continue;
            }
            if let TileEpilogue::SoftmaxGrad { p, ldp, delta } = epi {
                // The softmax backward `p ∘ (dp − δ)` on the tile while it is in registers,
                // the same operations (subtract, then multiply) as `softmax_rows_backward`.
                let d = _mm512_set1_ps(*delta.add(i + r));
                for (t, &v) in acc.iter().enumerate() {
                    let m = if t + 1 == T { mask } else { 0xffff };
                    let pv = _mm512_maskz_loadu_ps(m, p.add((i + r) * ldp + j + 16 * t));
                    let g = _mm512_mul_ps(pv, _mm512_sub_ps(v, d));
                    _mm512_mask_storeu_ps(s.add((i + r) * sh.lda + j + 16 * t), m, g);
                }
                continue;
            }
            for (t, &v) in acc.iter().enumerate() {
                let m = if t + 1 == T { mask } else { 0xffff };
                _mm512_mask_storeu_ps(s.add((i + r) * sh.lda + j + 16 * t), m, v);
            }
            if let TileEpilogue::Max(row_max) = epi {
                // Lane-wise maxima per row, reduced once at the end: vmaxps returns its second
                // operand when either is NaN, so NaNs are skipped, as in `simd::max_of`, and
                // surface later through `exp`.
                let lanes = row_max.add(16 * (i + r));
                let mut mx = _mm512_loadu_ps(lanes);
                for (t, &v) in acc.iter().enumerate() {
                    let m = if t + 1 == T { mask } else { 0xffff };
                    mx = _mm512_mask_max_ps(mx, m, v, mx);
                }
                _mm512_storeu_ps(lanes, mx);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn scores_rows<const DH: usize, const R: usize>(
    s: *mut f32,
    a: *const f32,
    bt: *const f32,
    sh: Shape,
    i: usize,
    (j0, j1): (usize, usize),
    epi: TileEpilogue,
) {
    // SAFETY: rows i..i+R exist (caller); the key loop stays below j1 ≤ n.
    unsafe {
        let mut j = j0;
        while j + 64 <= j1 {
            scores_tile::<DH, R, 4>(s, a, bt, sh, i, j, 0xffff, epi);
            j += 64;
        }
        while j < j1 {
            let m = tail_mask(j1 - j);
            scores_tile::<DH, R, 1>(s, a, bt, sh, i, j, m, epi);
            j += 16;
        }
    }
}

/// A softmax step fused into the score kernel: none, the recomputed probabilities (row maxima
/// and reciprocal sums), or the softmax backward (`p`, its row stride, `δ`).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
enum Fused {
    None,
    Softmax(*const f32, *const f32),
    Grad(*const f32, usize, *const f32),
}

/// What the score kernel does with a finished tile besides storing it.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
enum TileEpilogue {
    /// Store the products.
    Store,
    /// Store them and fold each row into its 16 lane maxima at `16·row`.
    Max(*mut f32),
    /// Store `exp(products − max_row)·inv_row` instead: probabilities recomputed from the
    /// forward pass's statistics.
    Softmax {
        row_max: *const f32,
        row_inv_sum: *const f32,
    },
    /// Store `p ∘ (products − δ_row)` instead, `p` rows `ldp` apart: the softmax backward.
    SoftmaxGrad {
        p: *const f32,
        ldp: usize,
        delta: *const f32,
    },
}

/// Keys per block of the score and value products: the block's slice of the transposed keys
/// or of the values (16 KiB) stays in L1 while every row of the chunk passes over it.
#[cfg(target_arch = "x86_64")]
fn key_block(d_head: usize) -> usize {
    (4096 / d_head).max(64)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn scores_avx512<const DH: usize>(
    s: *mut f32,
    a: *const f32,
    bt: *const f32,
    rows: usize,
    sh: Shape,
    row_max: Option<&mut [f32]>,
    fused: Fused,
) {
    let kb = key_block(DH);
    let mut lanes = match row_max {
        Some(_) => vec![f32::NEG_INFINITY; 16 * rows],
        None => Vec::new(),
    };
    let epi = match (fused, lanes.is_empty()) {
        (Fused::Grad(p, ldp, delta), _) => TileEpilogue::SoftmaxGrad { p, ldp, delta },
        (Fused::Softmax(row_max, row_inv_sum), _) => TileEpilogue::Softmax {
            row_max,
            row_inv_sum,
        },
        (Fused::None, false) => TileEpilogue::Max(lanes.as_mut_ptr()),
        (Fused::None, true) => TileEpilogue::Store,
    };
    // SAFETY: `scores` checked the lengths; each call covers rows inside 0..rows and keys
    // inside 0..n; `lanes` holds 16 floats per row.
    unsafe {
        for j0 in (0..sh.n).step_by(kb) {
            let keys = (j0, (j0 + kb).min(sh.n));
            let mut i = 0;
            while i + 4 <= rows {
                scores_rows::<DH, 4>(s, a, bt, sh, i, keys, epi);
                i += 4;
            }
            while i < rows {
                scores_rows::<DH, 1>(s, a, bt, sh, i, keys, epi);
                i += 1;
            }
        }
        if let Some(row_max) = row_max {
            for (m, l) in row_max.iter_mut().zip(lanes.chunks_exact(16)) {
                let new = _mm512_reduce_max_ps(_mm512_loadu_ps(l.as_ptr()));
                *m = if new > *m { new } else { *m };
            }
        }
    }
}

/// `R` rows of the value product. With one vector per head row, even and odd keys go to
/// separate accumulators so that enough independent FMA chains are in flight.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn weighted_values_rows<const V: usize, const R: usize>(
    c: *mut f32,
    p: *const f32,
    v: *const f32,
    (j0, j1, ld): (usize, usize, usize),
    i: usize,
    alpha: __m512,
    accumulate: bool,
) {
    let dh = 16 * V;
    // SAFETY: rows i..i+R of `c` and `p` exist (caller), keys stay below j1 ≤ n.
    unsafe {
        let mut even = [[_mm512_setzero_ps(); V]; R];
        let mut odd = [[_mm512_setzero_ps(); V]; R];
        let mut j = j0;
        while j + 2 <= j1 {
            for (parity, acc) in [(0, &mut even), (1, &mut odd)] {
                let jj = j + parity;
                let mut vv = [_mm512_setzero_ps(); V];
                for (t, x) in vv.iter_mut().enumerate() {
                    *x = _mm512_loadu_ps(v.add(jj * dh + 16 * t));
                }
                for (r, acc) in acc.iter_mut().enumerate() {
                    let w = _mm512_set1_ps(*p.add((i + r) * ld + jj));
                    for t in 0..V {
                        acc[t] = _mm512_fmadd_ps(w, vv[t], acc[t]);
                    }
                }
            }
            j += 2;
        }
        if j < j1 {
            for (r, acc) in even.iter_mut().enumerate() {
                let w = _mm512_set1_ps(*p.add((i + r) * ld + j));
                for (t, acc) in acc.iter_mut().enumerate() {
                    *acc = _mm512_fmadd_ps(w, _mm512_loadu_ps(v.add(j * dh + 16 * t)), *acc);
                }
            }
        }
        for r in 0..R {
            for t in 0..V {
                let dst = c.add((i + r) * dh + 16 * t);
                let mut x = _mm512_mul_ps(_mm512_add_ps(even[r][t], odd[r][t]), alpha);
                if accumulate {
                    x = _mm512_add_ps(_mm512_loadu_ps(dst), x);
                }
                _mm512_storeu_ps(dst, x);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn weighted_values_avx512<const V: usize>(
    c: *mut f32,
    p: *const f32,
    v: *const f32,
    rows: usize,
    n: usize,
    ld: usize,
    alpha: f32,
    accumulate: bool,
) {
    let alpha = _mm512_set1_ps(alpha);
    let kb = key_block(16 * V);
    // SAFETY: `weighted_values` checked the lengths; each call covers rows inside 0..rows and
    // keys inside 0..n.
    unsafe {
        for j0 in (0..n).step_by(kb) {
            let keys = (j0, (j0 + kb).min(n), ld);
            // Later key blocks add to what the first one stored.
            let add = accumulate || j0 > 0;
            let mut i = 0;
            if V == 1 {
                while i + 8 <= rows {
                    weighted_values_rows::<V, 8>(c, p, v, keys, i, alpha, add);
                    i += 8;
                }
            } else {
                while i + 4 <= rows {
                    weighted_values_rows::<V, 4>(c, p, v, keys, i, alpha, add);
                    i += 4;
                }
            }
            while i < rows {
                weighted_values_rows::<V, 1>(c, p, v, keys, i, alpha, add);
                i += 1;
            }
        }
    }
}

/// Four channels by `16·T` keys of `aᵀ·p`, summed over all rows, added into `c`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn transposed_times_tile<const T: usize>(
    c: *mut f32,
    a: *const f32,
    p: *const f32,
    rows: usize,
    sh: Shape,
    dh: usize,
    ch: usize,
    j: usize,
    alpha: __m512,
    mask: __mmask16,
) {
    // SAFETY: channels ch..ch+4 < dh and keys j..j+16·T (last vector masked) are inside the
    // buffers (caller).
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); T]; 4];
        for i in 0..rows {
            let mut b = [_mm512_setzero_ps(); T];
            for (t, b) in b.iter_mut().enumerate() {
                let m = if t + 1 == T { mask } else { 0xffff };
                *b = _mm512_maskz_loadu_ps(m, p.add(i * sh.ldb + j + 16 * t));
            }
            for (q, acc) in acc.iter_mut().enumerate() {
                let x = _mm512_set1_ps(*a.add(i * dh + ch + q));
                for t in 0..T {
                    acc[t] = _mm512_fmadd_ps(x, b[t], acc[t]);
                }
            }
        }
        for (q, acc) in acc.iter().enumerate() {
            for (t, &x) in acc.iter().enumerate() {
                let m = if t + 1 == T { mask } else { 0xffff };
                let dst = c.add((ch + q) * sh.lda + j + 16 * t);
                let old = _mm512_maskz_loadu_ps(m, dst);
                _mm512_mask_storeu_ps(dst, m, _mm512_fmadd_ps(x, alpha, old));
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn transposed_times_avx512(
    c: *mut f32,
    a: *const f32,
    p: *const f32,
    rows: usize,
    sh: Shape,
    dh: usize,
    alpha: f32,
) {
    let alpha = _mm512_set1_ps(alpha);
    let n = sh.n;
    // SAFETY: `transposed_times` checked the lengths; dh is a multiple of 4.
    unsafe {
        let mut j = 0;
        while j + 64 <= n {
            for ch in (0..dh).step_by(4) {
                transposed_times_tile::<4>(c, a, p, rows, sh, dh, ch, j, alpha, 0xffff);
            }
            j += 64;
        }
        while j < n {
            for ch in (0..dh).step_by(4) {
                let m = tail_mask(n - j);
                transposed_times_tile::<1>(c, a, p, rows, sh, dh, ch, j, alpha, m);
            }
            j += 16;
        }
    }
}

#[cfg(test)]
mod tests;
