//! Criterion benchmarks of the geometry hot paths on seeded synthetic clouds:
//! exact FPS, voxel downsampling, kd-tree construction and normal estimation.

use std::hint::black_box;

use cloud::PointCloud;
use cloud::filters::voxel_down_sample;
use cloud::fps::farthest_point_down_sample;
use cloud::kdtree::KdTree;
use cloud::nalgebra::Point3;
use cloud::normals::{NeighborSearch, estimate_normals};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points uniform on the surface of a 0.1 m-radius sphere (object scale).
fn sphere_surface(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            loop {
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

fn voxel(c: &mut Criterion) {
    let cloud = PointCloud::new(sphere_surface(100_000, 2));
    // 5 mm voxels on a 0.1 m sphere keep roughly a fifth of the points.
    c.bench_function("voxel_down_sample_100k", |b| {
        b.iter(|| voxel_down_sample(black_box(&cloud), 0.005).unwrap())
    });
}

fn kdtree(c: &mut Criterion) {
    let pts = sphere_surface(2048, 3);
    c.bench_function("kdtree_build_2048", |b| {
        b.iter(|| KdTree::build(black_box(&pts)))
    });
}

fn normals(c: &mut Criterion) {
    let cloud = PointCloud::new(sphere_surface(10_000, 4));
    c.bench_function("estimate_normals_10k", |b| {
        b.iter(|| {
            let mut c = cloud.clone();
            estimate_normals(&mut c, NeighborSearch::Knn(30)).unwrap();
            c
        })
    });
}

criterion_group!(benches, fps, voxel, kdtree, normals);
criterion_main!(benches);
