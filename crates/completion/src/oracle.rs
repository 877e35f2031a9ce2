//! The paper's "Oracle" row (its Sec. V-A): "we randomly resample 2048 points from the original
//! surface" of each object, and score that resampled cloud against the ground truth. It is not
//! a network; it bounds what any completion can score given that the ground truth is itself a
//! finite sample of the surface.
//!
//! - [`oracle_from_mesh`] is the paper's Oracle: a fresh uniform sample of the object's mesh
//!   surface (`cloud::sampling::sample_points_uniformly`, area-weighted). Use it whenever the
//!   mesh is available (the YCB models are).
//! - [`oracle_from_points`] is a stand-in for when only the ground-truth point set is at hand:
//!   `n` points drawn uniformly *with replacement* from it (a bootstrap; no jitter). It is
//!   not the paper's Oracle: every point lies exactly on a ground-truth point, so Chamfer
//!   only sees the duplicates' gaps and comes out lower than a fresh surface sample's; report
//!   it as "Oracle (resampled GT)".
//!
//! Coordinates are returned in the frame of the input (metres for a mesh in metres).

use crate::error::{Result, invalid};
use cloud::TriangleMesh;
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points uniformly distributed over `mesh`'s surface, from `seed`: the paper's Oracle.
pub fn oracle_from_mesh(mesh: &TriangleMesh, n: usize, seed: u64) -> Result<Vec<Point3<f32>>> {
    let cloud = cloud::sampling::sample_points_uniformly(mesh, n, seed)?;
    Ok(cloud.points().to_vec())
}

/// `n` points drawn uniformly with replacement from `gt`, from `seed` (see the module
/// documentation for why this is only a stand-in).
pub fn oracle_from_points(gt: &[Point3<f32>], n: usize, seed: u64) -> Result<Vec<Point3<f32>>> {
    if gt.is_empty() || n == 0 {
        return Err(invalid(
            "oracle",
            format!(
                "need a non-empty ground truth and n ≥ 1 (got {} points, n = {n})",
                gt.len()
            ),
        ));
    }
    if let Some(i) = gt
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(invalid(
            "oracle",
            format!("ground-truth point {i} is not finite"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok((0..n).map(|_| gt[rng.random_range(0..gt.len())]).collect())
}
