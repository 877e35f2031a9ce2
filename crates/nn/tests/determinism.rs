//! Same seed and thread count ⇒ the same bits: a small network (every layer kind) trained for
//! two steps twice, and the crate's own parallel loops giving the same bits on one thread as on
//! two.

mod common;

use common::*;
use nn::*;

struct Net {
    fc1: Linear,
    bn1: BatchNorm1d,
    fc2: Linear,
    attn: MultiHeadAttention,
    ln: LayerNorm,
    dec: BroadcastConcatLinear,
}

const B: usize = 2;
const N: usize = 512;
const D: usize = 32;

fn build(seed: u64) -> (ParamStore, Net) {
    let mut s = ParamStore::new(seed);
    let net = Net {
        fc1: Linear::new(&mut s, "fc1", 3, 16, true).unwrap(),
        bn1: BatchNorm1d::new(&mut s, "bn1", 16).unwrap(),
        fc2: Linear::new(&mut s, "fc2", 16, D, true).unwrap(),
        attn: MultiHeadAttention::new(&mut s, "attn", D, 4).unwrap(),
        ln: LayerNorm::new(&mut s, "ln", D).unwrap(),
        dec: BroadcastConcatLinear::new(&mut s, "dec", D, 2, 3, true).unwrap(),
    };
    (s, net)
}

/// Forward, a linear-functional loss, backward and one Adam step; returns every output and
/// gradient produced along the way.
fn train_step(
    s: &mut ParamStore,
    net: &Net,
    adam: &mut Adam,
    x: &[f32],
    seeds: &[f32],
    par: Par,
) -> Vec<f32> {
    let rows = B * N;
    let mut log = Vec::new();
    let mut h1 = vec![0.0; rows * 16];
    net.fc1.forward(s, x, &mut h1, rows, par).unwrap();
    let mut h2 = vec![0.0; rows * 16];
    let mut bn_cache = BatchNormCache::default();
    net.bn1
        .forward(s, &h1, &mut h2, &mut bn_cache, rows, Mode::Train, par)
        .unwrap();
    let mut h3 = vec![0.0; rows * 16];
    relu_forward(&mut h3, &h2, par).unwrap();
    let mut h4 = vec![0.0; rows * D];
    net.fc2.forward(s, &h3, &mut h4, rows, par).unwrap();
    let mut h5 = vec![0.0; rows * D];
    let mut attn_cache = MhaCache::default();
    net.attn
        .forward(s, &h4, &mut h5, &mut attn_cache, B, N, par)
        .unwrap();
    let mut h6 = vec![0.0; rows * D];
    add_forward(&mut h6, &h4, &h5).unwrap();
    let mut h7 = vec![0.0; rows * D];
    let mut ln_cache = LayerNormCache::default();
    net.ln
        .forward(s, &h6, &mut h7, &mut ln_cache, rows, par)
        .unwrap();
    let mut latent = vec![0.0; B * D];
    let mut argmax = Vec::new();
    max_pool_points_forward(&mut latent, &mut argmax, &h7, B, N, D, par).unwrap();
    let mut out = vec![0.0; rows * 3];
    net.dec
        .forward(s, &latent, seeds, &mut out, B, N, par)
        .unwrap();
    log.extend_from_slice(&out);

    let r = rand_vec(&mut rng(99), rows * 3, -1.0, 1.0);
    s.zero_grad();
    let mut d_latent = vec![0.0; B * D];
    net.dec
        .backward(s, &latent, seeds, &r, Some(&mut d_latent), None, B, N, par)
        .unwrap();
    let mut d7 = vec![0.0; rows * D];
    max_pool_points_backward(&mut d7, &d_latent, &argmax, B, N, D).unwrap();
    let mut d6 = vec![0.0; rows * D];
    net.ln
        .backward(s, &h6, &d7, Some(&mut d6), &ln_cache, rows, par)
        .unwrap();
    let mut d4 = d6.clone(); // residual branch
    net.attn
        .backward(s, &h4, &d6, Some(&mut d4), &mut attn_cache, B, N, par)
        .unwrap();
    let mut d3 = vec![0.0; rows * 16];
    net.fc2
        .backward(s, &h3, &d4, Some(&mut d3), rows, par)
        .unwrap();
    let mut d2 = vec![0.0; rows * 16];
    relu_backward(&mut d2, &d3, &h3, par).unwrap();
    let mut d1 = vec![0.0; rows * 16];
    net.bn1
        .backward(s, &h1, &d2, Some(&mut d1), &bn_cache, rows, par)
        .unwrap();
    net.fc1.backward(s, x, &d1, None, rows, par).unwrap();
    log.extend_from_slice(s.grads());
    adam.step(s, par).unwrap();
    log.extend_from_slice(s.values());
    log.extend_from_slice(s.buffers());
    log
}

fn run(par: Par) -> Vec<f32> {
    let (mut s, net) = build(42);
    let mut adam = Adam::new(AdamConfig::default(), s.num_params()).unwrap();
    let mut r = rng(5);
    let x = rand_vec(&mut r, B * N * 3, -1.0, 1.0);
    let seeds = rand_vec(&mut r, B * N * 2, -1.0, 1.0);
    let mut log = train_step(&mut s, &net, &mut adam, &x, &seeds, par);
    log.extend(train_step(&mut s, &net, &mut adam, &x, &seeds, par));
    log
}

#[test]
fn two_training_runs_are_bit_identical() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let (a, b) = pool.install(|| (run(Par::rayon(2)), run(Par::rayon(2))));
    assert_eq!(bits(&a), bits(&b));
    assert!(a.iter().all(|v| v.is_finite()));
    // A different initialisation seed gives a different network.
    let (s1, _) = build(42);
    let (s2, _) = build(43);
    assert_ne!(bits(s1.values()), bits(s2.values()));
}

#[test]
fn own_loops_give_the_same_bits_on_one_thread_and_two() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut r = rng(8);
    let shape = AttentionShape {
        batch_heads: 8,
        points: 300,
        d_head: 16,
        query_chunk: 64,
    };
    let len = 8 * 300 * 16;
    let (q, k, v) = (
        rand_vec(&mut r, len, -1.0, 1.0),
        rand_vec(&mut r, len, -1.0, 1.0),
        rand_vec(&mut r, len, -1.0, 1.0),
    );
    let d_o = rand_vec(&mut r, len, -1.0, 1.0);
    let attn = |par: Par| {
        let mut o = vec![0.0; len];
        let mut st = AttentionStats::default();
        attention_forward(&mut o, &mut st, &q, &k, &v, shape, par).unwrap();
        let (mut dq, mut dk, mut dv) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        attention_backward(
            &mut dq, &mut dk, &mut dv, &d_o, &q, &k, &v, &o, &st, shape, par,
        )
        .unwrap();
        [o, dq, dk, dv].concat()
    };
    let seq = attn(Par::Seq);
    let two = pool.install(|| attn(Par::rayon(2)));
    assert_eq!(bits(&seq), bits(&two));

    let (rows, c) = (5000, 24);
    let x = rand_vec(&mut r, rows * c, -2.0, 2.0);
    let dy = rand_vec(&mut r, rows * c, -1.0, 1.0);
    let g = rand_vec(&mut r, c, 0.5, 1.5);
    let b = rand_vec(&mut r, c, -0.5, 0.5);
    let norms = |par: Par| {
        let mut y = vec![0.0; rows * c];
        let mut cache = LayerNormCache::default();
        layer_norm_forward(&mut y, &mut cache, &x, &g, &b, rows, c, 1e-5, par).unwrap();
        let (mut dx, mut dg, mut db) = (vec![0.0; rows * c], vec![0.0; c], vec![0.0; c]);
        layer_norm_backward(
            Some(&mut dx),
            &mut dg,
            &mut db,
            &dy,
            &x,
            &g,
            &cache,
            rows,
            c,
            par,
        )
        .unwrap();
        let (mut rm, mut rv) = (vec![0.0; c], vec![1.0; c]);
        let mut y2 = vec![0.0; rows * c];
        let mut bc = BatchNormCache::default();
        let t = BatchNormTensors {
            gamma: &g,
            beta: &b,
            running_mean: &mut rm,
            running_var: &mut rv,
        };
        batch_norm_forward(
            &mut y2,
            &mut bc,
            t,
            &x,
            rows,
            c,
            BatchNormConfig::default(),
            Mode::Train,
            par,
        )
        .unwrap();
        let (mut dx2, mut dg2, mut db2) = (vec![0.0; rows * c], vec![0.0; c], vec![0.0; c]);
        batch_norm_backward(
            Some(&mut dx2),
            &mut dg2,
            &mut db2,
            &dy,
            &x,
            &g,
            &bc,
            rows,
            c,
            par,
        )
        .unwrap();
        [y, dx, dg, db, y2, dx2, dg2, db2, rm, rv].concat()
    };
    let seq = norms(Par::Seq);
    let two = pool.install(|| norms(Par::rayon(2)));
    assert_eq!(bits(&seq), bits(&two));
}
