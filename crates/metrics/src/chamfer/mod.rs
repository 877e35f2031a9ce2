//! Chamfer distance between two point clouds of possibly different sizes, in
//! both conventions found in the shape-completion literature, with gradients.
//!
//! Conventions (all lengths in metres):
//! - **CD-L2** ([`ChamferDistance::l2`], m²): the *sum* of the two mean squared
//!   nearest-neighbour distances, `mean_i min_j |p_i − g_j|² + mean_j min_i |g_j − p_i|²`.
//!   This is TransSC's equation (Fan et al. 2017) and MSN's training loss. Papers
//!   often print it ×10³ or ×10⁴; this crate never rescales.
//! - **CD-L1** ([`ChamferDistance::l1`], m): the *average* of the two mean
//!   unsquared nearest-neighbour distances, as PCN and PoinTr report "CD-L1".
//!
//! Nearest neighbours are found in f32: by one blocked SIMD pass over the
//! distance matrix that serves both directions (up to about 5800² pairs with
//! AVX-512, 2900² without; about 1 ms for 2048 × 2048 on one core), and by
//! k-d trees beyond. The distances that enter the means are then recomputed in
//! f64 from those neighbours, so the results carry f64 accuracy except at
//! near-exact ties, where either neighbour is equally near anyway. Exact ties
//! go to the lowest index, which fixes where gradients flow.

mod gradient;
mod kdtree;
pub(crate) mod kernel;

use nalgebra::Point3;

use crate::error::Result;
use crate::validate;

pub use gradient::{chamfer_l1_gradient, chamfer_l2_gradient};

/// The four directional means of a Chamfer comparison of `pred` with `gt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamferDistance {
    /// Mean over pred points of the squared distance to the nearest gt point (m²).
    pub mean_sq_pred_to_gt: f64,
    /// Mean over gt points of the squared distance to the nearest pred point (m²).
    pub mean_sq_gt_to_pred: f64,
    /// Mean over pred points of the distance to the nearest gt point (m).
    pub mean_pred_to_gt: f64,
    /// Mean over gt points of the distance to the nearest pred point (m).
    pub mean_gt_to_pred: f64,
}

impl ChamferDistance {
    /// CD-L2 as in TransSC and MSN: `mean_sq_pred_to_gt + mean_sq_gt_to_pred` (m², a sum, not an average).
    pub fn l2(&self) -> f64 {
        self.mean_sq_pred_to_gt + self.mean_sq_gt_to_pred
    }

    /// CD-L1 as in PCN and PoinTr: `(mean_pred_to_gt + mean_gt_to_pred) / 2` (m).
    pub fn l1(&self) -> f64 {
        0.5 * (self.mean_pred_to_gt + self.mean_gt_to_pred)
    }
}

/// Chamfer distance of `pred` against `gt`; both non-empty and finite, sizes
/// may differ. Single-threaded; see the `chamfer_2048` benchmark.
pub fn chamfer_distance(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Result<ChamferDistance> {
    validate::pair(pred, "pred", gt, "gt")?;
    let nearest = kernel::nearest_both_ways(pred, gt);
    let (mean_sq_pred_to_gt, mean_pred_to_gt) = directional_means(pred, gt, &nearest.pred_to_gt);
    let (mean_sq_gt_to_pred, mean_gt_to_pred) = directional_means(gt, pred, &nearest.gt_to_pred);
    Ok(ChamferDistance {
        mean_sq_pred_to_gt,
        mean_sq_gt_to_pred,
        mean_pred_to_gt,
        mean_gt_to_pred,
    })
}

/// Plain O(|pred|·|gt|) f64 Chamfer distance: slow, obviously correct, kept as
/// the reference the fast path is tested against.
pub fn chamfer_distance_reference(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
) -> Result<ChamferDistance> {
    validate::pair(pred, "pred", gt, "gt")?;
    let one_way = |from: &[Point3<f32>], to: &[Point3<f32>]| {
        let mut sum_sq = 0.0;
        let mut sum = 0.0;
        for p in from {
            let best = to
                .iter()
                .map(|q| squared_distance_f64(p, q))
                .fold(f64::INFINITY, f64::min);
            sum_sq += best;
            sum += best.sqrt();
        }
        let n = from.len() as f64;
        (sum_sq / n, sum / n)
    };
    let (mean_sq_pred_to_gt, mean_pred_to_gt) = one_way(pred, gt);
    let (mean_sq_gt_to_pred, mean_gt_to_pred) = one_way(gt, pred);
    Ok(ChamferDistance {
        mean_sq_pred_to_gt,
        mean_sq_gt_to_pred,
        mean_pred_to_gt,
        mean_gt_to_pred,
    })
}

/// Squared Euclidean distance evaluated in f64.
pub(crate) fn squared_distance_f64(a: &Point3<f32>, b: &Point3<f32>) -> f64 {
    let dx = f64::from(a.x) - f64::from(b.x);
    let dy = f64::from(a.y) - f64::from(b.y);
    let dz = f64::from(a.z) - f64::from(b.z);
    dx * dx + dy * dy + dz * dz
}

/// (mean squared, mean unsquared) distance from each `from` point to `to[nearest[i]]`.
fn directional_means(from: &[Point3<f32>], to: &[Point3<f32>], nearest: &[u32]) -> (f64, f64) {
    let mut sum_sq = 0.0;
    let mut sum = 0.0;
    for (p, &j) in from.iter().zip(nearest) {
        let d2 = squared_distance_f64(p, &to[j as usize]);
        sum_sq += d2;
        sum += d2.sqrt();
    }
    let n = from.len() as f64;
    (sum_sq / n, sum / n)
}
