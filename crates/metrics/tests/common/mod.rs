//! Seeded clouds and f64 reference evaluations shared by the integration tests.

#![allow(dead_code)]

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points uniform in the cube [-1, 1]³.
pub fn cube(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        })
        .collect()
}

/// `n` points uniform on the unit sphere (normalised rejection samples).
pub fn sphere(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let v = Vector3::new(
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
        );
        let r = v.norm();
        if r > 0.1 && r <= 1.0 {
            points.push(Point3::from(v / r));
        }
    }
    points
}

/// A seeded permutation of `0..n`.
pub fn permutation(n: usize, seed: u64) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        p.swap(i, rng.random_range(0..=i));
    }
    p
}

pub fn to_f64(points: &[Point3<f32>]) -> Vec<Vector3<f64>> {
    points.iter().map(|p| p.coords.cast::<f64>()).collect()
}

/// Mean over `from` of the distance to the nearest `to` point, raised to `power` (1 or 2).
pub fn mean_nearest(from: &[Vector3<f64>], to: &[Vector3<f64>], power: i32) -> f64 {
    let sum: f64 = from
        .iter()
        .map(|p| {
            to.iter()
                .map(|q| (p - q).norm())
                .fold(f64::INFINITY, f64::min)
                .powi(power)
        })
        .sum();
    sum / from.len() as f64
}

/// Central finite difference of `f` with respect to every coordinate of `x`.
pub fn finite_difference(
    x: &[Vector3<f64>],
    h: f64,
    f: impl Fn(&[Vector3<f64>]) -> f64,
) -> Vec<Vector3<f64>> {
    let mut work = x.to_vec();
    let mut grad = vec![Vector3::zeros(); x.len()];
    for i in 0..x.len() {
        for axis in 0..3 {
            let orig = work[i][axis];
            work[i][axis] = orig + h;
            let up = f(&work);
            work[i][axis] = orig - h;
            let down = f(&work);
            work[i][axis] = orig;
            grad[i][axis] = (up - down) / (2.0 * h);
        }
    }
    grad
}

/// Largest absolute difference between an f32 gradient and an f64 reference.
pub fn max_gradient_error(got: &[Vector3<f32>], want: &[Vector3<f64>]) -> f64 {
    got.iter()
        .zip(want)
        .map(|(g, w)| (g.cast::<f64>() - w).amax())
        .fold(0.0, f64::max)
}
