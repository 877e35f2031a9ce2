//! The inference kernels (`nn::infer`) against independent references: the batch-norm fold
//! against a hand-computed case and against `Linear` followed by `BatchNorm1d` in evaluation
//! mode; the chunked, fused max-pool against the whole activation pooled by
//! `max_pool_points_forward`; the fused residual LayerNorm against an add and
//! `layer_norm_forward`; attention and multi-head attention without statistics against their
//! training forwards.

mod common;

use common::{rand_vec, rng};
use nn::{
    AttentionShape, AttentionStats, BatchNorm1d, Epilogue, EpilogueActivation, LayerNorm,
    LayerNormCache, Linear, MhaCache, MhaScratch, Mode, MultiHeadAttention, Par, ParamStore,
    attention_forward, attention_infer, layer_norm_forward, linear_epilogue_forward,
    linear_epilogue_max_pool, linear_forward, max_pool_points_forward, residual_layer_norm,
};

fn max_rel(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

#[test]
fn batch_norm_fold_matches_a_hand_computed_case() {
    // One input channel, two output channels: z = w·x + b, then (z − μ)/√(σ² + ε)·γ + β.
    let (w, b) = ([2.0f32, -1.0], [0.5f32, 1.0]);
    let (gamma, beta) = ([3.0f32, 0.5], [0.25f32, -2.0]);
    let (mean, var, eps) = ([1.0f32, -1.0], [4.0f32 - 1e-5, 0.25 - 1e-5], 1e-5);
    let epi = Epilogue::fold_batch_norm(
        Some(&b),
        &gamma,
        &beta,
        &mean,
        &var,
        eps,
        EpilogueActivation::Identity,
    )
    .unwrap();
    // Channel 0: scale 3/2, shift (0.5 − 1)·1.5 + 0.25 = −0.5.
    // Channel 1: scale 0.5/0.5 = 1, shift (1 + 1)·1 − 2 = 0.
    let want_scale = [1.5f32, 1.0];
    let want_shift = [-0.5f32, 0.0];
    for c in 0..2 {
        assert!(
            (epi.scale()[c] - want_scale[c]).abs() < 1e-6,
            "{:?}",
            epi.scale()
        );
        assert!(
            (epi.shift()[c] - want_shift[c]).abs() < 1e-6,
            "{:?}",
            epi.shift()
        );
    }
    // x = 2: z = (4.5, −1), bn = ((4.5 − 1)·1.5 + 0.25, (−1 + 1)·1 − 2) = (5.5, −2).
    let mut out = [0.0f32; 2];
    linear_epilogue_forward(&mut out, &[2.0], &w, &epi, 1, 1, Par::Seq).unwrap();
    assert!(
        (out[0] - 5.5).abs() < 1e-5 && (out[1] + 2.0).abs() < 1e-5,
        "{out:?}"
    );
    let relu = Epilogue::fold_batch_norm(
        Some(&b),
        &gamma,
        &beta,
        &mean,
        &var,
        eps,
        EpilogueActivation::Relu,
    )
    .unwrap();
    linear_epilogue_forward(&mut out, &[2.0], &w, &relu, 1, 1, Par::Seq).unwrap();
    assert!((out[0] - 5.5).abs() < 1e-5 && out[1] == 0.0, "{out:?}");
}

#[test]
fn batch_norm_fold_equals_linear_then_eval_batch_norm() {
    let (rows, c_in, c_out) = (37, 11, 9);
    let mut store = ParamStore::new(3);
    let linear = Linear::new(&mut store, "l", c_in, c_out, true).unwrap();
    let bn = BatchNorm1d::new(&mut store, "bn", c_out).unwrap();
    let mut r = rng(5);
    // Statistics and affine parameters far from the identity.
    for (buf, lo, hi) in [(bn.running_mean, -0.5, 0.5), (bn.running_var, 0.2, 3.0)] {
        let v = rand_vec(&mut r, c_out, lo, hi);
        store.buffer_values_mut(buf).unwrap().copy_from_slice(&v);
    }
    for (p, lo, hi) in [(bn.gamma, 0.5, 2.0), (bn.beta, -1.0, 1.0)] {
        let v = rand_vec(&mut r, c_out, lo, hi);
        store.value_mut(p).unwrap().copy_from_slice(&v);
    }
    let x = rand_vec(&mut r, rows * c_in, -2.0, 2.0);
    let mut z = vec![0.0; rows * c_out];
    linear.forward(&store, &x, &mut z, rows, Par::Seq).unwrap();
    let mut want = vec![0.0; rows * c_out];
    let mut cache = Default::default();
    bn.forward(
        &mut store,
        &z,
        &mut want,
        &mut cache,
        rows,
        Mode::Eval,
        Par::Seq,
    )
    .unwrap();
    for (act, f) in [
        (EpilogueActivation::Identity, (|v| v) as fn(f32) -> f32),
        (EpilogueActivation::Relu, |v: f32| v.max(0.0)),
        (EpilogueActivation::Tanh, f32::tanh),
    ] {
        let epi = Epilogue::from_layers(&store, &linear, Some(&bn), act).unwrap();
        let mut got = vec![0.0; rows * c_out];
        let w = store.value(linear.weight).unwrap();
        linear_epilogue_forward(&mut got, &x, w, &epi, rows, c_in, Par::rayon(2)).unwrap();
        let want_act: Vec<f32> = want.iter().map(|&v| f(v)).collect();
        let rel = max_rel(&got, &want_act);
        assert!(rel < 1e-6, "{act:?}: {rel:e}");
    }
    // Without batch norm the epilogue is the bias.
    let epi = Epilogue::from_layers(&store, &linear, None, EpilogueActivation::Identity).unwrap();
    let mut got = vec![0.0; rows * c_out];
    let w = store.value(linear.weight).unwrap();
    linear_epilogue_forward(&mut got, &x, w, &epi, rows, c_in, Par::Seq).unwrap();
    assert!(max_rel(&got, &z) < 1e-6);
}

#[test]
fn fold_rejects_mismatched_shapes_and_bad_eps() {
    let one = [1.0f32];
    let two = [1.0f32, 1.0];
    let act = EpilogueActivation::Relu;
    assert!(matches!(
        Epilogue::fold_batch_norm(None, &two, &one, &two, &two, 1e-5, act),
        Err(nn::NnError::Shape { .. })
    ));
    assert!(matches!(
        Epilogue::fold_batch_norm(Some(&one), &two, &two, &two, &two, 1e-5, act),
        Err(nn::NnError::Shape { .. })
    ));
    assert!(matches!(
        Epilogue::fold_batch_norm(None, &two, &two, &two, &two, 0.0, act),
        Err(nn::NnError::InvalidParameter { .. })
    ));
    assert!(matches!(
        Epilogue::new(vec![], vec![], act),
        Err(nn::NnError::InvalidParameter { .. })
    ));
}

#[test]
fn chunked_fused_max_pool_equals_pooling_the_whole_activation() {
    let (points, c_in, c_out) = (301, 7, 13);
    let mut r = rng(9);
    let x = rand_vec(&mut r, points * c_in, -1.0, 1.0);
    let w = rand_vec(&mut r, c_out * c_in, -1.0, 1.0);
    let scale = rand_vec(&mut r, c_out, 0.5, 1.5);
    let shift = rand_vec(&mut r, c_out, -0.5, 0.5);
    let epi = Epilogue::new(scale, shift, EpilogueActivation::Relu).unwrap();
    let mut whole = vec![0.0; points * c_out];
    linear_epilogue_forward(&mut whole, &x, &w, &epi, points, c_in, Par::Seq).unwrap();
    let mut want = vec![0.0; c_out];
    let mut argmax = Vec::new();
    max_pool_points_forward(&mut want, &mut argmax, &whole, 1, points, c_out, Par::Seq).unwrap();
    for chunk in [1, 16, 64, 300, 301, 1000] {
        let mut got = vec![f32::NEG_INFINITY; c_out];
        let mut scratch = Vec::new();
        linear_epilogue_max_pool(&mut got, &mut scratch, &x, &w, &epi, points, c_in, chunk)
            .unwrap();
        // A chunk's product may round differently from the whole one (other kernels for
        // other shapes); the pool itself is exact.
        let rel = max_rel(&got, &want);
        assert!(rel < 1e-6, "chunk {chunk}: {rel:e}");
        if chunk >= points {
            assert_eq!(got, want, "chunk {chunk}");
        }
        assert!(scratch.len() <= chunk.min(points) * c_out);
    }
    // The pool is of the activation: a plain product's maximum would differ somewhere.
    let mut bare = vec![0.0; points * c_out];
    linear_forward(&mut bare, &x, &w, None, points, c_in, c_out, Par::Seq).unwrap();
    let mut bare_max = vec![0.0; c_out];
    max_pool_points_forward(
        &mut bare_max,
        &mut argmax,
        &bare,
        1,
        points,
        c_out,
        Par::Seq,
    )
    .unwrap();
    assert_ne!(bare_max, want);
}

#[test]
fn residual_layer_norm_equals_add_then_layer_norm() {
    let (rows, c) = (70, 24);
    let mut r = rng(2);
    let a = rand_vec(&mut r, rows * c, -2.0, 2.0);
    let b = rand_vec(&mut r, rows * c, -1.0, 3.0);
    let gamma = rand_vec(&mut r, c, 0.5, 1.5);
    let beta = rand_vec(&mut r, c, -0.5, 0.5);
    let sum: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    let mut want = vec![0.0; rows * c];
    let mut cache = LayerNormCache::default();
    layer_norm_forward(
        &mut want,
        &mut cache,
        &sum,
        &gamma,
        &beta,
        rows,
        c,
        1e-5,
        Par::Seq,
    )
    .unwrap();
    let mut got = vec![0.0; rows * c];
    residual_layer_norm(
        &mut got,
        &a,
        &b,
        &gamma,
        &beta,
        rows,
        c,
        1e-5,
        Par::rayon(2),
    )
    .unwrap();
    assert_eq!(got, want);
    let mut store = ParamStore::new(1);
    let ln = LayerNorm::new(&mut store, "ln", c).unwrap();
    assert!(matches!(
        ln.infer_residual(&store, &a, &b[1..], &mut got, rows, Par::Seq),
        Err(nn::NnError::Shape { .. })
    ));
}

#[test]
fn attention_without_statistics_matches_the_training_forward() {
    let (bh, n, dh) = (3, 150, 8);
    let mut r = rng(4);
    let q = rand_vec(&mut r, bh * n * dh, -2.0, 2.0);
    let k = rand_vec(&mut r, bh * n * dh, -2.0, 2.0);
    let v = rand_vec(&mut r, bh * n * dh, -1.0, 1.0);
    let mut want = vec![0.0; q.len()];
    let mut stats = AttentionStats::default();
    let shape = AttentionShape {
        batch_heads: bh,
        points: n,
        d_head: dh,
        query_chunk: 64,
    };
    attention_forward(&mut want, &mut stats, &q, &k, &v, shape, Par::Seq).unwrap();
    for (chunk, par) in [(64, Par::Seq), (7, Par::rayon(2)), (500, Par::Seq)] {
        let mut got = vec![0.0; q.len()];
        attention_infer(&mut got, &q, &k, &v, bh, n, dh, chunk, par).unwrap();
        let rel = max_rel(&got, &want);
        assert!(rel < 1e-5, "chunk {chunk}: {rel:e}");
    }
    let mut short = vec![0.0; q.len() - 1];
    assert!(matches!(
        attention_infer(&mut short, &q, &k, &v, bh, n, dh, 64, Par::Seq),
        Err(nn::NnError::Shape { .. })
    ));
}

#[test]
fn multi_head_attention_infer_matches_forward() {
    let (batch, points, d, heads) = (2, 90, 16, 4);
    let mut store = ParamStore::new(8);
    let mha = MultiHeadAttention::new(&mut store, "mha", d, heads).unwrap();
    let mut r = rng(6);
    // Non-zero biases (PyTorch initialises them to zero).
    for p in [mha.in_proj_bias, mha.out_proj_bias] {
        let len = store.value(p).unwrap().len();
        let v = rand_vec(&mut r, len, -0.5, 0.5);
        store.value_mut(p).unwrap().copy_from_slice(&v);
    }
    let x = rand_vec(&mut r, batch * points * d, -1.0, 1.0);
    let mut want = vec![0.0; x.len()];
    let mut cache = MhaCache::default();
    mha.forward(&store, &x, &mut want, &mut cache, batch, points, Par::Seq)
        .unwrap();
    let mut scratch = MhaScratch::default();
    for par in [Par::Seq, Par::rayon(2)] {
        let mut got = vec![0.0; x.len()];
        mha.infer(&store, &x, &mut got, &mut scratch, batch, points, par)
            .unwrap();
        let rel = max_rel(&got, &want);
        assert!(rel < 1e-5, "{par:?}: {rel:e}");
    }
    // A smaller call after a larger one reads nothing stale from the grown scratch.
    let mut one = vec![0.0; points * d];
    mha.infer(
        &store,
        &x[..points * d],
        &mut one,
        &mut scratch,
        1,
        points,
        Par::Seq,
    )
    .unwrap();
    assert!(max_rel(&one, &want[..points * d]) < 1e-5);
}
