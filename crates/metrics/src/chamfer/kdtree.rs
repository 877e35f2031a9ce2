//! Nearest neighbours by k-d tree ([`cloud::kdtree::KdTree`]) for clouds too
//! large for the O(N·M) [`super::kernel`]: O((N + M) log) instead.
//!
//! Ties go to the lowest index as in the brute force, which is what
//! [`KdTree::nearest`] promises.

use cloud::kdtree::KdTree;
use nalgebra::Point3;

use super::kernel::Nearest;

pub(crate) fn nearest_both_ways(pred: &[Point3<f32>], gt: &[Point3<f32>]) -> Option<Nearest> {
    Some(Nearest {
        pred_to_gt: nearest_in(gt, pred)?,
        gt_to_pred: nearest_in(pred, gt)?,
    })
}

/// For every query, the index of its nearest target; `None` if a query finds
/// nothing (empty or non-finite input, which the caller has ruled out) or an
/// index does not fit `u32` (the caller falls back to brute force).
fn nearest_in(targets: &[Point3<f32>], queries: &[Point3<f32>]) -> Option<Vec<u32>> {
    let tree = KdTree::build(targets);
    queries
        .iter()
        .map(|q| tree.nearest(q).and_then(|(i, _)| u32::try_from(i).ok()))
        .collect()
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
