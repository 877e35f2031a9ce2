//! Snapping a completion onto the points it was completed from.
//!
//! The network places its output through an *estimated* normalisation
//! (`inference`): a centre and scale guessed from the partial alone. Its error
//! moves the whole completion by a few centimetres, while the seen surface says
//! exactly where the object is: every observed point should lie on the
//! completed surface. [`snap_to_partial`] finds the translation that best puts
//! them there — a translation-only ICP from the partial to the completion, with
//! the worst-matched quarter of the partial ignored each round (occlusion
//! edges, sensor outliers and parts the network left out) — and returns the
//! moved completion. Rotation and scale are left alone: with one side seen they
//! are poorly constrained, and the network's guess of them is better than a
//! fit to half a shape. Metres in, metres out.
//!
//! [`fuse_with_partial`] then trusts each source where it is best: the
//! observed points where the camera saw, the completion only where it did
//! not (the MSN-fusion idea, input ∪ output, without its refinement net).

use cloud::PointCloud;
use cloud::kdtree::KdTree;
use nalgebra::Vector3;

use crate::error::{Result, invalid};

/// ICP rounds; the shift settles in 3–5 on the procedural views.
const ROUNDS: usize = 8;
/// Fraction of partial points (best matched first) each round fits to.
const KEEP: f64 = 0.75;
/// Stop once a round moves the completion less than this, metres.
const SETTLED_M: f64 = 1e-5;

/// The translation (metres) that was applied and how well the partial fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapReport {
    /// Completion moved by this much, metres.
    pub translation: Vector3<f32>,
    /// Mean distance from the kept partial points to the completion before and after, metres.
    pub mean_distance_before_m: f64,
    /// The same after the snap, metres.
    pub mean_distance_after_m: f64,
    /// ICP rounds run until the shift settled or the cap was reached.
    pub rounds: usize,
}

/// `completed` translated so that `partial` lies on it as well as a shift can make it
/// (module doc). Both in the same frame, metres.
pub fn snap_to_partial(
    completed: &PointCloud,
    partial: &PointCloud,
) -> Result<(PointCloud, SnapReport)> {
    if completed.is_empty() || partial.is_empty() {
        return Err(invalid(
            "snap_to_partial",
            "both the completion and the partial need points",
        ));
    }
    let tree = KdTree::build(completed.points());
    let mut shift = Vector3::<f64>::zeros();
    let mut first = None;
    let mut last = 0.0;
    let mut rounds = 0;
    let keep = ((partial.len() as f64 * KEEP).ceil() as usize).clamp(1, partial.len());
    for _ in 0..ROUNDS {
        rounds += 1;
        // Residuals of the partial moved by −shift against the fixed tree (the same as the
        // completion moved by +shift against the partial).
        let mut residuals: Vec<(f64, Vector3<f64>)> = partial
            .points()
            .iter()
            .filter_map(|p| {
                let q = p.coords.cast::<f64>() - shift;
                let qf = nalgebra::Point3::from(q.cast::<f32>());
                tree.nearest(&qf).map(|(i, _)| {
                    let d = q - completed.points()[i].coords.cast::<f64>();
                    (d.norm(), d)
                })
            })
            .collect();
        residuals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let kept = &residuals[..keep.min(residuals.len())];
        let mean_distance = kept.iter().map(|r| r.0).sum::<f64>() / kept.len().max(1) as f64;
        first.get_or_insert(mean_distance);
        last = mean_distance;
        let step = kept.iter().map(|r| r.1).sum::<Vector3<f64>>() / kept.len().max(1) as f64;
        shift += step;
        if step.norm() < SETTLED_M {
            break;
        }
    }
    let t = shift.cast::<f32>();
    let moved = PointCloud::new(completed.points().iter().map(|p| p + t).collect());
    Ok((
        moved,
        SnapReport {
            translation: t,
            mean_distance_before_m: first.unwrap_or(0.0),
            mean_distance_after_m: last,
            rounds,
        },
    ))
}

/// The partial's points, plus the points of `completed` farther than
/// `radius_m` from every partial point: the seen surface exactly as measured,
/// the unseen part from the completion. Near the seen surface a completion is
/// a second, blurred copy of it, a phantom wall a centimetre off the real one
/// that a grasp planner would close its fingers on. Both clouds in the same
/// frame, metres; partial points come first, in their order.
pub fn fuse_with_partial(
    completed: &PointCloud,
    partial: &PointCloud,
    radius_m: f32,
) -> Result<PointCloud> {
    if partial.is_empty() {
        return Err(invalid("fuse_with_partial", "the partial needs points"));
    }
    if !(radius_m.is_finite() && radius_m >= 0.0) {
        return Err(invalid(
            "fuse_with_partial",
            "radius_m must be finite and non-negative (metres)",
        ));
    }
    let tree = KdTree::build(partial.points());
    let r2 = radius_m * radius_m;
    let mut points = partial.points().to_vec();
    points.extend(
        completed
            .points()
            .iter()
            .filter(|p| tree.nearest(p).is_none_or(|(_, d2)| d2 > r2)),
    );
    Ok(PointCloud::new(points))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::CompletionError;
    use nalgebra::Point3;

    fn sphere(n: usize, r: f32, c: Vector3<f32>) -> Vec<Point3<f32>> {
        // Fibonacci sphere: even, deterministic.
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let rho = (1.0 - z * z).sqrt();
                let a = golden * i as f32;
                Point3::from(c + r * Vector3::new(rho * a.cos(), rho * a.sin(), z))
            })
            .collect()
    }

    #[test]
    fn a_shifted_completion_is_moved_back_onto_the_seen_half() {
        let truth = sphere(2000, 0.05, Vector3::zeros());
        // The camera sees the half facing −x, with a few outliers.
        let mut seen: Vec<Point3<f32>> = truth.iter().filter(|p| p.x < 0.0).copied().collect();
        seen.extend((0..10).map(|i| Point3::new(-0.2, 0.01 * i as f32, 0.0)));
        let offset = Vector3::new(0.012, -0.008, 0.005);
        let completed = PointCloud::new(sphere(500, 0.05, offset));
        let (moved, report) = snap_to_partial(&completed, &PointCloud::new(seen)).unwrap();
        assert!(
            (report.translation + offset).norm() < 0.002,
            "{:?} should undo {offset:?}",
            report.translation
        );
        assert!(
            report.mean_distance_after_m < 0.6 * report.mean_distance_before_m,
            "{report:?}"
        );
        let centroid = moved
            .points()
            .iter()
            .map(|p| p.coords)
            .sum::<Vector3<f32>>()
            / 500.0;
        assert!(centroid.norm() < 0.002, "{centroid:?}");
    }

    #[test]
    fn fusion_keeps_every_seen_point_and_only_the_unseen_part_of_the_completion() {
        let truth = sphere(2000, 0.05, Vector3::zeros());
        let seen: Vec<Point3<f32>> = truth.iter().filter(|p| p.x < 0.0).copied().collect();
        // A completion 4 mm too large: near the seen half it is a phantom shell.
        let completed = PointCloud::new(sphere(800, 0.054, Vector3::zeros()));
        let radius = 0.01;
        let fused = fuse_with_partial(&completed, &PointCloud::new(seen.clone()), radius).unwrap();
        assert_eq!(&fused.points()[..seen.len()], &seen[..]);
        let added = &fused.points()[seen.len()..];
        // Brute force: each added point is farther than the radius from every seen point,
        // and each dropped completion point is within it of one.
        let far = |p: &Point3<f32>| seen.iter().all(|s| (s - p).norm() > radius);
        assert!(added.iter().all(far));
        assert_eq!(
            added.len(),
            completed.points().iter().filter(|p| far(p)).count()
        );
        assert!(
            added.iter().all(|p| p.x > -0.01),
            "kept a phantom on the seen side"
        );
        assert!(added.len() > 300, "{} of 800 kept", added.len());
        assert!(matches!(
            fuse_with_partial(&completed, &PointCloud::new(vec![]), radius),
            Err(CompletionError::InvalidConfig {
                field: "fuse_with_partial",
                ..
            })
        ));
        assert!(matches!(
            fuse_with_partial(&completed, &PointCloud::new(seen), f32::NAN),
            Err(CompletionError::InvalidConfig { .. })
        ));
    }

    #[test]
    fn a_completion_already_in_place_stays_put_and_empty_input_is_refused() {
        let truth = sphere(1000, 0.04, Vector3::new(0.3, 0.1, 0.05));
        let seen: Vec<Point3<f32>> = truth.iter().filter(|p| p.z > 0.05).copied().collect();
        let completed = PointCloud::new(truth.clone());
        let (_, report) = snap_to_partial(&completed, &PointCloud::new(seen)).unwrap();
        assert!(report.translation.norm() < 5e-4, "{report:?}");
        assert!(matches!(
            snap_to_partial(&PointCloud::new(vec![]), &completed),
            Err(CompletionError::InvalidConfig {
                field: "snap_to_partial",
                ..
            })
        ));
        assert!(matches!(
            snap_to_partial(&completed, &PointCloud::new(vec![])),
            Err(CompletionError::InvalidConfig {
                field: "snap_to_partial",
                ..
            })
        ));
    }
}
