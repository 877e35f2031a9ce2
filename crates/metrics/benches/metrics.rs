//! Speed of the metrics on the sizes of shape completion (2048 points):
//! single-core auction EMD and Chamfer, and batches of 32 pairs on 2 threads.
//!
//! `emd_auction_2048/*` first prints, once, how far the auction's cost is
//! above the exact optimum (lsap, seconds per solve) for that input, so the
//! speed is always reported next to the accuracy it buys.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use metrics::batch::{chamfer_batch, emd_batch};
use metrics::chamfer_distance;
use metrics::emd::{AuctionEmd, exact_emd};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 2048;

/// Draws `n` seeded points of one surface.
type Sampler = fn(usize, u64) -> Vec<Point3<f32>>;

/// Uniform samples of the unit sphere's surface.
fn sphere(n: usize, seed: u64) -> Vec<Point3<f32>> {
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

/// Uniform samples of the surface of a 1.2 × 0.8 × 0.4 m box centred at the
/// origin (inside the unit sphere, like a normalised cracker box).
fn box_surface(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let half = [0.6f32, 0.4, 0.2];
    // Face pairs normal to x, y, z, weighted by area.
    let areas = [half[1] * half[2], half[0] * half[2], half[0] * half[1]];
    let total: f32 = areas.iter().sum();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let pick = rng.random_range(0.0..total);
            let axis = if pick < areas[0] {
                0
            } else if pick < areas[0] + areas[1] {
                1
            } else {
                2
            };
            let mut p = [0f32; 3];
            for (k, h) in half.iter().enumerate() {
                p[k] = rng.random_range(-h..*h);
            }
            p[axis] = if rng.random_bool(0.5) {
                half[axis]
            } else {
                -half[axis]
            };
            Point3::new(p[0], p[1], p[2])
        })
        .collect()
}

fn fast_config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

fn emd_auction_2048(c: &mut Criterion) {
    let solver = AuctionEmd::default();
    let shapes: [(&str, Sampler); 2] = [("sphere", sphere), ("box", box_surface)];
    for (name, sample) in shapes {
        let (a, b) = (sample(N, 1), sample(N, 2));
        let sol = solver.solve(&a, &b).expect("valid clouds");
        let exact = exact_emd(&a, &b).expect("valid clouds");
        println!(
            "emd_auction_2048/{name}: epsilon {:e} m, cost {:.6} m, exact {:.6} m, \
             achieved gap {:.5} %, proven gap bound {:.4} %, {} bids, {} phases",
            solver.epsilon(),
            sol.cost,
            exact.cost,
            100.0 * (sol.cost - exact.cost) / exact.cost,
            100.0 * sol.relative_gap_bound(),
            sol.bids,
            sol.phases,
        );
        c.bench_function(&format!("emd_auction_2048/{name}"), |bench| {
            bench.iter(|| {
                solver
                    .solve(black_box(&a), black_box(&b))
                    .expect("valid clouds")
            })
        });
    }
}

fn chamfer_2048(c: &mut Criterion) {
    let (a, b) = (sphere(N, 1), sphere(N, 2));
    c.bench_function("chamfer_2048", |bench| {
        bench.iter(|| chamfer_distance(black_box(&a), black_box(&b)).expect("valid clouds"))
    });
}

fn batches_32_on_2_threads(c: &mut Criterion) {
    let owned: Vec<_> = (0..32)
        .map(|k| (sphere(N, 2 * k), box_surface(N, 2 * k + 1)))
        .collect();
    let pairs: Vec<_> = owned
        .iter()
        .map(|(a, b)| (a.as_slice(), b.as_slice()))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a 2-thread pool");
    let solver = AuctionEmd::default();
    c.bench_function("emd_batch32_2threads", |bench| {
        bench.iter(|| {
            pool.install(|| emd_batch(&solver, black_box(&pairs)))
                .expect("valid")
        })
    });
    c.bench_function("chamfer_batch32_2threads", |bench| {
        bench.iter(|| {
            pool.install(|| chamfer_batch(black_box(&pairs)))
                .expect("valid")
        })
    });
}

criterion_group! {
    name = benches;
    config = fast_config();
    targets = emd_auction_2048, chamfer_2048, batches_32_on_2_threads
}
criterion_main!(benches);
