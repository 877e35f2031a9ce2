//! Many metric evaluations at once on the caller's rayon pool.
//!
//! Each pair is computed independently by the single-threaded routine, so the
//! results are bit-identical whatever the number of threads; run inside
//! `ThreadPool::install` to choose it. The first failing pair (lowest index)
//! is reported as [`MetricsError::InPair`].

use nalgebra::Point3;
use rayon::prelude::*;

use crate::chamfer::{ChamferDistance, chamfer_distance};
use crate::emd::{AuctionEmd, EmdSolution};
use crate::error::{MetricsError, Result};

/// A (pred, gt) or (a, b) pair of clouds.
pub type CloudPair<'a> = (&'a [Point3<f32>], &'a [Point3<f32>]);

/// [`chamfer_distance`] of every pair, in order.
pub fn chamfer_batch(pairs: &[CloudPair<'_>]) -> Result<Vec<ChamferDistance>> {
    collect(
        pairs
            .par_iter()
            .map(|(pred, gt)| chamfer_distance(pred, gt))
            .collect(),
    )
}

/// [`AuctionEmd::solve`] of every pair, in order.
pub fn emd_batch(solver: &AuctionEmd, pairs: &[CloudPair<'_>]) -> Result<Vec<EmdSolution>> {
    collect(pairs.par_iter().map(|(a, b)| solver.solve(a, b)).collect())
}

/// Keeps results in pair order and reports the lowest-index failure, so the
/// error does not depend on thread scheduling.
fn collect<T>(results: Vec<Result<T>>) -> Result<Vec<T>> {
    results
        .into_iter()
        .enumerate()
        .map(|(index, r)| {
            r.map_err(|e| MetricsError::InPair {
                index,
                source: Box::new(e),
            })
        })
        .collect()
}
