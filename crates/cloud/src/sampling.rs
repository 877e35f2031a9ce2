//! Uniform random sampling of points on a triangle mesh's surface.
//!
//! Open3D's `SamplePointsUniformly` without its optional Poisson refinement: each
//! sample picks a triangle with probability proportional to its area, then a point
//! uniform inside it by the square-root barycentric trick (Osada et al. 2002):
//! with `r1, r2 ~ U[0, 1)`, `p = (1 − √r1)·a + √r1·(1 − r2)·b + √r1·r2·c`.
//! Each point carries its triangle's unit normal (right-hand rule). Areas and
//! coordinates are computed in f64; the only randomness is a seeded ChaCha8.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{CloudError, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::PointCloud;

/// `n` points uniformly distributed over the surface of `mesh` (metres), with the
/// normal of the triangle each was drawn from. Degenerate (zero-area) triangles are
/// never chosen.
///
/// Errors: `n = 0`, a mesh without triangles, or a mesh whose total area is zero.
pub fn sample_points_uniformly(mesh: &TriangleMesh, n: usize, seed: u64) -> Result<PointCloud> {
    if n == 0 {
        return Err(CloudError::invalid("n", "must be at least 1"));
    }
    if mesh.is_empty() {
        return Err(CloudError::Empty {
            operation: "sample_points_uniformly",
        });
    }
    let corners: Vec<[Vector3<f64>; 3]> = (0..mesh.triangles().len())
        .map(|t| mesh.triangle(t).map(|p| p.coords.cast::<f64>()))
        .collect();
    // Running total of areas; triangle t owns the interval [cum[t-1], cum[t]).
    let mut cumulative = Vec::with_capacity(corners.len());
    let mut total = 0.0f64;
    for [a, b, c] in &corners {
        total += 0.5 * (b - a).cross(&(c - a)).norm();
        cumulative.push(total);
    }
    if total <= 0.0 || !total.is_finite() {
        return Err(CloudError::invalid(
            "mesh",
            format!("total surface area is {total} m², so there is no surface to sample"),
        ));
    }
    // Rounding can put u at exactly `total`; the last triangle with area owns it.
    let last_with_area = cumulative
        .iter()
        .enumerate()
        .rev()
        .find(|&(t, &c)| t == 0 || c > cumulative[t - 1])
        .map(|(t, _)| t)
        .unwrap_or(0);

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    for _ in 0..n {
        let u = rng.random::<f64>() * total;
        let t = cumulative.partition_point(|&c| c <= u).min(last_with_area);
        let r1: f64 = rng.random();
        let r2: f64 = rng.random();
        let s = r1.sqrt();
        let [a, b, c] = corners[t];
        let p = a * (1.0 - s) + b * (s * (1.0 - r2)) + c * (s * r2);
        points.push(Point3::from(p.cast::<f32>()));
        normals.push(mesh.triangle_normal(t));
    }
    PointCloud::new(points).with_normals(normals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_on_empty_and_flat_meshes() {
        let empty = TriangleMesh::default();
        assert!(matches!(
            sample_points_uniformly(&empty, 10, 0),
            Err(CloudError::Empty { .. })
        ));
        let degenerate = TriangleMesh::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(2.0, 0.0, 0.0),
            ],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(matches!(
            sample_points_uniformly(&degenerate, 10, 0),
            Err(CloudError::InvalidParameter { name: "mesh", .. })
        ));
        let tri = TriangleMesh::new(
            vec![
                Point3::origin(),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(matches!(
            sample_points_uniformly(&tri, 0, 0),
            Err(CloudError::InvalidParameter { name: "n", .. })
        ));
    }

    #[test]
    fn same_seed_same_points_and_degenerate_triangles_skipped() {
        // A zero-area triangle between two real ones must never be sampled.
        let mesh = TriangleMesh::new(
            vec![
                Point3::origin(),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(5.0, 5.0, 5.0),
            ],
            vec![[0, 1, 2], [3, 3, 3], [0, 2, 1]],
        )
        .unwrap();
        let a = sample_points_uniformly(&mesh, 500, 7).unwrap();
        let b = sample_points_uniformly(&mesh, 500, 7).unwrap();
        assert_eq!(a, b);
        assert!(a.points().iter().all(|p| p.z == 0.0));
        let c = sample_points_uniformly(&mesh, 500, 8).unwrap();
        assert_ne!(a, c);
    }
}
