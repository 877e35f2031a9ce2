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
/// the caller) and fewer than 2³² points each.
pub(crate) fn nearest_both_ways(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn nearest_avx512(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    nearest_generic(pred, gt)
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

#[inline(always)]
fn nearest_generic(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Nearest {
    let soa = Soa::new(gt);
    let padded = soa.x.len();
    let mut col_best = vec![f32::INFINITY; padded];
    let mut col_arg = vec![0u32; padded];
    let mut pred_to_gt = Vec::with_capacity(pred.len());

    for (block_index, block) in pred.chunks(ROWS).enumerate() {
        let base = (block_index * ROWS) as u32;
        // A short last block repeats its last point; the repeat has a higher
        // index, so the strict comparisons below never let it win a column.
        let mut px = [0f32; ROWS];
        let mut py = [0f32; ROWS];
        let mut pz = [0f32; ROWS];
        for r in 0..ROWS {
            let p = block[r.min(block.len() - 1)];
            px[r] = p.x;
            py[r] = p.y;
            pz[r] = p.z;
        }
        let mut row_best = [[f32::INFINITY; LANES]; ROWS];
        let mut row_arg = [[0u32; LANES]; ROWS];

        let chunks = soa
            .x
            .chunks_exact(LANES)
            .zip(soa.y.chunks_exact(LANES))
            .zip(soa.z.chunks_exact(LANES))
            .zip(col_best.chunks_exact_mut(LANES))
            .zip(col_arg.chunks_exact_mut(LANES));
        for (chunk_index, ((((gx, gy), gz), cb), ca)) in chunks.enumerate() {
            let j0 = (chunk_index * LANES) as u32;
            for r in 0..ROWS {
                let rb = &mut row_best[r];
                let ra = &mut row_arg[r];
                let k = base + r as u32;
                for l in 0..LANES {
                    let dx = px[r] - gx[l];
                    let dy = py[r] - gy[l];
                    let dz = pz[r] - gz[l];
                    let d = dx * dx + dy * dy + dz * dz;
                    let row_wins = d < rb[l];
                    rb[l] = if row_wins { d } else { rb[l] };
                    ra[l] = if row_wins { j0 + l as u32 } else { ra[l] };
                    let col_wins = d < cb[l];
                    cb[l] = if col_wins { d } else { cb[l] };
                    ca[l] = if col_wins { k } else { ca[l] };
                }
            }
        }
        for r in 0..block.len() {
            pred_to_gt.push(reduce_lanes(&row_best[r], &row_arg[r]));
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
