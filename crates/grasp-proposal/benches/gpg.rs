//! GPG throughput: candidates (seed × orientation hand poses evaluated) per
//! second on a ~5000-point object cloud, the whole `propose_gpg` call
//! included (voxelisation, normals, frames, hand search). Goal: ≥ 1000/s on
//! 2 cores.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

use cloud::PointCloud;
use cloud::procedural::{BoxParams, CanParams, ObjectParams, generate_with};
use cloud::sampling::sample_points_uniformly;
use grasp_proposal::{GpgConfig, HandGeometry, propose_gpg};

fn object_cloud(params: ObjectParams, seed: u64) -> PointCloud {
    let mesh = generate_with(&params).expect("valid benchmark object");
    let sampled = sample_points_uniformly(&mesh, 5000, seed).expect("non-empty mesh");
    PointCloud::new(sampled.points().to_vec())
}

fn bench_gpg(c: &mut Criterion) {
    let hand = HandGeometry::default();
    let config = GpgConfig::default();
    let candidates = (config.num_samples * config.num_orientations) as u64;
    let objects = [
        (
            "box_6x4x10cm",
            object_cloud(
                ObjectParams::Box(BoxParams {
                    size_x: 0.06,
                    size_y: 0.04,
                    size_z: 0.10,
                }),
                1,
            ),
        ),
        (
            "can_r3cm",
            object_cloud(
                ObjectParams::Can(CanParams {
                    radius: 0.03,
                    height: 0.10,
                }),
                2,
            ),
        ),
    ];
    let mut group = c.benchmark_group("gpg_candidates");
    group.throughput(Throughput::Elements(candidates));
    group.sample_size(10);
    // The same with the table z = 0 the objects stand on (issue 17: planning around it).
    let on_table = GpgConfig {
        support: Some(
            grasp_proposal::SupportPlane::from_coefficients([0.0, 0.0, 1.0, 0.0]).unwrap(),
        ),
        ..config.clone()
    };
    for (name, cloud) in &objects {
        group.bench_function(*name, |b| {
            b.iter(|| propose_gpg(black_box(cloud), &hand, &config).expect("valid input"))
        });
        group.bench_function(format!("{name}_on_table"), |b| {
            b.iter(|| propose_gpg(black_box(cloud), &hand, &on_table).expect("valid input"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_gpg);
criterion_main!(benches);
