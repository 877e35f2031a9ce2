//! The points between the fingers, in the hand frame: PointNetGPD's input.
//!
//! The closing region is the box of [`HandGeometry`]'s documentation:
//! x ∈ [0, hand_depth], |y| ≤ width/2, |z| ≤ hand_height/2 in the hand frame
//! (origin at the palm centre, x approach, y closing; bounds inclusive).
//! PointNetGPD's own training crop (`model/dataset.py`, `collect_pc`) is a
//! smaller box centred between the contacts (half sizes width/4, width/2,
//! width/4, and it drops grasps with fewer than 50 points); this crate uses
//! the full region the fingers sweep, which is what GPG-style proposals see.

use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The points of `points` (object frame, metres) inside the closing region of
/// `grasp`, expressed in the hand frame, in input order.
pub fn points_in_closing_region(
    points: &[Point3<f32>],
    grasp: &Grasp,
    hand: &HandGeometry,
) -> Vec<Point3<f32>> {
    let to_hand = grasp.pose.inverse();
    let (half_w, half_h) = (0.5 * grasp.width, 0.5 * hand.hand_height);
    points
        .iter()
        .map(|p| to_hand * p)
        .filter(|q| {
            q.x >= 0.0 && q.x <= hand.hand_depth && q.y.abs() <= half_w && q.z.abs() <= half_h
        })
        .collect()
}

/// Exactly `n` of `points`, as PointNetGPD: a random subset without
/// replacement when there are more, a draw with replacement when there are
/// fewer (or as many). Empty when `points` is empty or `n` is 0.
pub fn resample_points(points: &[Point3<f32>], n: usize, seed: u64) -> Vec<Point3<f32>> {
    if points.is_empty() || n == 0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    if points.len() > n {
        // Partial Fisher–Yates over indices.
        let mut idx: Vec<usize> = (0..points.len()).collect();
        for i in 0..n {
            let j = rng.random_range(i..idx.len());
            idx.swap(i, j);
        }
        idx[..n].iter().map(|&i| points[i]).collect()
    } else {
        (0..n)
            .map(|_| points[rng.random_range(0..points.len())])
            .collect()
    }
}
