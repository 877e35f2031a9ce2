//! Shared fixtures: boxes, grasps on them, and an independent brute-force ε.

#![allow(dead_code)]

use cloud::TriangleMesh;
use cloud::procedural::{BoxParams, ObjectParams, generate_with};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{DMatrix, Point3, Vector3};

/// A closed box `sx × sy × sz` resting on z = 0, centred on the z axis.
pub fn box_mesh(sx: f32, sy: f32, sz: f32) -> TriangleMesh {
    generate_with(&ObjectParams::Box(BoxParams {
        size_x: sx,
        size_y: sy,
        size_z: sz,
    }))
    .unwrap()
}

pub fn hand() -> HandGeometry {
    HandGeometry::default()
}

/// A top-down grasp (approach −z) whose pad centres sit at height `z_pad`,
/// closing along `closing` (horizontal), centred on the z axis.
pub fn top_down_grasp(z_pad: f32, closing: Vector3<f32>, width: f32) -> Grasp {
    let depth = hand().hand_depth;
    Grasp::from_axes(
        Point3::new(0.0, 0.0, z_pad + 0.5 * depth),
        -Vector3::z(),
        closing,
        width,
    )
    .unwrap()
}

/// ε by brute force: every D-subset of points spanning a hyperplane (by SVD)
/// with all points on one side is a facet; ε is the smallest such distance
/// from the origin, 0 when the origin is outside or no facet exists.
pub fn brute_force_epsilon(points: &[Vec<f64>]) -> f64 {
    let d = points[0].len();
    let n = points.len();
    let scale = points.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-9 * scale;
    let mut best = f64::INFINITY;
    let mut idx: Vec<usize> = (0..d).collect();
    loop {
        let m = DMatrix::from_fn(d - 1, d, |r, c| points[idx[r + 1]][c] - points[idx[0]][c]);
        // Null vector: right singular vector of the smallest singular value
        // of the padded square matrix.
        let mut sq = DMatrix::zeros(d, d);
        sq.view_mut((0, 0), (d - 1, d)).copy_from(&m);
        let svd = sq.svd(false, true);
        let v_t = svd.v_t.unwrap();
        let (k, smin) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |a, (i, &s)| if s < a.1 { (i, s) } else { a },
                );
        let second = svd
            .singular_values
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .fold(f64::INFINITY, |a, (_, &s)| a.min(s));
        if smin < 1e-12 && second > 1e-9 * scale {
            let normal: Vec<f64> = v_t.row(k).iter().copied().collect();
            let offset: f64 = normal.iter().zip(&points[idx[0]]).map(|(a, b)| a * b).sum();
            let side: Vec<f64> = points
                .iter()
                .map(|p| normal.iter().zip(p).map(|(a, b)| a * b).sum::<f64>() - offset)
                .collect();
            let above = side.iter().all(|&s| s <= tol);
            let below = side.iter().all(|&s| s >= -tol);
            if above {
                best = best.min(offset);
            } else if below {
                best = best.min(-offset);
            }
        }
        // Next combination.
        let mut i = d;
        loop {
            if i == 0 {
                return if best.is_finite() && best > 0.0 {
                    best
                } else {
                    0.0
                };
            }
            i -= 1;
            if idx[i] < n - d + i {
                idx[i] += 1;
                for j in i + 1..d {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}
