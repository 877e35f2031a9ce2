//! F-score at a distance threshold (Tatarchenko et al., "What Do Single-view 3D
//! Reconstruction Networks Learn?", CVPR 2019).
//!
//! precision = fraction of pred points whose nearest gt point is closer than τ;
//! recall = fraction of gt points whose nearest pred point is closer than τ;
//! F = 2·P·R / (P + R), and 0 when P = R = 0. "Closer than" is strict (`d < τ`),
//! as in the paper and the Open3D-based evaluation scripts. τ is in metres; for
//! clouds normalised to the unit sphere 0.01 (1 %) is the common choice.

use nalgebra::Point3;

use crate::chamfer::{kernel, squared_distance_f64};
use crate::error::Result;
use crate::validate;

/// Precision, recall and their harmonic mean, each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FScore {
    /// Fraction of pred points within τ of gt.
    pub precision: f64,
    /// Fraction of gt points within τ of pred.
    pub recall: f64,
    /// 2PR/(P+R), 0 when both are 0.
    pub fscore: f64,
}

/// F-score of `pred` against `gt` at `threshold_m` metres (finite, > 0).
pub fn fscore(pred: &[Point3<f32>], gt: &[Point3<f32>], threshold_m: f32) -> Result<FScore> {
    validate::pair(pred, "pred", gt, "gt")?;
    validate::positive_length(threshold_m, "threshold_m")?;
    let tau2 = f64::from(threshold_m) * f64::from(threshold_m);
    let nearest = kernel::nearest_both_ways(pred, gt);
    let fraction_within = |from: &[Point3<f32>], to: &[Point3<f32>], nn: &[u32]| {
        let hits = from
            .iter()
            .zip(nn)
            .filter(|(p, j)| squared_distance_f64(p, &to[**j as usize]) < tau2)
            .count();
        hits as f64 / from.len() as f64
    };
    let precision = fraction_within(pred, gt, &nearest.pred_to_gt);
    let recall = fraction_within(gt, pred, &nearest.gt_to_pred);
    let sum = precision + recall;
    let fscore = if sum > 0.0 {
        2.0 * precision * recall / sum
    } else {
        0.0
    };
    Ok(FScore {
        precision,
        recall,
        fscore,
    })
}
