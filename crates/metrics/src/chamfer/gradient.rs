//! Chamfer losses and their gradients with respect to the predicted points.
//!
//! Both directions contribute: pred point `i` is pulled toward its nearest gt
//! point (weight 1/|pred|) and toward every gt point that has `i` as its nearest
//! pred point (weight 1/|gt| each). Nearest neighbours are held fixed, which is
//! the exact gradient wherever they are unique and the usual subgradient at
//! ties (lowest index wins). Accumulation is in f64.

use nalgebra::{Point3, Vector3};

use super::kernel::{self, Nearest};
use crate::error::Result;
use crate::validate;

/// CD-L2 (`mean_sq_pred_to_gt + mean_sq_gt_to_pred`, m²) and its gradient
/// with respect to each pred point (m).
pub fn chamfer_l2_gradient(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
) -> Result<(f64, Vec<Vector3<f32>>)> {
    validate::pair(pred, "pred", gt, "gt")?;
    let nearest = kernel::nearest_both_ways(pred, gt);
    // d|p − g|²/dp = 2 (p − g)
    Ok(accumulate(pred, gt, &nearest, 1.0, |diff, d2| {
        (d2, 2.0 * diff)
    }))
}

/// CD-L1 (`(mean_pred_to_gt + mean_gt_to_pred) / 2`, m) and its gradient with
/// respect to each pred point (dimensionless). Coincident pairs contribute zero
/// gradient: |p − g| has no derivative at 0 and zero is its minimal subgradient.
pub fn chamfer_l1_gradient(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
) -> Result<(f64, Vec<Vector3<f32>>)> {
    validate::pair(pred, "pred", gt, "gt")?;
    let nearest = kernel::nearest_both_ways(pred, gt);
    // The two directional means are averaged, not summed: scale 1/2.
    Ok(accumulate(pred, gt, &nearest, 0.5, |diff, d2| {
        let d = d2.sqrt();
        let g = if d > 0.0 { diff / d } else { Vector3::zeros() };
        (d, g)
    }))
}

/// `scale` × the sum over both directions of `term(p − g, |p − g|²) = (value,
/// d value / d p)`, each direction averaged over its own cloud.
fn accumulate(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
    nearest: &Nearest,
    scale: f64,
    term: impl Fn(Vector3<f64>, f64) -> (f64, Vector3<f64>),
) -> (f64, Vec<Vector3<f32>>) {
    let to_f64 = |p: &Point3<f32>| p.coords.cast::<f64>();
    let mut grad = vec![Vector3::<f64>::zeros(); pred.len()];
    let inv_pred = scale / pred.len() as f64;
    let inv_gt = scale / gt.len() as f64;
    let mut value_pred_to_gt = 0.0;
    for ((p, &j), g) in pred.iter().zip(&nearest.pred_to_gt).zip(&mut grad) {
        let diff = to_f64(p) - to_f64(&gt[j as usize]);
        let (v, dv) = term(diff, diff.norm_squared());
        value_pred_to_gt += v;
        *g += dv * inv_pred;
    }
    let mut value_gt_to_pred = 0.0;
    for (q, &i) in gt.iter().zip(&nearest.gt_to_pred) {
        let diff = to_f64(&pred[i as usize]) - to_f64(q);
        let (v, dv) = term(diff, diff.norm_squared());
        value_gt_to_pred += v;
        grad[i as usize] += dv * inv_gt;
    }
    let value = value_pred_to_gt * inv_pred + value_gt_to_pred * inv_gt;
    (value, grad.into_iter().map(|g| g.cast::<f32>()).collect())
}
