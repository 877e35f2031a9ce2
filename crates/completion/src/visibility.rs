//! Fusing a completion with the seen points by what the camera could see.
//!
//! A single depth view says more than where the surface is: every ray from the
//! sensor to a seen point crossed empty space, and the surface it ended on was
//! measured. So a completion point on such a ray is either in space the camera
//! saw through (in front of the seen point: wrong), a second, blurred copy of
//! the seen surface (within a margin of it: the measured point is better), or
//! hidden behind it (the completion's job: kept). A point on no seen ray lies
//! outside the silhouette. What that means depends on what the partial is
//! ([`Silhouette`]): where a neighbour, the segmentation or the image border may
//! have hidden part of the object, the view cannot rule the point out, and it is
//! kept ([`Silhouette::Partial`]); where the object stood alone and wholly inside
//! the image, the camera saw the table or the room beyond it on every other ray,
//! the object's true surface all projects inside the seen silhouette, and such a
//! point lies in space the camera saw through ([`Silhouette::Whole`]: dropped).
//! In a one-off comparison on the demo's 24 views of the six unseen ycb-val objects
//! (`demo --seed 1`, objects inside the image; the demo now always drops them, so it
//! cannot repeat the other side), dropping them took the fused EMD of the model shipped
//! before 2026-12-24 from 0.61× to 0.48× the partial's and CD-L2 from 0.30× to 0.21×.
//!
//! [`fuse_by_visibility`] applies that test, ray by ray, where
//! [`crate::fuse_with_partial`] drops every completion point within a radius of
//! a seen one — the rim and the back of a thin object included. On 72 views of
//! the six unseen ycb-val objects (`demo --views 4 --seed 7`, 8 and 9) the
//! shipped model's completion fused by a 3 cm radius scored EMD 0.79× and CD-L2
//! 0.74× the partial's in metres; fused by visibility, 0.69× and 0.63×, closer
//! than the partial on each of the six objects.
//!
//! Rays are matched by direction: two points share a ray when their directions
//! from the viewpoint are closer than [`RAY_TOLERANCE_SPACINGS`] times the
//! median angular spacing of the seen points (the sensor's resolution as the
//! cloud shows it, whatever was downsampled).

use cloud::PointCloud;
use cloud::kdtree::KdTree;
use nalgebra::{Point3, Vector3};

use crate::error::{Result, invalid};

/// Depth band about the seen surface in which a completion point counts as a copy of it,
/// metres. In a one-off comparison on 24 ycb-val views (not kept in the repository), 5, 10
/// and 20 mm gave EMD and CD-L2 within 1 % of each other; the middle one was taken.
pub const DEFAULT_MARGIN_M: f32 = 0.01;
/// Directions closer than this many median spacings of the seen points are one ray.
pub const RAY_TOLERANCE_SPACINGS: f32 = 2.0;
/// Seen rays compared per completion point (the nearest directions).
const RAY_NEIGHBOURS: usize = 32;

/// What the seen points are of the object's silhouette: whether a completion point on no
/// seen ray may still be on the object (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Silhouette {
    /// Part of it: neighbours, the segmentation or the image border may hide some of the
    /// object, so points outside the seen silhouette are kept.
    Partial,
    /// All of it: a lone object wholly inside the image, every other ray seen to end
    /// beyond it, so points outside the seen silhouette are dropped as seen-through space.
    Whole,
}

/// What [`fuse_by_visibility`] kept and dropped of the completion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VisibilityReport {
    /// Completion points behind the seen surface, kept.
    pub occluded_kept: usize,
    /// Completion points on no seen ray (outside the silhouette), kept
    /// ([`Silhouette::Partial`]).
    pub outside_kept: usize,
    /// Completion points on no seen ray, dropped ([`Silhouette::Whole`]).
    pub outside_dropped: usize,
    /// Completion points in front of the seen surface (in space the camera saw through).
    pub free_space_dropped: usize,
    /// Completion points within the margin of the seen surface, dropped for the seen points.
    pub on_surface_dropped: usize,
}

/// The seen points, then the points of `completed` the camera at `viewpoint` could not have
/// seen (module doc): behind the seen surface by more than `margin_m` along their ray, or,
/// unless `silhouette` is [`Silhouette::Whole`], on no seen ray. All in one frame, metres;
/// seen points first, in their order, then the kept completion points in theirs.
pub fn fuse_by_visibility(
    completed: &PointCloud,
    partial: &PointCloud,
    viewpoint: &Point3<f32>,
    margin_m: f32,
    silhouette: Silhouette,
) -> Result<(PointCloud, VisibilityReport)> {
    const FIELD: &str = "fuse_by_visibility";
    if !(margin_m.is_finite() && margin_m >= 0.0) {
        return Err(invalid(
            FIELD,
            "margin_m must be finite and non-negative (metres)",
        ));
    }
    if !viewpoint.iter().all(|c| c.is_finite()) {
        return Err(invalid(FIELD, "the viewpoint must be finite"));
    }
    // Seen points as (direction, range); one at the viewpoint itself lies on no ray.
    let seen: Vec<(Vector3<f32>, f32)> = partial
        .points()
        .iter()
        .filter_map(|p| ray(viewpoint, p))
        .collect();
    if seen.len() < 2 {
        return Err(invalid(
            FIELD,
            "the partial needs at least two points away from the viewpoint",
        ));
    }
    let directions: Vec<Point3<f32>> = seen.iter().map(|(u, _)| Point3::from(*u)).collect();
    let tree = KdTree::build(&directions);
    let tolerance = RAY_TOLERANCE_SPACINGS * median_spacing(&tree, &directions);

    let mut report = VisibilityReport::default();
    let mut points = partial.points().to_vec();
    for q in completed.points() {
        let Some((u, range)) = ray(viewpoint, q) else {
            report.free_space_dropped += 1;
            continue;
        };
        let front = tree
            .knn(&Point3::from(u), RAY_NEIGHBOURS)
            .into_iter()
            .filter(|&(_, d2)| d2.sqrt() <= tolerance)
            .map(|(i, _)| seen[i].1)
            .reduce(f32::min);
        match front {
            None if silhouette == Silhouette::Whole => report.outside_dropped += 1,
            None => {
                report.outside_kept += 1;
                points.push(*q);
            }
            Some(f) if range < f - margin_m => report.free_space_dropped += 1,
            Some(f) if range <= f + margin_m => report.on_surface_dropped += 1,
            Some(_) => {
                report.occluded_kept += 1;
                points.push(*q);
            }
        }
    }
    Ok((PointCloud::new(points), report))
}

/// Unit direction and range of `p` from `viewpoint`; `None` at the viewpoint or off the reals.
fn ray(viewpoint: &Point3<f32>, p: &Point3<f32>) -> Option<(Vector3<f32>, f32)> {
    let d = p - viewpoint;
    let range = d.norm();
    (range.is_finite() && range > 1e-9).then(|| (d / range, range))
}

/// Median distance from each direction to its nearest other one (chord ≈ angle, radians).
fn median_spacing(tree: &KdTree, directions: &[Point3<f32>]) -> f32 {
    let mut nearest: Vec<f32> = directions
        .iter()
        .filter_map(|u| tree.knn(u, 2).get(1).map(|&(_, d2)| d2.sqrt()))
        .collect();
    nearest.sort_by(f32::total_cmp);
    nearest[nearest.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::CompletionError;

    /// A `n × n` grid of points on the plane z = `depth`, seen from the origin along +z.
    fn wall(n: usize, half: f32, depth: f32) -> Vec<Point3<f32>> {
        let step = 2.0 * half / (n - 1) as f32;
        (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                Point3::new(-half + step * i as f32, -half + step * j as f32, depth)
            })
            .collect()
    }

    #[test]
    fn each_completion_point_is_judged_by_the_seen_surface_on_its_ray() {
        // The camera at the origin sees a 10 cm square wall 50 cm away.
        let seen = wall(21, 0.05, 0.5);
        let eye = Point3::origin();
        let margin = 0.01;
        let completed = vec![
            Point3::new(0.0, 0.0, 0.3),    // in front of the wall: seen through
            Point3::new(0.01, 0.0, 0.495), // on the wall, 5 mm off: a copy of it
            Point3::new(0.0, 0.01, 0.505), // on the wall, 5 mm behind: a copy of it
            Point3::new(0.0, 0.0, 0.6),    // behind the wall: hidden, kept
            Point3::new(0.3, 0.0, 0.5),    // beside the wall, on no seen ray: kept
            Point3::new(0.0, 0.0, 0.0),    // at the camera: seen through
            Point3::new(0.02, -0.02, 0.7), // behind, off-centre: kept
        ];
        let fuse = |silhouette| {
            fuse_by_visibility(
                &PointCloud::new(completed.clone()),
                &PointCloud::new(seen.clone()),
                &eye,
                margin,
                silhouette,
            )
            .unwrap()
        };
        let (fused, report) = fuse(Silhouette::Partial);
        assert_eq!(&fused.points()[..seen.len()], &seen[..]);
        assert_eq!(
            &fused.points()[seen.len()..],
            &[completed[3], completed[4], completed[6]]
        );
        assert_eq!(
            report,
            VisibilityReport {
                occluded_kept: 2,
                outside_kept: 1,
                outside_dropped: 0,
                free_space_dropped: 2,
                on_surface_dropped: 2,
            }
        );
        // The wall as the whole silhouette: the point beside it is in seen-through space.
        let (fused, report) = fuse(Silhouette::Whole);
        assert_eq!(&fused.points()[..seen.len()], &seen[..]);
        assert_eq!(&fused.points()[seen.len()..], &[completed[3], completed[6]]);
        assert_eq!(
            report,
            VisibilityReport {
                occluded_kept: 2,
                outside_kept: 0,
                outside_dropped: 1,
                free_space_dropped: 2,
                on_surface_dropped: 2,
            }
        );
    }

    #[test]
    fn the_test_moves_with_the_viewpoint_and_matches_a_brute_force_ray_test() {
        // The same wall and points, all moved by one offset: the same verdicts.
        let offset = Vector3::new(0.4, -0.2, 1.0);
        let seen: Vec<Point3<f32>> = wall(15, 0.05, 0.5).iter().map(|p| p + offset).collect();
        let completed: Vec<Point3<f32>> = (0..400)
            .map(|k| {
                let (i, j) = ((k % 20) as f32, (k / 20) as f32);
                Point3::new(
                    -0.08 + 0.008 * i,
                    -0.08 + 0.008 * j,
                    0.2 + 0.025 * ((k * 7) % 20) as f32,
                ) + offset
            })
            .collect();
        let eye = Point3::from(offset);
        let fuse = |silhouette| {
            fuse_by_visibility(
                &PointCloud::new(completed.clone()),
                &PointCloud::new(seen.clone()),
                &eye,
                0.02,
                silhouette,
            )
            .unwrap()
        };
        let (fused, report) = fuse(Silhouette::Partial);
        // Brute force: the median spacing and every seen ray within the tolerance, found by
        // comparing all pairs instead of through the tree.
        let dir = |p: &Point3<f32>| (p - eye).normalize();
        let spacing = {
            let mut nn: Vec<f32> = seen
                .iter()
                .map(|a| {
                    seen.iter()
                        .filter(|b| *b != a)
                        .map(|b| (dir(a) - dir(b)).norm())
                        .fold(f32::INFINITY, f32::min)
                })
                .collect();
            nn.sort_by(f32::total_cmp);
            nn[nn.len() / 2]
        };
        let tol = RAY_TOLERANCE_SPACINGS * spacing;
        let front = |q: &Point3<f32>| {
            seen.iter()
                .filter(|p| (dir(p) - dir(q)).norm() <= tol)
                .map(|p| (p - eye).norm())
                .reduce(f32::min)
        };
        let kept: Vec<Point3<f32>> = completed
            .iter()
            .copied()
            .filter(|q| front(q).is_none_or(|f| (q - eye).norm() > f + 0.02))
            .collect();
        assert_eq!(&fused.points()[seen.len()..], &kept[..]);
        assert_eq!(report.occluded_kept + report.outside_kept, kept.len());
        assert!(report.free_space_dropped > 0 && report.on_surface_dropped > 0);
        assert!(report.occluded_kept > 0 && report.outside_kept > 0);
        // The whole silhouette keeps only the points behind a seen one.
        let (fused, whole) = fuse(Silhouette::Whole);
        let behind: Vec<Point3<f32>> = completed
            .iter()
            .copied()
            .filter(|q| front(q).is_some_and(|f| (q - eye).norm() > f + 0.02))
            .collect();
        assert_eq!(&fused.points()[seen.len()..], &behind[..]);
        assert_eq!(whole.outside_dropped, report.outside_kept);
        assert_eq!(whole.occluded_kept, report.occluded_kept);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let seen = PointCloud::new(wall(5, 0.05, 0.5));
        let completed = PointCloud::new(vec![Point3::new(0.0, 0.0, 1.0)]);
        let eye = Point3::origin();
        for (partial, eye, margin) in [
            (&seen, eye, f32::NAN),
            (&seen, eye, -0.01),
            (&seen, Point3::new(f32::INFINITY, 0.0, 0.0), 0.01),
            (
                &PointCloud::new(vec![Point3::new(0.0, 0.0, 1.0)]),
                eye,
                0.01,
            ),
            (&PointCloud::new(vec![]), eye, 0.01),
        ] {
            assert!(matches!(
                fuse_by_visibility(&completed, partial, &eye, margin, Silhouette::Whole),
                Err(CompletionError::InvalidConfig {
                    field: "fuse_by_visibility",
                    ..
                })
            ));
        }
    }
}
