//! Nearest neighbours in both directions by a blocked brute force.
//!
//! For the cloud sizes of shape completion (a few thousand points) scanning the
//! full distance matrix once, in f32 structure-of-arrays chunks the compiler
//! turns into SIMD, beats a k-d tree: one pass yields both directions (row
//! minima are pred→gt, column minima gt→pred) and has no branches. Ties go to
//! the lowest index in both directions, whatever the SIMD width, because the
//! per-element arithmetic is identical and lane reductions break ties by index.

use nalgebra::Point3;

/// Lanes per chunk of gt points; 16 f32 fill one AVX-512 register or two AVX2.
const LANES: usize = 16;
/// Pred points per block: each gt chunk loaded once serves this many rows.
const ROWS: usize = 4;

/// Index of the nearest point of the other cloud, for every point of each cloud.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Nearest {
    /// `pred_to_gt[i]` is the gt index nearest to pred point `i`.
    pub(crate) pred_to_gt: Vec<u32>,
    /// `gt_to_pred[j]` is the pred index nearest to gt point `j`.
    pub(crate) gt_to_pred: Vec<u32>,
}

/// Both nearest-neighbour maps; both clouds non-empty and finite (validated by
/// the caller) and fewer than 2³² points each. Uses the brute force up to
/// [`brute_force_pairs`] pairs, a k-d tree beyond.
pub(crate) fn nearest_both_ways(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    if pred.len().saturating_mul(gt.len()) > brute_force_pairs()
        && let Some(nearest) = super::kdtree::nearest_both_ways(pred, gt)
    {
        return nearest;
    }
    brute_force(pred, gt)
}

/// Largest |pred|·|gt| for which the brute force beats the k-d tree, measured
/// on one core: about 5800² points with AVX-512, 2900² without.
fn brute_force_pairs() -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return 1 << 25;
        }
    }
    1 << 23
}

/// The brute-force maps, dispatched on the CPU's SIMD width.
pub(crate) fn brute_force(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { nearest_avx512(pred, gt) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { nearest_avx2(pred, gt) };
        }
    }
    nearest_generic(pred, gt)
}

/// The generic kernel written with AVX-512 intrinsics: compilers do not keep
/// the generic version's 4 × 16 running minima and their indices in
/// registers. Same operations in the same order, so results are identical.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn nearest_avx512(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    use std::arch::x86_64::*;

    let soa = Soa::new(gt);
    let padded = soa.x.len();
    let mut col_best = vec![f32::INFINITY; padded];
    let mut col_arg = vec![0u32; padded];
    let mut pred_to_gt = Vec::with_capacity(pred.len());
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);

    for (block_index, block) in pred.chunks(ROWS).enumerate() {
        let base = block_index * ROWS;
        // As in the generic kernel, a short block repeats its last point.
        let p = |r: usize| block[r.min(block.len() - 1)];
        let coords = |r: usize| {
            let q = p(r);
            (
                _mm512_set1_ps(q.x),
                _mm512_set1_ps(q.y),
                _mm512_set1_ps(q.z),
            )
        };
        let rows = [coords(0), coords(1), coords(2), coords(3)];
        let index = |r: usize| _mm512_set1_epi32((base + r) as i32);
        let ks = [index(0), index(1), index(2), index(3)];
        let mut best = [_mm512_set1_ps(f32::INFINITY); ROWS];
        let mut arg = [_mm512_setzero_si512(); ROWS];

        for chunk in 0..padded / LANES {
            let range = chunk * LANES..(chunk + 1) * LANES;
            // SAFETY: each slice below has exactly LANES = 16 elements, the
            // 64 bytes an unaligned 512-bit load or store touches.
            let (gx, gy, gz, mut cb, mut ca) = unsafe {
                (
                    _mm512_loadu_ps(soa.x[range.clone()].as_ptr()),
                    _mm512_loadu_ps(soa.y[range.clone()].as_ptr()),
                    _mm512_loadu_ps(soa.z[range.clone()].as_ptr()),
                    _mm512_loadu_ps(col_best[range.clone()].as_ptr()),
                    _mm512_loadu_si512(col_arg[range.clone()].as_ptr().cast()),
                )
            };
            let j = _mm512_add_epi32(_mm512_set1_epi32((chunk * LANES) as i32), iota);
            for r in 0..ROWS {
                let (px, py, pz) = rows[r];
                let dx = _mm512_sub_ps(px, gx);
                let dy = _mm512_sub_ps(py, gy);
                let dz = _mm512_sub_ps(pz, gz);
                let d = _mm512_add_ps(
                    _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                    _mm512_mul_ps(dz, dz),
                );
                let row_wins = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d, best[r]);
                best[r] = _mm512_mask_mov_ps(best[r], row_wins, d);
                arg[r] = _mm512_mask_mov_epi32(arg[r], row_wins, j);
                let col_wins = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d, cb);
                cb = _mm512_mask_mov_ps(cb, col_wins, d);
                ca = _mm512_mask_mov_epi32(ca, col_wins, ks[r]);
            }
            // SAFETY: as for the loads.
            unsafe {
                _mm512_storeu_ps(col_best[range.clone()].as_mut_ptr(), cb);
                _mm512_storeu_si512(col_arg[range].as_mut_ptr().cast(), ca);
            }
        }
        for r in 0..block.len() {
            let mut b = [0f32; LANES];
            let mut a = [0u32; LANES];
            // SAFETY: `b` and `a` are 16 elements, 64 bytes each.
            unsafe {
                _mm512_storeu_ps(b.as_mut_ptr(), best[r]);
                _mm512_storeu_si512(a.as_mut_ptr().cast(), arg[r]);
            }
            pred_to_gt.push(reduce_lanes(&b, &a));
        }
    }
    col_arg.truncate(gt.len());
    Nearest {
        pred_to_gt,
        gt_to_pred: col_arg,
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn nearest_avx2(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    nearest_generic(pred, gt)
}

/// gt coordinates split into padded x/y/z arrays; padding sits at infinity so
/// it is never anyone's nearest point.
struct Soa {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Soa {
    fn new(points: &[Point3<f32>]) -> Self {
        let padded = points.len().div_ceil(LANES) * LANES;
        let mut soa = Soa {
            x: Vec::with_capacity(padded),
            y: Vec::with_capacity(padded),
            z: Vec::with_capacity(padded),
        };
        for p in points {
            soa.x.push(p.x);
            soa.y.push(p.y);
            soa.z.push(p.z);
        }
        for v in [&mut soa.x, &mut soa.y, &mut soa.z] {
            v.resize(padded, f32::INFINITY);
        }
        soa
    }
}

/// One pred point of a block and its running per-lane nearest gt point.
#[derive(Clone, Copy)]
struct Row {
    p: [f32; 3],
    index: u32,
    best: [f32; LANES],
    arg: [u32; LANES],
}

impl Row {
    fn new(p: Point3<f32>, index: u32) -> Self {
        Row {
            p: [p.x, p.y, p.z],
            index,
            best: [f32::INFINITY; LANES],
            arg: [0; LANES],
        }
    }

    /// Distances from this row's point to one chunk of gt, updating both the
    /// row's and the chunk's columns' nearest.
    #[inline(always)]
    fn update(
        &mut self,
        g: [&[f32; LANES]; 3],
        j0: u32,
        col_b: &mut [f32; LANES],
        col_a: &mut [u32; LANES],
    ) {
        for l in 0..LANES {
            let dx = self.p[0] - g[0][l];
            let dy = self.p[1] - g[1][l];
            let dz = self.p[2] - g[2][l];
            let d = dx * dx + dy * dy + dz * dz;
            let row_wins = d < self.best[l];
            self.arg[l] = if row_wins { j0 + l as u32 } else { self.arg[l] };
            self.best[l] = if row_wins { d } else { self.best[l] };
            let col_wins = d < col_b[l];
            col_a[l] = if col_wins { self.index } else { col_a[l] };
            col_b[l] = if col_wins { d } else { col_b[l] };
        }
    }
}

#[inline(always)]
fn nearest_generic(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    let soa = Soa::new(gt);
    let padded = soa.x.len();
    let mut col_best = vec![f32::INFINITY; padded];
    let mut col_arg = vec![0u32; padded];
    let mut pred_to_gt = Vec::with_capacity(pred.len());

    for (block_index, block) in pred.chunks(ROWS).enumerate() {
        let base = block_index * ROWS;
        // A short last block repeats its last point; the repeat has a higher
        // index, so the strict comparisons below never let it win a column.
        let row = |r: usize| Row::new(block[r.min(block.len() - 1)], (base + r) as u32);
        // Four named rows rather than an array, so that the compiler keeps
        // every running minimum in a register.
        let (mut r0, mut r1, mut r2, mut r3) = (row(0), row(1), row(2), row(3));
        let chunks = soa
            .x
            .chunks_exact(LANES)
            .zip(soa.y.chunks_exact(LANES))
            .zip(soa.z.chunks_exact(LANES))
            .zip(col_best.chunks_exact_mut(LANES))
            .zip(col_arg.chunks_exact_mut(LANES));
        for (chunk_index, ((((gx, gy), gz), cb), ca)) in chunks.enumerate() {
            let j0 = (chunk_index * LANES) as u32;
            let as_lanes = |s: &[f32]| -> [f32; LANES] { std::array::from_fn(|l| s[l]) };
            let (gx, gy, gz) = (as_lanes(gx), as_lanes(gy), as_lanes(gz));
            let g = [&gx, &gy, &gz];
            let mut col_b: [f32; LANES] = as_lanes(cb);
            let mut col_a: [u32; LANES] = std::array::from_fn(|l| ca[l]);
            r0.update(g, j0, &mut col_b, &mut col_a);
            r1.update(g, j0, &mut col_b, &mut col_a);
            r2.update(g, j0, &mut col_b, &mut col_a);
            r3.update(g, j0, &mut col_b, &mut col_a);
            cb.copy_from_slice(&col_b);
            ca.copy_from_slice(&col_a);
        }
        for r in [&r0, &r1, &r2, &r3].into_iter().take(block.len()) {
            pred_to_gt.push(reduce_lanes(&r.best, &r.arg));
        }
    }
    col_arg.truncate(gt.len());
    Nearest {
        pred_to_gt,
        gt_to_pred: col_arg,
    }
}

/// The lane holding the smallest distance, lowest index on ties.
fn reduce_lanes(best: &[f32; LANES], arg: &[u32; LANES]) -> u32 {
    let mut b = best[0];
    let mut a = arg[0];
    for l in 1..LANES {
        if best[l] < b || (best[l] == b && arg[l] < a) {
            b = best[l];
            a = arg[l];
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, salt: u32) -> Vec<Point3<f32>> {
        // Pseudo-random coordinates on a coarse grid: near and exact ties.
        (0..n as u32)
            .map(|i| {
                let h = i.wrapping_mul(2654435761) ^ salt.wrapping_mul(40503);
                let c = |s: u32| ((h >> s) % 13) as f32 * 0.1 - 0.6;
                Point3::new(c(0), c(4), c(9))
            })
            .collect()
    }

    #[test]
    fn dispatched_kernel_matches_the_portable_one_and_a_naive_scan() {
        for (n, m) in [(1, 1), (3, 17), (33, 16), (250, 301)] {
            let (pred, gt) = (cloud(n, 1), cloud(m, 2));
            let portable = nearest_generic(&pred, &gt);
            assert_eq!(brute_force(&pred, &gt), portable, "sizes {n}×{m}");
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 support checked just above.
                assert_eq!(unsafe { nearest_avx2(&pred, &gt) }, portable);
            }
            let naive = |from: &[Point3<f32>], to: &[Point3<f32>]| -> Vec<u32> {
                from.iter()
                    .map(|p| {
                        let d = |q: &Point3<f32>| {
                            let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
                            dx * dx + dy * dy + dz * dz
                        };
                        let mut best = 0;
                        for (j, q) in to.iter().enumerate() {
                            if d(q) < d(&to[best]) {
                                best = j;
                            }
                        }
                        best as u32
                    })
                    .collect()
            };
            assert_eq!(portable.pred_to_gt, naive(&pred, &gt));
            assert_eq!(portable.gt_to_pred, naive(&gt, &pred));
        }
    }
}
