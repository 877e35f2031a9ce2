//! Exact EMD by the Jonker–Volgenant shortest augmenting path algorithm (the
//! `lsap` crate, a port of SciPy's `linear_sum_assignment`) on the f64 cost
//! matrix. O(n³) time and 8·n² bytes: the reference for tests and for small
//! clouds, not for training loops (2048 points take seconds).

use nalgebra::Point3;

use super::EmdSolution;
use super::auction::matched_mean_distance;
use crate::chamfer::squared_distance_f64;
use crate::error::{MetricsError, Result};
use crate::validate;

/// Largest cloud [`exact_emd`] accepts: its f64 cost matrix then takes
/// 800 MB, and the O(n³) solve minutes.
pub const EXACT_EMD_MAX_POINTS: usize = 10_000;

/// The optimal bijection of `a` onto `b` (equal sizes, at most
/// [`EXACT_EMD_MAX_POINTS`]) under the mean unsquared distance. `gap_bound`
/// and `epsilon` are 0, `bids` 0, `phases` 0.
pub fn exact_emd(a: &[Point3<f32>], b: &[Point3<f32>]) -> Result<EmdSolution> {
    validate::equal_pair(a, "a", b, "b")?;
    let n = a.len();
    if n > EXACT_EMD_MAX_POINTS {
        return Err(MetricsError::invalid(
            "a, b",
            format!(
                "{n} points; exact_emd takes at most {EXACT_EMD_MAX_POINTS} \
                 (n² memory, n³ time): use AuctionEmd"
            ),
        ));
    }
    let mut costs = Vec::with_capacity(n * n);
    for p in a {
        costs.extend(b.iter().map(|q| squared_distance_f64(p, q).sqrt()));
    }
    let (rows, cols) = lsap::solve(n, n, &costs, false).map_err(|e| {
        MetricsError::invalid("a, b", format!("linear sum assignment failed: {e:?}"))
    })?;
    let mut assignment = vec![0u32; n];
    for (&i, &j) in rows.iter().zip(&cols) {
        assignment[i] = j as u32;
    }
    // lsap returns a full matching for a finite square matrix; checking keeps
    // the permutation promise independent of that library.
    validate::permutation(&assignment, n)?;
    let cost = matched_mean_distance(a, b, &assignment);
    Ok(EmdSolution {
        assignment,
        cost,
        gap_bound: 0.0,
        epsilon: 0.0,
        bids: 0,
        phases: 0,
    })
}
