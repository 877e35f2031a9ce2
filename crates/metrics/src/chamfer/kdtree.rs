//! Nearest neighbours by k-d tree (kiddo's `ImmutableKdTree`) for clouds too
//! large for the O(N·M) [`super::kernel`]: O((N + M) log) instead.
//!
//! Ties go to the lowest index as in the brute force: each query asks for the
//! two nearest points, and only when their distances are equal does it
//! collect every point at that distance and take the lowest index.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use super::kernel::Nearest;

pub(crate) fn nearest_both_ways(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Option<Nearest> {
    Some(Nearest {
        pred_to_gt: nearest_in(gt, pred)?,
        gt_to_pred: nearest_in(pred, gt)?,
    })
}

/// For every query, the index of its nearest target; `None` if the tree
/// cannot be built (the caller falls back to brute force).
fn nearest_in(targets: &[Point3<f32>], queries: &[Point3<f32>]) -> Option<Vec<u32>> {
    let points: Vec<[f32; 3]> = targets.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&points).ok()?;
    let two = NonZero::new(2).unwrap_or(NonZero::<usize>::MIN);
    let nearest = queries
        .iter()
        .map(|q| {
            let q = [q.x, q.y, q.z];
            let found = tree
                .query(&q)
                .nearest_n::<SquaredEuclidean<f32>>(two)
                .execute();
            match found.as_slice() {
                [first, second, ..] if first.distance == second.distance => tree
                    .query(&q)
                    .within::<SquaredEuclidean<f32>>(first.distance)
                    .execute()
                    .iter()
                    .filter(|r| r.distance == first.distance)
                    .map(|r| r.item)
                    .min()
                    .unwrap_or(first.item),
                [first, ..] => first.item,
                [] => 0,
            }
        })
        .collect();
    Some(nearest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chamfer::kernel::brute_force;

    fn lattice(n: usize, step: f32, salt: u32) -> Vec<Point3<f32>> {
        // Small integer lattice points: many exact ties and duplicates.
        (0..n as u32)
            .map(|i| {
                let h = i.wrapping_mul(2654435761).wrapping_add(salt);
                let c = |s: u32| ((h >> s) % 7) as f32 * step;
                Point3::new(c(0), c(5), c(11))
            })
            .collect()
    }

    #[test]
    fn kd_tree_and_brute_force_agree_including_ties() {
        for (n, m, step) in [
            (1, 1, 1.0),
            (3, 200, 0.5),
            (500, 400, 0.25),
            (1000, 37, 1.0),
        ] {
            let (pred, gt) = (lattice(n, step, 1), lattice(m, step, 99));
            let tree = nearest_both_ways(&pred, &gt).unwrap();
            assert_eq!(tree, brute_force(&pred, &gt), "sizes {n}×{m}");
        }
    }

    #[test]
    fn ties_resolve_to_the_lowest_index() {
        let gt = [
            Point3::new(1.0f32, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
        ];
        let pred = [Point3::new(0.0f32, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let tree = nearest_both_ways(&pred, &gt).unwrap();
        assert_eq!(tree.pred_to_gt, vec![0, 0]);
        assert_eq!(tree, brute_force(&pred, &gt));
    }
}
