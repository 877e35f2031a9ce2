//! Speed of the engine's heavy layers at the completion network's sizes: point-wise linear
//! layers (encoder 128→256 over 8·2048 points, decoder 1024→1024 over 8·1024 points, the
//! xyz → 64 first layer) and multi-head self-attention (8 clouds × 2048 points, d = 128,
//! 8 heads), each forward + backward, on one thread (`Par::Seq`) and on two (`Par::rayon(2)`
//! inside a 2-thread pool), the target being a 2-core CPU.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nn::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| r.random_range(-1.0f32..1.0)).collect()
}

fn pars() -> [(&'static str, Par); 2] {
    [("seq", Par::Seq), ("rayon2", Par::rayon(2))]
}

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a 2-thread pool")
}

fn linear(c: &mut Criterion) {
    let pool = pool();
    let mut g = c.benchmark_group("linear_fwd_bwd");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(4));
    for &(rows, c_in, c_out) in &[
        (8 * 2048, 128, 256),
        (8 * 1024, 1024, 1024),
        (8 * 2048, 3, 64),
    ] {
        let mut store = ParamStore::new(1);
        let lin = Linear::new(&mut store, "fc", c_in, c_out, true).expect("layer");
        let x = rand_vec(rows * c_in, 2);
        let dy = rand_vec(rows * c_out, 3);
        let mut y = vec![0.0; rows * c_out];
        let mut dx = vec![0.0; rows * c_in];
        // Multiply-adds: forward, weight gradient, input gradient.
        g.throughput(Throughput::Elements((3 * rows * c_in * c_out) as u64));
        for (name, par) in pars() {
            let id = BenchmarkId::new(name, format!("{rows}x{c_in}->{c_out}"));
            g.bench_function(id, |b| {
                pool.install(|| {
                    b.iter(|| {
                        lin.forward(&store, &x, &mut y, rows, par).expect("forward");
                        let di = (c_in > 3).then_some(&mut dx[..]);
                        lin.backward(&mut store, &x, &dy, di, rows, par)
                            .expect("backward");
                        black_box(&y);
                    })
                })
            });
        }
    }
    g.finish();
}

fn attention(c: &mut Criterion) {
    let pool = pool();
    let (batch, points, d, heads) = (8, 2048, 128, 8);
    let rows = batch * points;
    let mut store = ParamStore::new(1);
    let mut mha = MultiHeadAttention::new(&mut store, "attn", d, heads).expect("layer");
    let x = rand_vec(rows * d, 6);
    let dy = rand_vec(rows * d, 7);
    let mut y = vec![0.0; rows * d];
    let mut dx = vec![0.0; rows * d];
    let mut cache = MhaCache::default();
    let mut g = c.benchmark_group("mha_fwd_bwd_8x2048x128_h8");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(8));
    for chunk in [64, 256] {
        mha.query_chunk = chunk;
        for (name, par) in pars() {
            g.bench_function(BenchmarkId::new(name, format!("chunk{chunk}")), |b| {
                pool.install(|| {
                    b.iter(|| {
                        mha.forward(&store, &x, &mut y, &mut cache, batch, points, par)
                            .expect("forward");
                        mha.backward(
                            &mut store,
                            &x,
                            &dy,
                            Some(&mut dx),
                            &mut cache,
                            batch,
                            points,
                            par,
                        )
                        .expect("backward");
                        black_box(&dx);
                    })
                })
            });
        }
    }
    g.finish();
}

fn attention_core(c: &mut Criterion) {
    // The attention alone (no projections), forward and backward separately, per query chunk.
    let pool = pool();
    let (bh, n, dh) = (8 * 8, 2048, 16);
    let len = bh * n * dh;
    let (q, k, v, d_o) = (
        rand_vec(len, 8),
        rand_vec(len, 9),
        rand_vec(len, 10),
        rand_vec(len, 11),
    );
    let mut o = vec![0.0; len];
    let mut st = AttentionStats::default();
    let (mut dq, mut dk, mut dv) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
    let mut g = c.benchmark_group("attention_core_64x2048x16");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(4));
    for chunk in [64, 128] {
        let shape = AttentionShape {
            batch_heads: bh,
            points: n,
            d_head: dh,
            query_chunk: chunk,
        };
        for (name, par) in pars() {
            g.bench_function(BenchmarkId::new(format!("forward_{name}"), chunk), |b| {
                pool.install(|| {
                    b.iter(|| attention_forward(&mut o, &mut st, &q, &k, &v, shape, par))
                })
            });
            g.bench_function(BenchmarkId::new(format!("backward_{name}"), chunk), |b| {
                pool.install(|| {
                    b.iter(|| {
                        attention_backward(
                            &mut dq, &mut dk, &mut dv, &d_o, &q, &k, &v, &o, &st, shape, par,
                        )
                    })
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, linear, attention, attention_core);
criterion_main!(benches);
