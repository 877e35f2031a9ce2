//! Analytic grasp scorings per second on a ~10k-triangle closed mesh.
//!
//! The mesh is an ellipsoid (semi-axes 0.04, 0.03, 0.05 m) tessellated with
//! 50 rings × 100 segments (9 800 triangles); grasps close through random
//! points near its centre along random directions, 0.085 m open. One
//! "scoring" is a full `evaluate_grasp` (30 pad rays, collision check,
//! antipodal steps, 6-D hull ε); the batch runs on rayon, so the rate uses
//! every core the machine lends.

use std::hint::black_box;

use cloud::TriangleMesh;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use grasp_proposal::{Grasp, HandGeometry};
use grasp_quality::contacts::hand_collides;
use grasp_quality::ferrari_canny::{WrenchSpace, ferrari_canny_epsilon};
use grasp_quality::wrench::ContactModel;
use grasp_quality::{ObjectForQuality, QualityConfig, evaluate_grasp, find_contacts};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn ellipsoid(rings: usize, segments: usize) -> TriangleMesh {
    let (a, b, c) = (0.04f32, 0.03f32, 0.05f32);
    let mut vertices = vec![Point3::new(0.0, 0.0, c)];
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            vertices.push(Point3::new(
                a * theta.sin() * phi.cos(),
                b * theta.sin() * phi.sin(),
                c * theta.cos(),
            ));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, -c));
    let bottom = (vertices.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        triangles.push([bottom, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            triangles.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            triangles.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    TriangleMesh::new(vertices, triangles).unwrap()
}

fn bench(c: &mut Criterion) {
    let mesh = ellipsoid(50, 100);
    let object = ObjectForQuality::new(&mesh).unwrap();
    let hand = HandGeometry::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let unit = |rng: &mut ChaCha8Rng| {
        Vector3::new(
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
    };
    let grasps: Vec<Grasp> = (0..1000)
        .filter_map(|_| {
            let centre = Point3::from(unit(&mut rng) * 0.01);
            let approach = unit(&mut rng);
            let closing = unit(&mut rng);
            let g = Grasp::from_axes(centre, approach, closing, 0.085).ok()?;
            Grasp::from_axes(
                centre - g.approach() * (0.5 * hand.hand_depth),
                approach,
                closing,
                0.085,
            )
            .ok()
        })
        .collect();
    let config = QualityConfig::default();
    let mut group = c.benchmark_group("evaluate_grasp");
    group.throughput(Throughput::Elements(grasps.len() as u64));
    group.bench_function(format!("{} triangles", mesh.triangles().len()), |b| {
        b.iter(|| {
            let scored: usize = grasps
                .par_iter()
                .map(|g| {
                    let q = evaluate_grasp(&object, g, &hand, &config).unwrap();
                    usize::from(black_box(q).label_score.is_some())
                })
                .sum();
            black_box(scored)
        })
    });
    group.finish();

    // Where the time goes, one grasp at a time on one thread.
    let mut parts = c.benchmark_group("evaluate_grasp_parts");
    parts.sample_size(10);
    parts.throughput(Throughput::Elements(grasps.len() as u64));
    let contact_config = grasp_quality::ContactConfig::default();
    parts.bench_function("find_contacts", |b| {
        b.iter(|| {
            for g in &grasps {
                black_box(find_contacts(&object, g, &hand, &contact_config).unwrap());
            }
        })
    });
    parts.bench_function("hand_collides", |b| {
        b.iter(|| {
            for g in &grasps {
                black_box(hand_collides(&object, g, &hand));
            }
        })
    });
    let pairs: Vec<_> = grasps
        .iter()
        .filter_map(|g| {
            let c = find_contacts(&object, g, &hand, &contact_config).unwrap();
            c.pair().map(|p| (*p, g.approach().cast::<f64>()))
        })
        .collect();
    parts.bench_function("ferrari_canny_6d", |b| {
        b.iter(|| {
            for (pair, reference) in &pairs {
                black_box(
                    ferrari_canny_epsilon(
                        pair,
                        &object.center_of_mass(),
                        reference,
                        0.8,
                        8,
                        ContactModel::SoftFinger { patch_radius: 0.01 },
                        1.0 / object.max_radius(),
                        WrenchSpace::Full,
                    )
                    .unwrap(),
                );
            }
        })
    });
    parts.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
