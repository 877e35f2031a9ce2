//! Cutting one object out of a camera's whole view: crop boxes, the dominant plane by RANSAC,
//! Euclidean clusters, and the table-top recipe that chains them ([`segment_tabletop_object`]).
//!
//! A real depth camera sees the table, the wall and the object together; the completion
//! network completes one object. These are the steps PCL users chain from `CropBox`,
//! `SACSegmentation` (`SACMODEL_PLANE`, `SAC_RANSAC`) and `EuclideanClusterExtraction`, and
//! Open3D users from `crop` and `segment_plane`, with the same meanings:
//!
//! - [`crop_box`] keeps points inside an axis-aligned box, bounds included (Open3D's `crop`).
//! - [`segment_plane`] fits the plane with the most points within `distance_threshold_m`
//!   (inliers: `|n·p + d| ≤ threshold`, as Open3D) from seeded three-point samples, then
//!   refits it by least squares on its inliers and recounts them (Open3D refits too). Unlike
//!   Open3D the samples come from a seeded generator, so the result is the same every run.
//! - [`euclidean_clusters`] are the connected components of the graph joining points closer
//!   than `tolerance_m` (strictly, kd-tree radius semantics), as PCL's
//!   `EuclideanClusterExtraction`; components smaller than `min_points` are dropped.
//!
//! Lengths are metres. Indices returned are ascending within each set.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{CloudError, Result};
use crate::kdtree::KdTree;
use crate::normals::principal_normal;
use crate::point_cloud::{PointCloud, check_finite_points};

/// The points of `cloud` with `min ≤ p ≤ max` in every coordinate (metres), and their indices.
///
/// Errors: a bound that is not finite, `min > max` on an axis.
pub fn crop_box(
    cloud: &PointCloud,
    min: &Point3<f32>,
    max: &Point3<f32>,
) -> Result<(PointCloud, Vec<usize>)> {
    for k in 0..3 {
        if !min[k].is_finite() || !max[k].is_finite() || min[k] > max[k] {
            return Err(CloudError::invalid(
                "crop box",
                format!(
                    "needs finite bounds with min ≤ max on every axis, got min {:?} max {:?}",
                    [min.x, min.y, min.z],
                    [max.x, max.y, max.z]
                ),
            ));
        }
    }
    let keep: Vec<usize> = cloud
        .points()
        .iter()
        .enumerate()
        .filter(|(_, p)| (0..3).all(|k| p[k] >= min[k] && p[k] <= max[k]))
        .map(|(i, _)| i)
        .collect();
    Ok((cloud.select(&keep), keep))
}

/// A plane `normal · p + d = 0` (unit normal, metres) and the points within the threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// Unit normal, oriented so that the frame's origin lies on its positive side (`d ≥ 0`):
    /// for a cloud in a camera frame it points towards the sensor, i.e. up off a table.
    pub normal: Vector3<f32>,
    /// Offset, metres: the origin's signed distance to the plane.
    pub d: f32,
    /// Indices of the points with `|normal · p + d| ≤ distance_threshold_m`, ascending.
    pub inliers: Vec<usize>,
}

impl PlaneFit {
    /// Signed distance of `p` to the plane, metres (positive on the origin's side).
    pub fn signed_distance(&self, p: &Point3<f32>) -> f32 {
        self.normal.dot(&p.coords) + self.d
    }
}

/// Settings of [`segment_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneRansac {
    /// A point within this distance of a plane supports it, metres.
    pub distance_threshold_m: f32,
    /// Three-point samples tried.
    pub iterations: usize,
    /// Seeds the samples.
    pub seed: u64,
}

impl Default for PlaneRansac {
    /// 5 mm (a structured-light sensor's noise at a metre), 1000 samples, seed 0.
    fn default() -> Self {
        PlaneRansac {
            distance_threshold_m: 0.005,
            iterations: 1000,
            seed: 0,
        }
    }
}

/// The plane supported by the most points of `cloud` (RANSAC, then a least-squares refit on
/// its inliers); `None` when the cloud has fewer than three points or every sample is
/// degenerate (all points on a line).
///
/// Errors: a threshold that is not positive and finite, zero iterations, non-finite points.
pub fn segment_plane(cloud: &PointCloud, settings: &PlaneRansac) -> Result<Option<PlaneFit>> {
    let t = settings.distance_threshold_m;
    if !t.is_finite() || t <= 0.0 {
        return Err(CloudError::invalid(
            "distance_threshold_m",
            format!("must be a positive number of metres, got {t}"),
        ));
    }
    if settings.iterations == 0 {
        return Err(CloudError::invalid("iterations", "must be at least 1"));
    }
    let points = cloud.points();
    check_finite_points(points)?;
    let n = points.len();
    if n < 3 {
        return Ok(None);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    // Draw every sample first so the counting can run in parallel and stay deterministic.
    let samples: Vec<[usize; 3]> = (0..settings.iterations)
        .map(|_| {
            let a = rng.random_range(0..n);
            let mut b = rng.random_range(0..n - 1);
            b += usize::from(b >= a);
            let (lo, hi) = (a.min(b), a.max(b));
            let mut c = rng.random_range(0..n - 2);
            c += usize::from(c >= lo);
            c += usize::from(c >= hi);
            [a, b, c]
        })
        .collect();
    let best = samples
        .par_iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let (normal, d) = plane_through(&points[s[0]], &points[s[1]], &points[s[2]])?;
            let count = points
                .iter()
                .filter(|p| (normal.dot(&p.coords) + d).abs() <= t)
                .count();
            Some((count, i, normal, d))
        })
        // Most inliers; among equal counts the earliest sample, whatever the thread count.
        .reduce_with(|x, y| {
            if (y.0, std::cmp::Reverse(y.1)) > (x.0, std::cmp::Reverse(x.1)) {
                y
            } else {
                x
            }
        });
    let Some((_, _, normal, d)) = best else {
        return Ok(None);
    };
    let inliers = inliers_of(points, &normal, d, t);
    let (normal, d) = least_squares_plane(points, &inliers).unwrap_or((normal, d));
    let inliers = inliers_of(points, &normal, d, t);
    Ok(Some(oriented(PlaneFit { normal, d, inliers })))
}

fn inliers_of(points: &[Point3<f32>], normal: &Vector3<f32>, d: f32, t: f32) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| (normal.dot(&p.coords) + d).abs() <= t)
        .map(|(i, _)| i)
        .collect()
}

/// The plane through three points, `None` when they are (nearly) collinear.
fn plane_through(a: &Point3<f32>, b: &Point3<f32>, c: &Point3<f32>) -> Option<(Vector3<f32>, f32)> {
    let cross = (b - a).cross(&(c - a));
    let scale = (b - a).norm() * (c - a).norm();
    let len = cross.norm();
    // Also catches coincident points (scale 0) and NaN from overflow.
    if len.is_nan() || len <= 1e-6 * scale {
        return None;
    }
    let normal = cross / len;
    Some((normal, -normal.dot(&a.coords)))
}

/// The total-least-squares plane of `points[indices]` (see
/// [`crate::normals::principal_normal`]).
fn least_squares_plane(points: &[Point3<f32>], indices: &[usize]) -> Option<(Vector3<f32>, f32)> {
    let (normal, mean) = principal_normal(points, indices.iter().copied())?;
    Some((normal, (-normal.cast::<f64>().dot(&mean)) as f32))
}

fn oriented(mut plane: PlaneFit) -> PlaneFit {
    if plane.d < 0.0 {
        plane.normal = -plane.normal;
        plane.d = -plane.d;
    }
    plane
}

/// Connected components of `cloud` under "closer than `tolerance_m`" with at least
/// `min_points` points, largest first (equal sizes: the one holding the lowest index first);
/// each component's indices ascending.
///
/// Errors: a tolerance that is not positive and finite, `min_points = 0`, non-finite points.
pub fn euclidean_clusters(
    cloud: &PointCloud,
    tolerance_m: f32,
    min_points: usize,
) -> Result<Vec<Vec<usize>>> {
    if !tolerance_m.is_finite() || tolerance_m <= 0.0 {
        return Err(CloudError::invalid(
            "tolerance_m",
            format!("must be a positive number of metres, got {tolerance_m}"),
        ));
    }
    if min_points == 0 {
        return Err(CloudError::invalid("min_points", "must be at least 1"));
    }
    let points = cloud.points();
    check_finite_points(points)?;
    let tree = KdTree::build(points);
    let mut label = vec![usize::MAX; points.len()];
    let mut clusters = Vec::new();
    let mut frontier = Vec::new();
    for seed in 0..points.len() {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = clusters.len();
        label[seed] = id;
        frontier.push(seed);
        let mut members = vec![seed];
        while let Some(i) = frontier.pop() {
            for (j, _) in tree.within_radius_unsorted(&points[i], tolerance_m) {
                if label[j] == usize::MAX {
                    label[j] = id;
                    members.push(j);
                    frontier.push(j);
                }
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    clusters.retain(|c| c.len() >= min_points);
    // Stable: equal sizes keep the order of their lowest index.
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    Ok(clusters)
}

/// Settings of [`segment_tabletop_object`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TabletopSegmentation {
    /// The support plane's RANSAC.
    pub plane: PlaneRansac,
    /// The dominant plane is taken for the table only if it holds at least this share of
    /// the points; otherwise no plane is removed.
    pub min_plane_fraction: f32,
    /// Points closer than this are one object, metres.
    pub cluster_tolerance_m: f32,
    /// Smaller clusters are noise.
    pub min_cluster_points: usize,
}

impl Default for TabletopSegmentation {
    /// A 5 mm plane threshold, a table holding at least 10 % of the view, 1 cm clusters of at
    /// least 50 points.
    fn default() -> Self {
        TabletopSegmentation {
            plane: PlaneRansac::default(),
            min_plane_fraction: 0.1,
            cluster_tolerance_m: 0.01,
            min_cluster_points: 50,
        }
    }
}

/// What [`segment_tabletop_object`] kept and why.
#[derive(Debug, Clone, PartialEq)]
pub struct TabletopObject {
    /// Indices into the input of the object's points, ascending.
    pub indices: Vec<usize>,
    /// The table removed, if one was found.
    pub plane: Option<PlaneFit>,
    /// Points left after the table and everything behind it were removed.
    pub above_plane: usize,
    /// How far above the plane a point had to be to stay, metres: the larger of the RANSAC
    /// threshold and three times the table's measured noise ([`table_noise_sigma`]).
    pub table_band_m: f32,
    /// Sizes of all clusters found, largest (the object) first.
    pub cluster_sizes: Vec<usize>,
}

/// The largest object standing on the dominant plane of a camera-frame cloud: removes the
/// plane (when it holds at least `min_plane_fraction` of the points) with a band of three
/// times its measured noise (at least the RANSAC threshold) and every point on its
/// far side from the sensor, clusters the rest, and keeps the largest cluster. `None` when
/// no cluster has `min_cluster_points` points.
///
/// The cloud should be in the sensor's frame (origin at the camera, as a depth camera's
/// `PointCloud2` is), so that "the camera's side of the table" is the origin's side.
pub fn segment_tabletop_object(
    cloud: &PointCloud,
    settings: &TabletopSegmentation,
) -> Result<Option<TabletopObject>> {
    let f = settings.min_plane_fraction;
    if !(0.0..=1.0).contains(&f) {
        return Err(CloudError::invalid(
            "min_plane_fraction",
            format!("must lie in [0, 1], got {f}"),
        ));
    }
    let plane = segment_plane(cloud, &settings.plane)?
        .filter(|p| p.inliers.len() as f32 >= f * cloud.len() as f32);
    let t = settings.plane.distance_threshold_m;
    // A noisy sensor scatters table points past a fixed band, densely enough at a few mm of
    // noise to join into one cluster with the object; three measured σ keep ~0.1 % of them.
    let band = plane.as_ref().map_or(t, |p| {
        t.max(3.0 * table_noise_sigma(cloud.points(), p, 3.0 * t))
    });
    let candidates: Vec<usize> = match &plane {
        Some(plane) => cloud
            .points()
            .iter()
            .enumerate()
            .filter(|(_, p)| plane.signed_distance(p) > band)
            .map(|(i, _)| i)
            .collect(),
        None => (0..cloud.len()).collect(),
    };
    let rest = cloud.select(&candidates);
    let clusters = euclidean_clusters(
        &rest,
        settings.cluster_tolerance_m,
        settings.min_cluster_points,
    )?;
    let Some(largest) = clusters.first() else {
        return Ok(None);
    };
    Ok(Some(TabletopObject {
        indices: largest.iter().map(|&i| candidates[i]).collect(),
        plane,
        above_plane: candidates.len(),
        table_band_m: band,
        cluster_sizes: clusters.iter().map(Vec::len).collect(),
    }))
}

/// A robust estimate of the depth noise of `plane`'s points, metres: 1.4826 × the median
/// absolute distance to the plane of the points within `window_m` of it (the MAD, which is σ
/// for Gaussian noise and ignores the few object points inside the window). 0 when none is.
pub fn table_noise_sigma(points: &[Point3<f32>], plane: &PlaneFit, window_m: f32) -> f32 {
    let mut residuals: Vec<f32> = points
        .iter()
        .map(|p| plane.signed_distance(p).abs())
        .filter(|r| *r <= window_m)
        .collect();
    if residuals.is_empty() {
        return 0.0;
    }
    let mid = residuals.len() / 2;
    let (_, median, _) = residuals.select_nth_unstable_by(mid, f32::total_cmp);
    1.482_6 * *median
}
