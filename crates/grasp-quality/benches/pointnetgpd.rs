//! Speed of the PointNetGPD classifier at PointNetGPD's sizes (3-64-128-1024 point layers,
//! 512-256 head, 2 classes) and 1000 points per grasp: one training step on a batch of 16
//! grasps (forward, cross-entropy, backward, Adam), and scoring a batch of 64 grasps in
//! evaluation mode (resampling included). Two threads (`Par::rayon(2)` inside a 2-thread pool),
//! the target being a 2-core CPU. Throughput: grasps per second = batch / time per iteration.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use grasp_quality::pointnetgpd::{PointNetGpd, PointNetGpdConfig};
use nalgebra::Point3;
use nn::Par;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const POINTS: usize = 1000;
const TRAIN_BATCH: usize = 16;
const SCORE_BATCH: usize = 64;

/// Hand-frame points of a closing region (metres): a slab between the fingers.
fn grasp_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f32>> {
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(0.0f32..0.125),
                rng.random_range(-0.02f32..0.02),
                rng.random_range(-0.015f32..0.015),
            )
        })
        .collect()
}

fn pointnetgpd(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a 2-thread pool");
    let mut net = PointNetGpd::new(PointNetGpdConfig::paper(POINTS, 2), 1).expect("paper network");
    net.set_par(Par::rayon(2));
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let batch: Vec<f32> = (0..TRAIN_BATCH)
        .flat_map(|_| grasp_points(&mut rng, POINTS))
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let labels: Vec<u8> = (0..TRAIN_BATCH).map(|i| (i % 2) as u8).collect();
    let grasps: Vec<Vec<Point3<f32>>> = (0..SCORE_BATCH)
        .map(|_| {
            let n = rng.random_range(100..2000);
            grasp_points(&mut rng, n)
        })
        .collect();
    let refs: Vec<&[Point3<f32>]> = grasps.iter().map(Vec::as_slice).collect();

    let mut g = c.benchmark_group("pointnetgpd_paper_size_1000_points");
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10).warm_up_time(Duration::from_millis(1));
    g.measurement_time(Duration::from_secs(10));
    g.throughput(Throughput::Elements(TRAIN_BATCH as u64));
    g.bench_function("train_step_b16_2threads", |b| {
        b.iter(|| pool.install(|| black_box(net.train_step(&batch, &labels).expect("step"))))
    });
    g.throughput(Throughput::Elements(SCORE_BATCH as u64));
    g.bench_function("score_batch_b64_2threads", |b| {
        b.iter(|| pool.install(|| black_box(net.score_batch(&refs, 0).expect("scores"))))
    });
    g.finish();
}

criterion_group!(benches, pointnetgpd);
criterion_main!(benches);
