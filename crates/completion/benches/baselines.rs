//! Speed of the baselines' own stages at the paper's sizes, next to `train_step`'s TransSC
//! numbers: MSN's expansion penalty (batch 8, 2048 coarse points in 16 primitives of 128),
//! minimum-density sampling of one cloud (2048 coarse ∪ 2048 input → 2048), and whole
//! evaluation-mode forward passes of AtlasNet and MSN with fusion (batch 8, 2048 points).
//! Two threads (`Par::rayon(2)` inside a 2-thread pool), the target being a 2-core CPU.

use std::hint::black_box;
use std::time::Duration;

use completion::mds::mds_kernel_width;
use completion::{
    Architecture, CompletionNet, NetConfig, expansion_penalty, minimum_density_sampling,
};
use criterion::{Criterion, SamplingMode, criterion_group, criterion_main};
use nn::{Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 8;
const POINTS: usize = 2048;

fn cube(n: usize, seed: u64) -> Vec<f32> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n * 3).map(|_| r.random_range(-1.0f32..1.0)).collect()
}

fn baselines(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a 2-thread pool");
    let mut g = c.benchmark_group("baselines_paper_size");
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10).warm_up_time(Duration::from_millis(1));
    g.measurement_time(Duration::from_secs(10));

    let coarse = cube(BATCH * POINTS, 1);
    g.bench_function("expansion_penalty_b8_2048_16prims_2threads", |b| {
        b.iter(|| {
            pool.install(|| {
                black_box(
                    expansion_penalty(&coarse, BATCH, POINTS, POINTS / 16, 1.5)
                        .expect("penalty")
                        .value,
                )
            })
        })
    });

    let union = cube(2 * POINTS, 2);
    let mut weights = vec![1.0f32; POINTS];
    weights.resize(2 * POINTS, 2.0);
    let t = mds_kernel_width(0.05);
    g.bench_function("mds_4096_to_2048_one_cloud", |b| {
        b.iter(|| black_box(minimum_density_sampling(&union, &weights, POINTS, t).expect("mds")))
    });

    let input = cube(BATCH * POINTS, 3);
    for a in [Architecture::AtlasNet, Architecture::MsnFusion] {
        let mut net =
            CompletionNet::new(NetConfig::paper(a), 1, Par::rayon(2)).expect("paper-size net");
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        g.bench_function(format!("forward_eval_b8_2048_{}_2threads", a.name()), |b| {
            b.iter(|| {
                pool.install(|| {
                    black_box(
                        net.forward(&input, BATCH, POINTS, Mode::Eval, &mut rng)
                            .expect("forward")[0],
                    )
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, baselines);
criterion_main!(benches);
