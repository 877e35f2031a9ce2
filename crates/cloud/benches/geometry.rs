//! Criterion benchmarks of the geometry hot paths on seeded synthetic clouds:
//! exact FPS, voxel downsampling, kd-tree construction, normal estimation, and cutting an
//! object out of a whole 640 × 480 depth view.

use std::hint::black_box;

use cloud::PointCloud;
use cloud::camera::{PinholeCamera, look_at};
use cloud::filters::voxel_down_sample;
use cloud::fps::farthest_point_down_sample;
use cloud::kdtree::KdTree;
use cloud::nalgebra::Point3;
use cloud::nalgebra::Vector3;
use cloud::normals::{NeighborSearch, estimate_normals};
use cloud::segmentation::{TabletopSegmentation, segment_tabletop_object};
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

/// What a 640 × 480 depth camera 0.8 m above a 1.2 × 0.8 m table and 0.5 m back sees: the
/// table, a 7 cm × 12 cm can on it, and a floor 0.7 m below past the table's edges; in the
/// camera's frame, one point per pixel that hits something (ray-cast).
fn table_view() -> PointCloud {
    let camera = PinholeCamera {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
        width: 640,
        height: 480,
    };
    let world_from_camera = look_at(
        &Point3::new(0.0, -0.5, 0.8),
        &Point3::origin(),
        &Vector3::z(),
    )
    .expect("a valid view");
    let eye = world_from_camera.translation.vector;
    let (radius, height) = (0.035f32, 0.12f32);
    let mut points = Vec::new();
    for v in 0..camera.height {
        for u in 0..camera.width {
            let ray_cam = Vector3::new(
                (u as f32 - camera.cx) / camera.fx,
                (v as f32 - camera.cy) / camera.fy,
                1.0,
            );
            let d = world_from_camera.rotation * ray_cam;
            let mut best = f32::INFINITY;
            // The can's side: |(e + t d)_xy| = r with 0 ≤ z ≤ h; its top: z = h inside r.
            let (a, b, c) = (
                d.x * d.x + d.y * d.y,
                2.0 * (eye.x * d.x + eye.y * d.y),
                eye.x * eye.x + eye.y * eye.y - radius * radius,
            );
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let z = eye.z + t * d.z;
                if t > 0.0 && (0.0..=height).contains(&z) {
                    best = t;
                }
            }
            for (plane_z, half_x, half_y, inside) in [
                (height, radius, radius, true),
                (0.0, 0.6, 0.4, false),
                (-0.7, 3.0, 3.0, false),
            ] {
                let t = (plane_z - eye.z) / d.z;
                let p = eye + d * t;
                let hit = if inside {
                    p.x * p.x + p.y * p.y <= half_x * half_y
                } else {
                    p.x.abs() <= half_x && p.y.abs() <= half_y
                };
                if t > 0.0 && hit && t < best {
                    best = t;
                }
            }
            if best.is_finite() {
                // R·ray_cam = d, so the hit e + t·d is t·ray_cam in the camera frame.
                points.push(Point3::from(ray_cam * best));
            }
        }
    }
    PointCloud::new(points)
}

fn segmentation(c: &mut Criterion) {
    let view = table_view();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a thread pool");
    let settings = TabletopSegmentation::default();
    let found = pool
        .install(|| segment_tabletop_object(&view, &settings))
        .unwrap()
        .expect("the can");
    eprintln!(
        "table view: {} points, object {} points, clusters {:?}",
        view.len(),
        found.indices.len(),
        found.cluster_sizes
    );
    c.bench_function("segment_tabletop_object_640x480", |b| {
        b.iter(|| pool.install(|| segment_tabletop_object(black_box(&view), &settings).unwrap()))
    });
}

criterion_group!(benches, fps, voxel, kdtree, normals, segmentation);
criterion_main!(benches);
