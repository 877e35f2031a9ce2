//! Gradients of EMD losses with respect to the predicted points, the matching
//! held fixed (the envelope theorem makes that the gradient of the optimal
//! value wherever the optimal matching is unique).

use nalgebra::{Point3, Vector3};

use crate::error::Result;
use crate::validate;

/// Gradient of `mean_i |pred_i − gt_assignment[i]|` (m) w.r.t. each pred point
/// (dimensionless unit vectors / n). Coincident pairs get zero gradient, the
/// minimal subgradient of |·| at 0. `assignment` must be a permutation.
pub fn emd_gradient(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
    assignment: &[u32],
) -> Result<Vec<Vector3<f32>>> {
    matched_gradient(pred, gt, assignment, |diff| {
        let d = diff.norm();
        if d > 0.0 { diff / d } else { Vector3::zeros() }
    })
}

/// Gradient of `mean_i |pred_i − gt_assignment[i]|²` (m²) w.r.t. each pred
/// point (m): the squared-distance EMD loss MSN trains with.
pub fn emd_squared_gradient(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
    assignment: &[u32],
) -> Result<Vec<Vector3<f32>>> {
    matched_gradient(pred, gt, assignment, |diff| 2.0 * diff)
}

fn matched_gradient(
    pred: &[Point3<f32>],
    gt: &[Point3<f32>],
    assignment: &[u32],
    term: impl Fn(Vector3<f64>) -> Vector3<f64>,
) -> Result<Vec<Vector3<f32>>> {
    validate::equal_pair(pred, "pred", gt, "gt")?;
    validate::permutation(assignment, pred.len())?;
    let inv_n = 1.0 / pred.len() as f64;
    Ok(pred
        .iter()
        .zip(assignment)
        .map(|(p, &j)| {
            let diff = p.coords.cast::<f64>() - gt[j as usize].coords.cast::<f64>();
            (term(diff) * inv_n).cast::<f32>()
        })
        .collect())
}
