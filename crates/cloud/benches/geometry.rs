//! Criterion benchmarks of the geometry hot paths: exact FPS, voxel downsampling,
//! kd-tree construction and normal estimation, on seeded synthetic clouds.

use std::hint::black_box;

use cloud::fps::farthest_point_down_sample;
use cloud::nalgebra::Point3;
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points uniform on the surface of a 0.1 m-radius sphere (object scale).
fn sphere_surface(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| loop {
            let v = [
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            ];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if r2 > 1e-4 && r2 <= 1.0 {
                let s = 0.1 / r2.sqrt();
                break Point3::new(v[0] * s, v[1] * s, v[2] * s);
            }
        })
        .collect()
}

fn fps(c: &mut Criterion) {
    let pts = sphere_surface(100_000, 1);
    c.bench_function("fps_100k_to_2048", |b| {
        b.iter(|| farthest_point_down_sample(black_box(&pts), 2048).unwrap())
    });
}

criterion_group!(benches, fps);
criterion_main!(benches);
