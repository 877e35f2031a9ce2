//! Speed of one TransSC training step at the paper's sizes: TMLP encoder and a 16-surface
//! flat-seed manifold decoder (1024-d latent, widths 1026-513-256), batch 8, 2048 input and
//! output points, EMD loss (auction, ε = 1e-3 in normalised units), Adam; and of one
//! evaluation-mode forward pass. Two threads (`Par::rayon(2)` inside a 2-thread pool), the
//! target being a 2-core CPU.

use std::hint::black_box;
use std::time::Duration;

use completion::{EncoderKind, Loss, ModelConfig, SeedKind, TransSc};
use criterion::{Criterion, SamplingMode, criterion_group, criterion_main};
use metrics::AuctionEmd;
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 8;
const POINTS: usize = 2048;

/// Points on the unit sphere: a stand-in target with the paper's scale.
fn sphere(n: usize, seed: u64) -> Vec<f32> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .flat_map(|_| {
            let (z, phi) = (
                r.random_range(-1.0f32..1.0),
                r.random_range(0.0f32..6.2831855),
            );
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect()
}

fn train_step(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a 2-thread pool");
    let cfg = ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat);
    let mut model = TransSc::new(cfg, 1, Par::rayon(2)).expect("paper-size model");
    let config = AdamConfig {
        lr: 1e-4,
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(config, model.store.num_params()).expect("Adam");
    let partial: Vec<f32> = sphere(BATCH * POINTS, 1)
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2].abs()])
        .collect();
    let complete = sphere(BATCH * POINTS, 2);
    let loss = Loss::Emd(AuctionEmd::new(1e-3).expect("epsilon"));
    let mut rng = ChaCha8Rng::seed_from_u64(3);

    let mut g = c.benchmark_group("transsc_paper_size");
    // A step takes seconds: one iteration per sample.
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10).warm_up_time(Duration::from_millis(1));
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("train_step_b8_2048_tmlp_emd_2threads", |b| {
        b.iter(|| {
            pool.install(|| {
                black_box(
                    model
                        .train_step(
                            &mut adam, &loss, &partial, &complete, BATCH, POINTS, POINTS, &mut rng,
                        )
                        .expect("train step"),
                )
            })
        })
    });
    g.bench_function("forward_eval_b8_2048_tmlp_2threads", |b| {
        b.iter(|| {
            pool.install(|| {
                black_box(
                    model
                        .forward(&partial, BATCH, POINTS, Mode::Eval, &mut rng)
                        .expect("forward")[0],
                )
            })
        })
    });
    g.finish();
}

criterion_group!(benches, train_step);
criterion_main!(benches);
