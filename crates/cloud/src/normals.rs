//! Normal estimation by local PCA, and orienting normals towards a camera.
//!
//! Follows Open3D's `EstimateNormals` / `OrientNormalsTowardsCameraLocation`
//! (`cpp/open3d/geometry/EstimateNormals.cpp`): each point's neighbourhood
//! (itself included) is found with a [`NeighborSearch`], its 3×3 covariance is
//! accumulated in f64, and the normal is the eigenvector of the smallest
//! eigenvalue (nalgebra's `SymmetricEigen`). If the cloud already had normals,
//! each new normal is flipped to agree with the old one, as in Open3D; otherwise
//! the sign is whatever the eigen-solver returns, so orient afterwards.
//!
//! Where PCA has no answer (fewer than 3 neighbours, or all neighbours at one
//! spot) the previous normal is kept, or `+z` when there was none. Open3D gives
//! `+z` (sign-matched to the previous normal) in the first case and the previous
//! normal in the second; keeping the previous normal in both loses less.
//!
//! Work is spread over rayon's pool; each point is computed independently, so the
//! result does not depend on the thread count.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use crate::error::{CloudError, Result};
use crate::kdtree::KdTree;
use crate::point_cloud::{PointCloud, check_finite_points};

/// Which neighbours define a point's local plane (Open3D's `KDTreeSearchParam*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeighborSearch {
    /// The `k` nearest points, the point itself included (`KDTreeSearchParamKNN`).
    Knn(usize),
    /// All points strictly within this many metres (`KDTreeSearchParamRadius`).
    Radius(f32),
    /// The `max_nn` nearest points, keeping those strictly within `radius` metres
    /// (`KDTreeSearchParamHybrid`, Open3D's recommended setting).
    Hybrid {
        /// Search radius, metres.
        radius: f32,
        /// Most neighbours kept.
        max_nn: usize,
    },
}

impl NeighborSearch {
    fn validate(&self) -> Result<()> {
        let radius_ok = |r: f32| r.is_finite() && r > 0.0;
        match *self {
            NeighborSearch::Knn(0) | NeighborSearch::Hybrid { max_nn: 0, .. } => Err(
                CloudError::invalid("search", "neighbour count must be at least 1"),
            ),
            NeighborSearch::Radius(r) | NeighborSearch::Hybrid { radius: r, .. }
                if !radius_ok(r) =>
            {
                Err(CloudError::invalid(
                    "search",
                    format!("radius must be a positive number of metres, got {r}"),
                ))
            }
            _ => Ok(()),
        }
    }

    fn neighbours(&self, tree: &KdTree, q: &Point3<f32>) -> Vec<(usize, f32)> {
        match *self {
            NeighborSearch::Knn(k) => tree.knn(q, k),
            NeighborSearch::Radius(r) => tree.within_radius_unsorted(q, r),
            NeighborSearch::Hybrid { radius, max_nn } => tree.knn_within_radius(q, max_nn, radius),
        }
    }
}

/// Estimates a unit normal for every point and stores them in `cloud`.
///
/// Errors: a zero neighbour count or non-positive radius, or non-finite points.
pub fn estimate_normals(cloud: &mut PointCloud, search: NeighborSearch) -> Result<()> {
    search.validate()?;
    check_finite_points(cloud.points())?;
    let points = cloud.points();
    let tree = KdTree::build(points);
    let previous = cloud.normals();
    let normals: Vec<Vector3<f32>> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let old = previous.and_then(|n| n.get(i)).copied();
            let nb = search.neighbours(&tree, p);
            match pca_normal(points, &nb) {
                Some(n) => match old {
                    Some(o) if n.dot(&o) < 0.0 => -n,
                    _ => n,
                },
                None => old.unwrap_or_else(Vector3::z),
            }
        })
        .collect();
    cloud.set_normals(Some(normals))
}

/// Flips every normal that points away from `camera` (a position in the cloud's
/// frame, metres) so that `n · (camera − p) ≥ 0`. A zero normal becomes the unit
/// direction to the camera (`+z` if the point sits at the camera), as in Open3D.
///
/// Errors: the cloud has no normals (estimate them first).
pub fn orient_normals_towards_camera_location(
    cloud: &mut PointCloud,
    camera: Point3<f32>,
) -> Result<()> {
    let points: Vec<Point3<f32>> = cloud.points().to_vec();
    let Some(normals) = cloud.normals_mut() else {
        return Err(CloudError::invalid(
            "cloud",
            "has no normals; call estimate_normals first",
        ));
    };
    for (n, p) in normals.iter_mut().zip(&points) {
        let to_camera = camera - p;
        if *n == Vector3::zeros() {
            *n = to_camera.try_normalize(0.0).unwrap_or_else(Vector3::z);
        } else if n.dot(&to_camera) < 0.0 {
            *n = -*n;
        }
    }
    Ok(())
}

/// Smallest-eigenvalue eigenvector of the neighbourhood covariance, or `None` when
/// it is undefined (fewer than 3 points, or no spread at all).
fn pca_normal(points: &[Point3<f32>], neighbours: &[(usize, f32)]) -> Option<Vector3<f32>> {
    principal_normal(points, neighbours.iter().map(|&(j, _)| j)).map(|(normal, _)| normal)
}

/// The unit eigenvector of the smallest eigenvalue of the covariance of `points[indices]`
/// and their mean (f64 sums), or `None` for fewer than 3 points or no spread at all: the
/// normal of their total-least-squares plane, which passes through the mean.
pub(crate) fn principal_normal(
    points: &[Point3<f32>],
    indices: impl ExactSizeIterator<Item = usize> + Clone,
) -> Option<(Vector3<f32>, Vector3<f64>)> {
    if indices.len() < 3 {
        return None;
    }
    let n = indices.len() as f64;
    let pts = indices.map(|j| points[j].coords.cast::<f64>());
    let mean = pts.clone().sum::<Vector3<f64>>() / n;
    let cov: Matrix3<f64> = pts
        .map(|p| {
            let d = p - mean;
            d * d.transpose()
        })
        .sum::<Matrix3<f64>>()
        / n;
    if cov.iter().all(|&c| c == 0.0) {
        return None;
    }
    let eigen = cov.symmetric_eigen();
    let (smallest, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eigen.eigenvectors.column(smallest).into_owned();
    v.try_normalize(0.0).map(|v| (v.cast::<f32>(), mean))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_few_neighbours_keep_previous_or_z() {
        let mut c = PointCloud::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
        estimate_normals(&mut c, NeighborSearch::Knn(5)).unwrap();
        assert_eq!(c.normals().unwrap(), &[Vector3::z(), Vector3::z()]);
        c.set_normals(Some(vec![Vector3::x(), -Vector3::y()]))
            .unwrap();
        estimate_normals(&mut c, NeighborSearch::Knn(5)).unwrap();
        assert_eq!(c.normals().unwrap(), &[Vector3::x(), -Vector3::y()]);
    }

    #[test]
    fn errors() {
        let mut c = PointCloud::new(vec![Point3::origin()]);
        assert_err!(
            estimate_normals(&mut c, NeighborSearch::Knn(0)),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            estimate_normals(&mut c, NeighborSearch::Radius(0.0)),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            estimate_normals(
                &mut c,
                NeighborSearch::Hybrid {
                    radius: f32::NAN,
                    max_nn: 3
                }
            ),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            orient_normals_towards_camera_location(&mut c, Point3::origin()),
            crate::CloudError::InvalidParameter { .. }
        );
    }

    #[test]
    fn zero_normal_points_to_camera() {
        let mut c = PointCloud::new(vec![Point3::origin(), Point3::new(0.0, 0.0, 2.0)])
            .with_normals(vec![Vector3::zeros(), Vector3::zeros()])
            .unwrap();
        orient_normals_towards_camera_location(&mut c, Point3::new(0.0, 0.0, 2.0)).unwrap();
        assert_eq!(c.normals().unwrap(), &[Vector3::z(), Vector3::z()]);
    }
}
