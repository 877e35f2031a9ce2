//! Surface normals and GPG's local reference frames.
//!
//! Normals are PCA normals (smallest-eigenvalue eigenvector of the covariance
//! of the points within a radius, as `cloud::normals`), but unlike
//! `cloud::normals::estimate_normals` a neighbourhood that defines no plane
//! (fewer than three points, or all of them on one line) yields *no* normal
//! instead of a fallback, so GPG can count the seed as `no_normal`.
//!
//! A local frame follows ten Pas & Platt (GPG's `LocalFrame::findAverageNormalAxis`):
//! with `M = Σ nᵢ nᵢᵀ` over the normals near a seed, the *normal* is the
//! eigenvector of the largest eigenvalue (signed to agree with the mean normal),
//! the *curvature axis* that of the smallest (the direction the surface bends
//! least about), and the *binormal* = curvature axis × normal.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use cloud::kdtree::KdTree;

/// Below this ratio of the middle to the largest covariance eigenvalue a
/// neighbourhood is treated as a line (its spread across is under 0.1 % of
/// its spread along).
const LINE_EIGEN_RATIO: f64 = 1e-6;

/// How the sign of each PCA normal is chosen (PCA gives none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalOrientation {
    /// Away from the cloud's centroid: right for complete, roughly convex
    /// objects such as a completion network's output.
    AwayFromCentroid,
    /// Towards a viewpoint (a camera position in the cloud's frame, metres):
    /// right for a single-view partial cloud, GPG's own choice.
    TowardsViewpoint([f32; 3]),
}

/// GPG's local reference frame at a seed point (unit vectors, cloud frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// The seed point, cloud frame, metres.
    pub sample: Point3<f32>,
    /// Outward surface normal.
    pub normal: Vector3<f32>,
    /// curvature_axis × normal.
    pub binormal: Vector3<f32>,
    /// Direction of least curvature.
    pub curvature_axis: Vector3<f32>,
}

/// One PCA normal per point (`None` where the neighbourhood within
/// `radius_m` defines no plane), oriented as asked. Each point is computed
/// independently, so the result does not depend on rayon's thread count.
pub fn estimate_normals(
    points: &[Point3<f32>],
    tree: &KdTree,
    radius_m: f32,
    orientation: NormalOrientation,
) -> Vec<Option<Vector3<f32>>> {
    let all: Vec<usize> = (0..points.len()).collect();
    estimate_normals_at(points, tree, radius_m, orientation, &all)
}

/// [`estimate_normals`] for the points at `indices` only; every other entry
/// is `None`. The sign uses the centroid of all `points`, so a normal does not
/// depend on which others were asked for.
pub fn estimate_normals_at(
    points: &[Point3<f32>],
    tree: &KdTree,
    radius_m: f32,
    orientation: NormalOrientation,
    indices: &[usize],
) -> Vec<Option<Vector3<f32>>> {
    let centroid = cloud::point_cloud::centroid(points).unwrap_or_else(Point3::origin);
    let computed: Vec<(usize, Option<Vector3<f32>>)> = indices
        .par_iter()
        .filter_map(|&i| points.get(i).map(|p| (i, p)))
        .map(|(i, p)| {
            let mut neighbours = tree.within_radius_unsorted(p, radius_m);
            // Fixed order so the f64 sums do not depend on the tree's layout.
            neighbours.sort_unstable_by_key(|&(j, _)| j);
            let normal = pca_normal(points, &neighbours).map(|n| {
                let toward = match orientation {
                    NormalOrientation::AwayFromCentroid => p - centroid,
                    NormalOrientation::TowardsViewpoint(v) => Point3::from(v) - p,
                };
                if n.dot(&toward) < 0.0 { -n } else { n }
            });
            (i, normal)
        })
        .collect();
    let mut normals = vec![None; points.len()];
    for (i, n) in computed {
        if let Some(slot) = normals.get_mut(i) {
            *slot = n;
        }
    }
    normals
}

fn pca_normal(points: &[Point3<f32>], neighbours: &[(usize, f32)]) -> Option<Vector3<f32>> {
    if neighbours.len() < 3 {
        return None;
    }
    let pts = || {
        neighbours
            .iter()
            .filter_map(|&(j, _)| points.get(j))
            .map(|p| p.coords.cast::<f64>())
    };
    let count = neighbours.len() as f64;
    let mean = pts().sum::<Vector3<f64>>() / count;
    let cov: Matrix3<f64> = pts()
        .map(|p| {
            let d = p - mean;
            d * d.transpose()
        })
        .sum::<Matrix3<f64>>()
        / count;
    let (values, vectors) = sorted_eigen(cov);
    if !(values[2] > 0.0 && values[1] > LINE_EIGEN_RATIO * values[2]) {
        return None;
    }
    unit(vectors[0])
}

/// GPG's frame at `sample` from the normals of the points within `radius_m`;
/// `None` when no neighbour has a normal.
pub fn local_frame(
    sample: Point3<f32>,
    tree: &KdTree,
    normals: &[Option<Vector3<f32>>],
    radius_m: f32,
) -> Option<LocalFrame> {
    let mut neighbours = tree.within_radius_unsorted(&sample, radius_m);
    neighbours.sort_unstable_by_key(|&(j, _)| j);
    let mut m = Matrix3::<f64>::zeros();
    let mut sum = Vector3::<f64>::zeros();
    let mut count = 0usize;
    for n in neighbours
        .iter()
        .filter_map(|&(j, _)| normals.get(j).copied().flatten())
    {
        let n = n.cast::<f64>();
        m += n * n.transpose();
        sum += n;
        count += 1;
    }
    if count == 0 {
        return None;
    }
    let (_, vectors) = sorted_eigen(m);
    let mut normal = vectors[2];
    if normal.dot(&sum) < 0.0 {
        normal = -normal;
    }
    let normal = normal.try_normalize(1e-12)?;
    // Re-orthogonalised so the frame is orthonormal to f32 precision.
    let axis = unit(vectors[0] - normal * normal.dot(&vectors[0]))?;
    let normal = unit(normal)?;
    Some(LocalFrame {
        sample,
        normal,
        binormal: axis.cross(&normal),
        curvature_axis: axis,
    })
}

/// Eigenvalues ascending with their eigenvectors (symmetric input), ties in a
/// fixed order.
fn sorted_eigen(m: Matrix3<f64>) -> ([f64; 3], [Vector3<f64>; 3]) {
    let eigen = m.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    (
        order.map(|i| eigen.eigenvalues[i]),
        order.map(|i| eigen.eigenvectors.column(i).into_owned()),
    )
}

fn unit(v: Vector3<f64>) -> Option<Vector3<f32>> {
    v.try_normalize(1e-12)
        .map(|v| v.cast::<f32>())
        .filter(|v| v.iter().all(|c| c.is_finite()))
}

/// Whether every point lies on one line (or at one spot), to within a
/// relative tolerance: such a cloud has no surface to grasp.
pub fn is_collinear(points: &[Point3<f32>]) -> bool {
    let Some(c) = cloud::point_cloud::centroid(points) else {
        return true;
    };
    let c = c.coords.cast::<f64>();
    let cov: Matrix3<f64> = points
        .iter()
        .map(|p| {
            let d = p.coords.cast::<f64>() - c;
            d * d.transpose()
        })
        .sum();
    let (values, _) = sorted_eigen(cov);
    !(values[2] > 0.0 && values[1] > LINE_EIGEN_RATIO * values[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_plane(n: usize, spacing: f32) -> Vec<Point3<f32>> {
        (0..n * n)
            .map(|i| Point3::new((i % n) as f32 * spacing, (i / n) as f32 * spacing, 0.0))
            .collect()
    }

    #[test]
    fn plane_normals_point_to_the_viewpoint_and_lines_have_none() {
        let pts = grid_plane(10, 0.003);
        let tree = KdTree::build(&pts);
        let view = NormalOrientation::TowardsViewpoint([0.0, 0.0, -1.0]);
        let normals = estimate_normals(&pts, &tree, 0.01, view);
        for n in &normals {
            let n = n.unwrap();
            assert!((n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-5, "{n:?}");
        }
        let line: Vec<Point3<f32>> = (0..20)
            .map(|i| Point3::new(i as f32 * 0.002, i as f32 * 0.001, 0.0))
            .collect();
        let tree = KdTree::build(&line);
        let normals = estimate_normals(&line, &tree, 0.01, NormalOrientation::AwayFromCentroid);
        assert!(normals.iter().all(Option::is_none));
        assert!(is_collinear(&line));
        assert!(!is_collinear(&grid_plane(3, 0.01)));
        assert!(is_collinear(&[Point3::new(1.0, 2.0, 3.0); 5]));
    }

    #[test]
    fn normals_at_a_subset_equal_the_full_estimate_there() {
        let pts: Vec<Point3<f32>> = (0..400)
            .map(|i| {
                let (u, v) = ((i % 20) as f32 * 0.004, (i / 20) as f32 * 0.004);
                Point3::new(u, v, 0.3 * u * u + 0.2 * v)
            })
            .collect();
        let tree = KdTree::build(&pts);
        let o = NormalOrientation::AwayFromCentroid;
        let full = estimate_normals(&pts, &tree, 0.012, o);
        let subset = [3usize, 77, 200, 399];
        let part = estimate_normals_at(&pts, &tree, 0.012, o, &subset);
        for i in 0..pts.len() {
            if subset.contains(&i) {
                assert!(part[i].is_some());
                assert_eq!(part[i], full[i]);
            } else {
                assert!(part[i].is_none());
            }
        }
    }

    #[test]
    fn cylinder_frame_axis_is_the_cylinder_axis() {
        // Points on a cylinder of radius 3 cm about z, normals outward.
        let mut pts = Vec::new();
        for i in 0..60 {
            for k in 0..20 {
                let a = i as f32 / 60.0 * std::f32::consts::TAU;
                pts.push(Point3::new(
                    0.03 * a.cos(),
                    0.03 * a.sin(),
                    k as f32 * 0.003,
                ));
            }
        }
        let normals: Vec<Option<Vector3<f32>>> = pts
            .iter()
            .map(|p| Some(Vector3::new(p.x, p.y, 0.0).normalize()))
            .collect();
        let tree = KdTree::build(&pts);
        let f = local_frame(Point3::new(0.03, 0.0, 0.03), &tree, &normals, 0.01).unwrap();
        assert!(f.curvature_axis.z.abs() > 0.999, "{:?}", f.curvature_axis);
        assert!((f.normal - Vector3::x()).norm() < 1e-3, "{:?}", f.normal);
        assert!((f.binormal - f.curvature_axis.cross(&f.normal)).norm() < 1e-6);
        assert!(local_frame(Point3::new(1.0, 0.0, 0.0), &tree, &normals, 0.01).is_none());
    }
}
