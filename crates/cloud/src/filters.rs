//! Open3D's point-cloud filters: voxel downsampling and radius / statistical
//! outlier removal, with Open3D's exact rules (read from
//! `cpp/open3d/geometry/PointCloud.cpp` and `KDTreeFlann.cpp`, 2024–2026 sources).
//!
//! What Open3D does, and so what these do:
//!
//! - **Radius outliers** (`RemoveRadiusOutliers`): a point is kept iff the radius
//!   search around it finds *more than* `nb_points` points, and that search counts
//!   the point itself and is strict (`d² < r²`, nanoflann's `RadiusResultSet`). So
//!   a point is kept iff at least `nb_points` *other* points lie strictly within
//!   `radius_m`.
//! - **Statistical outliers** (`RemoveStatisticalOutliers`): for every point, the
//!   mean Euclidean distance to its `nb_neighbors` nearest points, *the point itself
//!   included* (at distance 0); then the mean `μ` and the *sample* standard deviation
//!   `σ` (Bessel's correction, `n − 1`) of those means over the cloud; a point is kept
//!   iff its mean is `> 0` and `< μ + std_ratio·σ`. Quirk kept for fidelity: a point
//!   whose neighbours all coincide with it (mean exactly 0) is dropped, and such
//!   points still count in `n` although they add nothing to the sums.
//! - **Voxel downsampling** (`VoxelDownSample`): the grid origin is the cloud's
//!   minimum corner minus *half* a voxel, a point goes to voxel
//!   `floor((p − origin) / size)` (f64), and each occupied voxel yields the mean of
//!   its points, normals and colours.
//!
//! Differences, all deliberate: voxel output is sorted by voxel index (x, then y,
//! then z) instead of Open3D's hash-map order, so it is deterministic; averaged
//! normals are renormalised to unit length (Open3D leaves the raw mean; a mean that
//! cancels to zero stays zero); and bad parameters are typed errors instead of
//! Open3D's log-and-abort. Kept indices are ascending, as Open3D's.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::error::{CloudError, Result};
use crate::kdtree::KdTree;
use crate::point_cloud::{PointCloud, check_finite_points};

/// Keeps the points that have at least `nb_points` other points strictly within
/// `radius_m` metres; returns the filtered cloud and the kept indices (ascending).
///
/// Errors: `nb_points = 0`, `radius_m` not positive and finite, non-finite points.
pub fn remove_radius_outlier(
    cloud: &PointCloud,
    nb_points: usize,
    radius_m: f32,
) -> Result<(PointCloud, Vec<usize>)> {
    if nb_points == 0 {
        return Err(CloudError::invalid("nb_points", "must be at least 1"));
    }
    if !radius_m.is_finite() || radius_m <= 0.0 {
        return Err(CloudError::invalid(
            "radius_m",
            format!("must be a positive number of metres, got {radius_m}"),
        ));
    }
    check_finite_points(cloud.points())?;
    let tree = KdTree::build(cloud.points());
    let r2 = radius_m * radius_m;
    // More than `nb_points` points (self included) lie strictly within the
    // radius iff the (nb_points + 1)-th nearest does: the same rule without
    // collecting the thousands of neighbours a close depth view has per point.
    let keep: Vec<usize> = cloud
        .points()
        .par_iter()
        .enumerate()
        .filter(|(_, p)| {
            tree.knn(p, nb_points + 1)
                .get(nb_points)
                .is_some_and(|&(_, d)| d < r2)
        })
        .map(|(i, _)| i)
        .collect();
    Ok((cloud.select(&keep), keep))
}

/// Drops points whose mean distance to their `nb_neighbors` nearest points (self
/// included) is not below `μ + std_ratio·σ` over the cloud (see the module docs for
/// Open3D's exact rule); returns the filtered cloud and the kept indices.
///
/// Errors: `nb_neighbors = 0`, `std_ratio` not positive and finite, non-finite
/// points. An empty cloud gives an empty result.
pub fn remove_statistical_outlier(
    cloud: &PointCloud,
    nb_neighbors: usize,
    std_ratio: f32,
) -> Result<(PointCloud, Vec<usize>)> {
    if nb_neighbors == 0 {
        return Err(CloudError::invalid("nb_neighbors", "must be at least 1"));
    }
    if !std_ratio.is_finite() || std_ratio <= 0.0 {
        return Err(CloudError::invalid(
            "std_ratio",
            format!("must be positive, got {std_ratio}"),
        ));
    }
    check_finite_points(cloud.points())?;
    let n = cloud.len();
    // With one point the sample deviation is undefined (0/0 in Open3D, which then
    // keeps nothing); the lone point's mean is 0 anyway, so it would be dropped.
    if n < 2 {
        return Ok((PointCloud::default(), Vec::new()));
    }
    let tree = KdTree::build(cloud.points());
    let mean_dist: Vec<f64> = cloud
        .points()
        .par_iter()
        .map(|p| {
            let nn = tree.knn(p, nb_neighbors);
            nn.iter().map(|&(_, d2)| (d2 as f64).sqrt()).sum::<f64>() / nn.len().max(1) as f64
        })
        .collect();
    let mu = mean_dist.iter().filter(|&&m| m > 0.0).sum::<f64>() / n as f64;
    let sq_sum: f64 = mean_dist
        .iter()
        .filter(|&&m| m > 0.0)
        .map(|m| (m - mu) * (m - mu))
        .sum();
    let sigma = (sq_sum / (n - 1) as f64).sqrt();
    let threshold = mu + std_ratio as f64 * sigma;
    let keep: Vec<usize> = (0..n)
        .filter(|&i| mean_dist[i] > 0.0 && mean_dist[i] < threshold)
        .collect();
    Ok((cloud.select(&keep), keep))
}

/// Averages the points (and normals, colours) falling in each cube of side
/// `voxel_size_m` metres, Open3D's grid (origin at the minimum corner minus half a
/// voxel). Output is ordered by voxel index (x, then y, then z), unlike Open3D's
/// hash order; normals are renormalised. An empty cloud gives an empty cloud.
///
/// Errors: `voxel_size_m` not positive and finite, a grid of more than `i32::MAX`
/// voxels along an axis (Open3D's "voxel_size is too small"), non-finite points.
pub fn voxel_down_sample(cloud: &PointCloud, voxel_size_m: f32) -> Result<PointCloud> {
    if !voxel_size_m.is_finite() || voxel_size_m <= 0.0 {
        return Err(CloudError::invalid(
            "voxel_size_m",
            format!("must be a positive number of metres, got {voxel_size_m}"),
        ));
    }
    check_finite_points(cloud.points())?;
    let Some((lo, hi)) = cloud.aabb() else {
        return Ok(PointCloud::default());
    };
    let size = voxel_size_m as f64;
    let origin = lo.coords.cast::<f64>() - Vector3::repeat(size * 0.5);
    let far = hi.coords.cast::<f64>() + Vector3::repeat(size * 0.5);
    if size * (i32::MAX as f64) < (far - origin).max() {
        return Err(CloudError::invalid(
            "voxel_size_m",
            format!("{voxel_size_m} m is too small: the cloud spans more than i32::MAX voxels"),
        ));
    }

    // Sorting (voxel, index) pairs groups each voxel's points in index order: the
    // output order and every f64 sum are then independent of any hashing.
    let mut keyed: Vec<([i32; 3], usize)> = cloud
        .points()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let rel = (p.coords.cast::<f64>() - origin) / size;
            // In range by the check above, so the casts cannot saturate.
            let key = [
                rel.x.floor() as i32,
                rel.y.floor() as i32,
                rel.z.floor() as i32,
            ];
            (key, i)
        })
        .collect();
    keyed.sort_unstable();

    let normals = cloud.normals();
    let colors = cloud.colors();
    let mut points = Vec::new();
    let mut out_normals = Vec::new();
    let mut out_colors = Vec::new();
    for voxel in keyed.chunk_by(|a, b| a.0 == b.0) {
        let count = voxel.len() as f64;
        let mut point = Vector3::<f64>::zeros();
        let mut normal = Vector3::<f64>::zeros();
        let mut color = [0.0f64; 3];
        for &(_, i) in voxel {
            if let Some(p) = cloud.points().get(i) {
                point += p.coords.cast::<f64>();
            }
            if let Some(n) = normals.and_then(|n| n.get(i))
                && n.iter().all(|c| c.is_finite())
            {
                normal += n.cast::<f64>();
            }
            if let Some(c) = colors.and_then(|c| c.get(i)) {
                for k in 0..3 {
                    color[k] += c[k] as f64;
                }
            }
        }
        points.push(Point3::from((point / count).cast::<f32>()));
        if normals.is_some() {
            out_normals.push(
                normal
                    .try_normalize(0.0)
                    .unwrap_or_else(Vector3::zeros)
                    .cast::<f32>(),
            );
        }
        if colors.is_some() {
            out_colors.push(color.map(|c| (c / count) as f32));
        }
    }
    let mut out = PointCloud::new(points);
    if normals.is_some() {
        out.set_normals(Some(out_normals))?;
    }
    if colors.is_some() {
        out.set_colors(Some(out_colors))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_grid_is_offset_by_half_a_voxel() {
        // Min corner 0, size 1: the grid origin is -0.5, so x = 0.4 and 0.6 fall in
        // different voxels (0 and 1) even though they share floor(x / 1) = 0.
        let cloud = PointCloud::new(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.4, 0.0, 0.0),
            Point3::new(0.6, 0.0, 0.0),
        ]);
        let out = voxel_down_sample(&cloud, 1.0).unwrap();
        assert_eq!(out.len(), 2);
        assert!((out.points()[0] - Point3::new(0.2, 0.0, 0.0)).norm() < 1e-7);
        assert_eq!(out.points()[1], Point3::new(0.6, 0.0, 0.0));
    }

    #[test]
    fn parameter_errors() {
        let cloud = PointCloud::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
        assert_err!(
            voxel_down_sample(&cloud, 0.0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            voxel_down_sample(&cloud, f32::NAN),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            voxel_down_sample(&cloud, 1e-12),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            remove_radius_outlier(&cloud, 0, 1.0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            remove_radius_outlier(&cloud, 1, -1.0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            remove_statistical_outlier(&cloud, 0, 1.0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            remove_statistical_outlier(&cloud, 2, 0.0),
            crate::CloudError::InvalidParameter { .. }
        );
        let bad = PointCloud::new(vec![Point3::new(f32::INFINITY, 0.0, 0.0)]);
        assert!(matches!(
            voxel_down_sample(&bad, 1.0),
            Err(CloudError::NonFinite { index: 0, .. })
        ));
        let empty = PointCloud::default();
        assert!(voxel_down_sample(&empty, 1.0).unwrap().is_empty());
        assert!(remove_radius_outlier(&empty, 1, 1.0).unwrap().1.is_empty());
        assert!(
            remove_statistical_outlier(&empty, 3, 1.0)
                .unwrap()
                .1
                .is_empty()
        );
    }

    #[test]
    fn radius_counts_self_and_is_strict() {
        // Points 1 m apart on a line: within r = 1 (strict) each point sees only
        // itself; within 1.5 the ends see one other point and the middle two.
        let cloud = PointCloud::new((0..3).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect());
        assert!(remove_radius_outlier(&cloud, 1, 1.0).unwrap().1.is_empty());
        assert_eq!(
            remove_radius_outlier(&cloud, 1, 1.5).unwrap().1,
            vec![0, 1, 2]
        );
        assert_eq!(remove_radius_outlier(&cloud, 2, 1.5).unwrap().1, vec![1]);
    }
}
