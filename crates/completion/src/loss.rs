//! Training losses over a batch of predicted clouds and their gradients with respect to the
//! predicted coordinates, from the metrics crate.
//!
//! The batch loss is the mean over clouds of each cloud's loss, so each cloud's gradient is
//! scaled by `1/batch`. Units: coordinates are those of the normalised clouds (unit sphere),
//! EMD in those units, Chamfer-L2 and squared EMD in their squares.
//!
//! - [`Loss::Emd`]: the paper's loss and metric (its Eq. 7), the mean *unsquared* matched
//!   distance under the auction's bijection; gradient [`metrics::emd::emd_gradient`].
//! - [`Loss::EmdSquared`]: the mean *squared* matched distance under the same bijection, which
//!   is what MSN's CUDA "EMD" trains on; gradient [`metrics::emd::emd_squared_gradient`]. Its
//!   gradient does not vanish in magnitude near a match, unlike the unit vectors of the
//!   unsquared loss.
//! - [`Loss::ChamferL2`]: CD-L2 (the paper's Eq. 6), for comparison; output and target sizes
//!   may differ.
//!
//! The matching is held fixed when differentiating (the envelope theorem: exact wherever the
//! optimal matching is unique).

use crate::error::{Result, check_shape, invalid};
use metrics::AuctionEmd;
use metrics::chamfer::chamfer_l2_gradient;
use metrics::emd::{emd_gradient, emd_squared_gradient};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// A completion loss.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Loss {
    /// Mean unsquared matched distance (the paper's EMD), matching by the given auction.
    Emd(AuctionEmd),
    /// Mean squared matched distance (MSN's training loss), matching by the given auction.
    EmdSquared(AuctionEmd),
    /// Chamfer-L2, `mean_sq_pred_to_gt + mean_sq_gt_to_pred`.
    ChamferL2,
}

fn to_points(flat: &[f32]) -> Vec<Point3<f32>> {
    flat.chunks_exact(3)
        .map(|c| Point3::new(c[0], c[1], c[2]))
        .collect()
}

impl Loss {
    /// The batch loss of `pred [batch, pred_points, 3]` against `target [batch,
    /// target_points, 3]` and its gradient with respect to `pred` (same layout). EMD needs
    /// `pred_points == target_points`. Clouds are evaluated in parallel on the current rayon
    /// pool, each by a single-threaded routine, so the result does not depend on the pool size.
    pub fn evaluate(
        &self,
        pred: &[f32],
        target: &[f32],
        batch: usize,
        pred_points: usize,
        target_points: usize,
    ) -> Result<(f64, Vec<f32>)> {
        if batch == 0 {
            return Err(invalid("batch", "must be at least 1"));
        }
        check_shape("pred", pred.len(), batch * pred_points * 3, || {
            format!("[batch={batch}, points={pred_points}, 3]")
        })?;
        check_shape("target", target.len(), batch * target_points * 3, || {
            format!("[batch={batch}, points={target_points}, 3]")
        })?;
        let per_cloud: Vec<Result<(f64, Vec<Vector3<f32>>)>> = (0..batch)
            .into_par_iter()
            .map(|b| {
                let p = to_points(&pred[b * pred_points * 3..(b + 1) * pred_points * 3]);
                let t = to_points(&target[b * target_points * 3..(b + 1) * target_points * 3]);
                self.one_cloud(&p, &t)
            })
            .collect();
        let scale = 1.0 / batch as f64;
        let mut loss = 0.0;
        let mut grad = Vec::with_capacity(pred.len());
        for r in per_cloud {
            let (l, g) = r?;
            loss += l * scale;
            grad.extend(g.iter().flat_map(|v| (v * scale as f32).data.0[0]));
        }
        Ok((loss, grad))
    }

    fn one_cloud(&self, p: &[Point3<f32>], t: &[Point3<f32>]) -> Result<(f64, Vec<Vector3<f32>>)> {
        match self {
            Loss::Emd(solver) => {
                let s = solver.solve(p, t)?;
                Ok((s.cost, emd_gradient(p, t, &s.assignment)?))
            }
            Loss::EmdSquared(solver) => {
                let s = solver.solve(p, t)?;
                let mean_sq = p
                    .iter()
                    .zip(&s.assignment)
                    .map(|(a, &j)| {
                        (a.coords.cast::<f64>() - t[j as usize].coords.cast::<f64>()).norm_squared()
                    })
                    .sum::<f64>()
                    / p.len() as f64;
                Ok((mean_sq, emd_squared_gradient(p, t, &s.assignment)?))
            }
            Loss::ChamferL2 => Ok(chamfer_l2_gradient(p, t)?),
        }
    }
}
