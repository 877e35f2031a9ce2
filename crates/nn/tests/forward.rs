//! Forward passes against independent references: naive triple-loop products, attention with
//! the full score matrix in f64, normalisation formulas in f64, brute-force pooling.

mod common;

use common::*;
use nn::*;

fn naive_linear(
    x: &[f32],
    w: &[f32],
    b: Option<&[f32]>,
    rows: usize,
    ci: usize,
    co: usize,
) -> Vec<f64> {
    let mut y = vec![0.0; rows * co];
    for r in 0..rows {
        for o in 0..co {
            let mut s = b.map_or(0.0, |b| b[o] as f64);
            for i in 0..ci {
                s += x[r * ci + i] as f64 * w[o * ci + i] as f64;
            }
            y[r * co + o] = s;
        }
    }
    y
}

fn assert_close_f64(what: &str, got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g as f64 - w).abs() <= tol * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs {w}"
        );
    }
}

#[test]
fn linear_forward_matches_naive_product() {
    let mut r = rng(1);
    for &(rows, ci, co) in &[(9, 3, 7), (33, 2, 64), (70, 64, 48), (130, 128, 256)] {
        let x = rand_vec(&mut r, rows * ci, -1.0, 1.0);
        let w = rand_vec(&mut r, co * ci, -1.0, 1.0);
        let b = rand_vec(&mut r, co, -1.0, 1.0);
        for bias in [None, Some(&b[..])] {
            for par in [Par::Seq, Par::rayon(2)] {
                let mut y = vec![f32::NAN; rows * co];
                linear_forward(&mut y, &x, &w, bias, rows, ci, co, par).unwrap();
                let want = naive_linear(&x, &w, bias, rows, ci, co);
                assert_close_f64("linear", &y, &want, 1e-5);
            }
        }
    }
}

/// softmax(q kᵀ/√dh) v for one (cloud, head) pair with the whole score matrix, in f64.
fn naive_attention(q: &[f32], k: &[f32], v: &[f32], n: usize, dh: usize) -> Vec<f64> {
    let scale = 1.0 / (dh as f64).sqrt();
    let mut o = vec![0.0; n * dh];
    for i in 0..n {
        let s: Vec<f64> = (0..n)
            .map(|j| {
                (0..dh)
                    .map(|c| q[i * dh + c] as f64 * k[j * dh + c] as f64)
                    .sum::<f64>()
                    * scale
            })
            .collect();
        let m = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = s.iter().map(|x| (x - m).exp()).collect();
        let z: f64 = e.iter().sum();
        for c in 0..dh {
            o[i * dh + c] = (0..n).map(|j| e[j] / z * v[j * dh + c] as f64).sum();
        }
    }
    o
}

#[test]
fn attention_forward_matches_full_matrix_reference_for_any_chunk() {
    let (bh, n, dh) = (3, 37, 16);
    let len = bh * n * dh;
    let mut r = rng(2);
    let q = rand_vec(&mut r, len, -2.0, 2.0);
    let k = rand_vec(&mut r, len, -2.0, 2.0);
    let v = rand_vec(&mut r, len, -1.0, 1.0);
    let mut want = Vec::new();
    for t in 0..bh {
        let s = t * n * dh..(t + 1) * n * dh;
        want.extend(naive_attention(&q[s.clone()], &k[s.clone()], &v[s], n, dh));
    }
    for chunk in [1, 5, 16, n, n + 9] {
        for par in [Par::Seq, Par::rayon(2)] {
            let shape = AttentionShape {
                batch_heads: bh,
                points: n,
                d_head: dh,
                query_chunk: chunk,
            };
            let mut o = vec![f32::NAN; len];
            let mut st = AttentionStats::default();
            attention_forward(&mut o, &mut st, &q, &k, &v, shape, par).unwrap();
            assert_close_f64(&format!("attention chunk {chunk}"), &o, &want, 2e-6);
        }
    }
}

#[test]
fn multi_head_attention_matches_naive_per_head_reference() {
    let (batch, points, d, heads) = (2, 11, 16, 4);
    let (rows, dh) = (batch * points, d / heads);
    let mut r = rng(3);
    let mut store = ParamStore::new(9);
    let mut mha = MultiHeadAttention::new(&mut store, "attn", d, heads).unwrap();
    mha.query_chunk = 4;
    for p in [mha.in_proj_bias, mha.out_proj_bias] {
        let b = rand_vec(&mut r, p.len(), -0.5, 0.5);
        store.value_mut(p).unwrap().copy_from_slice(&b);
    }
    let x = rand_vec(&mut r, rows * d, -1.0, 1.0);
    let mut y = vec![0.0; rows * d];
    let mut cache = MhaCache::default();
    mha.forward(&store, &x, &mut y, &mut cache, batch, points, Par::rayon(2))
        .unwrap();

    let w_in = store.value(mha.in_proj_weight).unwrap();
    let b_in = store.value(mha.in_proj_bias).unwrap();
    let qkv = naive_linear(&x, w_in, Some(b_in), rows, d, 3 * d);
    let mut o = vec![0.0f32; rows * d];
    for b in 0..batch {
        for h in 0..heads {
            let take = |part: usize| -> Vec<f32> {
                (0..points)
                    .flat_map(|n| {
                        let row = (b * points + n) * 3 * d + part * d + h * dh;
                        qkv[row..row + dh]
                            .iter()
                            .map(|&v| v as f32)
                            .collect::<Vec<_>>()
                    })
                    .collect()
            };
            let oh = naive_attention(&take(0), &take(1), &take(2), points, dh);
            for n in 0..points {
                for c in 0..dh {
                    o[(b * points + n) * d + h * dh + c] = oh[n * dh + c] as f32;
                }
            }
        }
    }
    let w_out = store.value(mha.out_proj_weight).unwrap();
    let b_out = store.value(mha.out_proj_bias).unwrap();
    let want = naive_linear(&o, w_out, Some(b_out), rows, d, d);
    assert_close_f64("mha", &y, &want, 1e-5);
}

#[test]
fn batch_norm_train_normalises_and_updates_running_stats_like_pytorch() {
    let (rows, c) = (50, 4);
    let mut r = rng(4);
    let mut store = ParamStore::new(1);
    let bn = BatchNorm1d::new(&mut store, "bn", c).unwrap();
    let gamma = [0.5f32, 1.0, 2.0, -1.0];
    let beta = [0.0f32, 1.0, -1.0, 0.25];
    store.value_mut(bn.gamma).unwrap().copy_from_slice(&gamma);
    store.value_mut(bn.beta).unwrap().copy_from_slice(&beta);
    let x: Vec<f32> = (0..rows * c)
        .map(|i| rand::Rng::random_range(&mut r, -1.0..1.0) * (1 + i % c) as f32 + (i % c) as f32)
        .collect();
    let mut y = vec![0.0; rows * c];
    let mut cache = BatchNormCache::default();
    bn.forward(
        &mut store,
        &x,
        &mut y,
        &mut cache,
        rows,
        Mode::Train,
        Par::rayon(2),
    )
    .unwrap();
    let rm = store.buffer_values(bn.running_mean).unwrap().to_vec();
    let rv = store.buffer_values(bn.running_var).unwrap().to_vec();
    for ch in 0..c {
        let col: Vec<f64> = (0..rows).map(|r| x[r * c + ch] as f64).collect();
        let mean = col.iter().sum::<f64>() / rows as f64;
        let ss: f64 = col.iter().map(|v| (v - mean).powi(2)).sum();
        let var = ss / rows as f64;
        for rr in 0..rows {
            let want = (col[rr] - mean) / (var + 1e-5).sqrt() * gamma[ch] as f64 + beta[ch] as f64;
            assert!((y[rr * c + ch] as f64 - want).abs() < 1e-5 * (1.0 + want.abs()));
        }
        // Running statistics start at (0, 1): one update with momentum 0.1, unbiased variance.
        assert!((rm[ch] as f64 - 0.1 * mean).abs() < 1e-6);
        assert!((rv[ch] as f64 - (0.9 + 0.1 * ss / (rows - 1) as f64)).abs() < 1e-5);
    }
    // Evaluation mode uses the running statistics.
    let mut y_eval = vec![0.0; rows * c];
    bn.forward(
        &mut store,
        &x,
        &mut y_eval,
        &mut cache,
        rows,
        Mode::Eval,
        Par::Seq,
    )
    .unwrap();
    for i in 0..rows * c {
        let ch = i % c;
        let want = (x[i] as f64 - rm[ch] as f64) / (rv[ch] as f64 + 1e-5).sqrt() * gamma[ch] as f64
            + beta[ch] as f64;
        assert!((y_eval[i] as f64 - want).abs() < 1e-5 * (1.0 + want.abs()));
    }
    assert_eq!(
        store.buffer_values(bn.running_mean).unwrap(),
        &rm[..],
        "eval must not update"
    );
}

#[test]
fn batch_norm_with_fused_activation_equals_batch_norm_then_activation_bit_for_bit() {
    let (rows, c) = (300, 24);
    let mut r = rng(9);
    let x = rand_vec(&mut r, rows * c, -3.0, 3.0);
    for act in [
        EpilogueActivation::Relu,
        EpilogueActivation::Tanh,
        EpilogueActivation::Identity,
    ] {
        for mode in [Mode::Train, Mode::Eval] {
            // Two stores from one seed, so the running statistics start (and end) equal.
            let mut s1 = ParamStore::new(3);
            let bn = BatchNorm1d::new(&mut s1, "bn", c).unwrap();
            let mut s2 = s1.clone();
            let (mut c1, mut c2) = (BatchNormCache::default(), BatchNormCache::default());
            let mut want = vec![0.0; rows * c];
            bn.forward(&mut s1, &x, &mut want, &mut c1, rows, mode, Par::rayon(2))
                .unwrap();
            match act {
                EpilogueActivation::Relu => relu_in_place(&mut want, Par::Seq),
                EpilogueActivation::Tanh => tanh_in_place(&mut want, Par::Seq),
                EpilogueActivation::Identity => {}
            }
            let mut got = vec![0.0; rows * c];
            bn.forward_act(
                &mut s2,
                &x,
                &mut got,
                &mut c2,
                rows,
                mode,
                act,
                Par::rayon(2),
            )
            .unwrap();
            assert_eq!(bits(&got), bits(&want), "{act:?} {mode:?}");
            assert_eq!(bits(s1.buffers()), bits(s2.buffers()), "{act:?} {mode:?}");
            assert_eq!(c1, c2);
        }
    }
}

#[test]
fn layer_norm_matches_formula() {
    let (rows, c) = (9, 128);
    let mut r = rng(5);
    let x = rand_vec(&mut r, rows * c, -3.0, 5.0);
    let g = rand_vec(&mut r, c, 0.5, 1.5);
    let b = rand_vec(&mut r, c, -1.0, 1.0);
    let mut y = vec![0.0; rows * c];
    let mut cache = LayerNormCache::default();
    layer_norm_forward(&mut y, &mut cache, &x, &g, &b, rows, c, 1e-5, Par::rayon(2)).unwrap();
    for rr in 0..rows {
        let row: Vec<f64> = x[rr * c..(rr + 1) * c].iter().map(|&v| v as f64).collect();
        let mean = row.iter().sum::<f64>() / c as f64;
        let var = row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / c as f64;
        for ch in 0..c {
            let want = (row[ch] - mean) / (var + 1e-5).sqrt() * g[ch] as f64 + b[ch] as f64;
            assert!((y[rr * c + ch] as f64 - want).abs() < 2e-5 * (1.0 + want.abs()));
        }
    }
}

#[test]
fn max_pool_picks_first_maximum_and_propagates_nan() {
    let (batch, points, c) = (2, 4, 3);
    #[rustfmt::skip]
    let x = vec![
        1.0, 5.0, -1.0,   3.0, 5.0, -2.0,   2.0, 0.0, -0.5,   3.0, 1.0, -3.0,
        0.0, f32::NAN, 1.0,   7.0, 2.0, 1.0,   -1.0, 9.0, 0.0,   6.0, 1.0, 2.0,
    ];
    let mut y = vec![0.0; batch * c];
    let mut am = Vec::new();
    max_pool_points_forward(&mut y, &mut am, &x, batch, points, c, Par::Seq).unwrap();
    assert_eq!(&y[..3], &[3.0, 5.0, -0.5]);
    assert_eq!(&am[..3], &[1, 0, 2], "ties go to the first point");
    assert_eq!((y[3], y[5]), (7.0, 2.0));
    assert!(y[4].is_nan());
    assert_eq!(&am[3..], &[1, 0, 3]);
}

#[test]
fn broadcast_concat_linear_equals_linear_on_the_materialised_concat() {
    // A 2-D and a 3-D local input take the row-update path (one and three column blocks), a
    // 12-D one the matrix product.
    for (cl, c_out) in [(2, 24), (3, 300), (12, 24)] {
        let (batch, points, cg) = (3, 17, 40);
        let mut r = rng(6);
        let mut store = ParamStore::new(3);
        let fused =
            BroadcastConcatLinear::new(&mut store, "dec.conv1", cg, cl, c_out, true).unwrap();
        let plain = Linear {
            weight: fused.weight,
            bias: fused.bias,
            c_in: cg + cl,
            c_out,
        };
        let g = rand_vec(&mut r, batch * cg, -1.0, 1.0);
        let l = rand_vec(&mut r, batch * points * cl, -1.0, 1.0);
        let rows = batch * points;
        let mut cat = vec![0.0; rows * (cg + cl)];
        broadcast_concat_forward(&mut cat, &g, &l, batch, points, cg, cl).unwrap();
        let mut want = vec![0.0; rows * c_out];
        plain
            .forward(&store, &cat, &mut want, rows, Par::Seq)
            .unwrap();
        let mut got = vec![0.0; rows * c_out];
        fused
            .forward(&store, &g, &l, &mut got, batch, points, Par::Seq)
            .unwrap();
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5 * (1.0 + b.abs()));
        }
        // And the backward pass agrees with the composed one.
        let dy = rand_vec(&mut r, rows * c_out, -1.0, 1.0);
        let mut s1 = store.clone();
        let mut dcat = vec![0.0; cat.len()];
        plain
            .backward(&mut s1, &cat, &dy, Some(&mut dcat), rows, Par::Seq)
            .unwrap();
        let (mut dg1, mut dl1) = (vec![0.0; g.len()], vec![0.0; l.len()]);
        broadcast_concat_backward(Some(&mut dg1), Some(&mut dl1), &dcat, batch, points, cg, cl)
            .unwrap();
        let mut s2 = store.clone();
        let (mut dg2, mut dl2) = (vec![0.0; g.len()], vec![0.0; l.len()]);
        fused
            .backward(
                &mut s2,
                &g,
                &l,
                &dy,
                Some(&mut dg2),
                Some(&mut dl2),
                batch,
                points,
                Par::Seq,
            )
            .unwrap();
        for (a, b) in s2
            .grads()
            .iter()
            .chain(&dg2)
            .chain(&dl2)
            .zip(s1.grads().iter().chain(&dg1).chain(&dl1))
        {
            assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
}

#[test]
fn narrow_local_kernels_match_f64_sums_and_do_not_depend_on_threads() {
    // 300 outputs: two full column blocks and a partial one.
    let (batch, points, cl, c_out) = (3, 11, 3, 300);
    let rows = batch * points;
    let mut r = rng(8);
    let g = rand_vec(&mut r, batch * c_out, -1.0, 1.0);
    let local = rand_vec(&mut r, rows * cl, -1.0, 1.0);
    let wl_t = rand_vec(&mut r, cl * c_out, -1.0, 1.0);
    let s = PointShape {
        batch,
        points,
        cl,
        c_out,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    for relu in [false, true] {
        let mut want = vec![0.0f64; rows * c_out];
        for row in 0..rows {
            for c in 0..c_out {
                let mut v = g[(row / points) * c_out + c] as f64;
                for j in 0..cl {
                    v += local[row * cl + j] as f64 * wl_t[j * c_out + c] as f64;
                }
                want[row * c_out + c] = if relu { v.max(0.0) } else { v };
            }
        }
        let mut seq = vec![0.0; rows * c_out];
        broadcast_plus_local(&mut seq, &g, &local, &wl_t, s, relu, Par::Seq).unwrap();
        assert_close_f64("broadcast_plus_local", &seq, &want, 1e-6);
        let mut par = vec![f32::NAN; rows * c_out];
        pool.install(|| broadcast_plus_local(&mut par, &g, &local, &wl_t, s, relu, Par::rayon(3)))
            .unwrap();
        assert_eq!(seq, par);
        // A piece of the batch (rows 7..20, across a cloud boundary) is the same rows of it.
        let mut piece = vec![0.0; 13 * c_out];
        let l = &local[7 * cl..20 * cl];
        broadcast_plus_local_from(&mut piece, &g, l, &wl_t, (s, 7), relu, Par::Seq).unwrap();
        assert_eq!(piece, seq[7 * c_out..20 * c_out]);
        let err = broadcast_plus_local_from(&mut piece, &g, l, &wl_t, (s, 25), relu, Par::Seq)
            .unwrap_err();
        assert!(err.to_string().contains("first_row"), "{err}");
    }
    let dout = rand_vec(&mut r, rows * c_out, -1.0, 1.0);
    let mask = rand_vec(&mut r, rows * c_out, -1.0, 1.0);
    for m in [None, Some(&mask[..])] {
        let kept = |i: usize| m.is_none_or(|m| m[i] > 0.0);
        let (mut sums_want, mut prod_want) =
            (vec![0.0f64; batch * c_out], vec![0.0f64; cl * c_out]);
        for row in 0..rows {
            for c in 0..c_out {
                let i = row * c_out + c;
                let d = if kept(i) { dout[i] as f64 } else { 0.0 };
                sums_want[(row / points) * c_out + c] += d;
                for j in 0..cl {
                    prod_want[j * c_out + c] += d * local[row * cl + j] as f64;
                }
            }
        }
        let (mut sums, mut prod) = (vec![f32::NAN; batch * c_out], vec![f32::NAN; cl * c_out]);
        point_sums_and_local_products(&mut sums, &mut prod, &dout, m, &local, s, Par::Seq).unwrap();
        assert_close_f64("sums", &sums, &sums_want, 1e-5);
        assert_close_f64("products", &prod, &prod_want, 1e-5);
        let (mut sums_p, mut prod_p) = (vec![0.0; batch * c_out], vec![0.0; cl * c_out]);
        pool.install(|| {
            point_sums_and_local_products(
                &mut sums_p,
                &mut prod_p,
                &dout,
                m,
                &local,
                s,
                Par::rayon(3),
            )
        })
        .unwrap();
        assert_eq!((sums, prod), (sums_p, prod_p));
    }
    // A buffer of the wrong length is an error naming it, not a panic.
    let mut short = vec![0.0; 5];
    let err = broadcast_plus_local(&mut short, &g, &local, &wl_t, s, false, Par::Seq).unwrap_err();
    assert!(err.to_string().contains("out"), "{err}");
}

#[test]
fn dropout_masks_are_seeded_scaled_and_the_identity_in_eval() {
    let n = 100_000;
    let x = vec![1.0f32; n];
    let mut y = vec![0.0; n];
    let mut mask = Vec::new();
    dropout_forward(&mut y, &mut mask, &x, 0.25, Mode::Train, &mut rng(9)).unwrap();
    let zeros = y.iter().filter(|&&v| v == 0.0).count() as f64 / n as f64;
    assert!((zeros - 0.25).abs() < 0.01, "dropped fraction {zeros}");
    assert!(y.iter().all(|&v| v == 0.0 || v == 1.0 / 0.75));
    let mut y2 = vec![0.0; n];
    let mut mask2 = Vec::new();
    dropout_forward(&mut y2, &mut mask2, &x, 0.25, Mode::Train, &mut rng(9)).unwrap();
    assert_eq!(mask, mask2, "same seed, same mask");
    dropout_forward(&mut y2, &mut mask2, &x, 0.25, Mode::Train, &mut rng(10)).unwrap();
    assert_ne!(mask, mask2);
    dropout_forward(&mut y2, &mut mask2, &x, 0.25, Mode::Eval, &mut rng(9)).unwrap();
    assert_eq!(y2, x);
    assert!(matches!(
        dropout_forward(&mut y2, &mut mask2, &x, 1.0, Mode::Train, &mut rng(9)),
        Err(NnError::InvalidParameter { .. })
    ));
}

/// The mask is rand's `random::<f32>() < p`, element by element from the generator, however
/// the words are drawn; the residual variant adds in the same pass and agrees across threads.
#[test]
fn dropout_masks_follow_the_generator_in_order_and_the_residual_variant_matches() {
    use rand::Rng;
    let (n, p) = (10_000 + 37, 0.3f32);
    let mut r = rng(3);
    let x = rand_vec(&mut r, n, -1.0, 1.0);
    let res = rand_vec(&mut r, n, -1.0, 1.0);
    let mut want_rng = rng(21);
    let keep = 1.0 / (1.0 - p);
    let want: Vec<f32> = (0..n)
        .map(|_| {
            if want_rng.random::<f32>() < p {
                0.0
            } else {
                keep
            }
        })
        .collect();
    let (mut y, mut mask) = (vec![0.0; n], Vec::new());
    let mut gen_rng = rng(21);
    dropout_forward(&mut y, &mut mask, &x, p, Mode::Train, &mut gen_rng).unwrap();
    assert_eq!(mask, want);
    // The generator is left where per-element draws would leave it.
    assert_eq!(gen_rng.random::<u64>(), want_rng.random::<u64>());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let (mut z, mut mask2) = (vec![0.0; n], Vec::new());
    pool.install(|| {
        dropout_residual_forward(
            &mut z,
            &mut mask2,
            &x,
            &res,
            p,
            Mode::Train,
            &mut rng(21),
            Par::rayon(3),
        )
    })
    .unwrap();
    assert_eq!(mask2, want);
    for i in 0..n {
        assert_eq!(z[i], y[i] + res[i], "element {i}");
    }
    dropout_residual_forward(
        &mut z,
        &mut mask2,
        &x,
        &res,
        p,
        Mode::Eval,
        &mut rng(21),
        Par::Seq,
    )
    .unwrap();
    assert!(z.iter().zip(&x).zip(&res).all(|((&z, &x), &r)| z == x + r));
    let err = dropout_residual_forward(
        &mut z,
        &mut mask2,
        &x,
        &res[1..],
        p,
        Mode::Train,
        &mut rng(1),
        Par::Seq,
    )
    .unwrap_err();
    assert!(err.to_string().contains("residual"), "{err}");
}

/// Column extremes with their rows against a brute-force scan: the first row wins ties, a NaN
/// never wins, the bias is added in place, and the squared deviations match f64.
#[test]
fn fold_extremes_matches_a_scan() {
    let (rows, c) = (37, 50);
    let mut r = rng(12);
    let mut z = rand_vec(&mut r, rows * c, -1.0, 1.0);
    // Channel 3: a tie between rows 5 and 9; channel 4: a NaN in row 2.
    z[5 * c + 3] = 7.0;
    z[9 * c + 3] = 7.0;
    z[2 * c + 4] = f32::NAN;
    let bias = rand_vec(&mut r, c, -0.5, 0.5);
    let mean = rand_vec(&mut r, c, -0.2, 0.2);
    let want_z: Vec<f32> = z
        .iter()
        .enumerate()
        .map(|(i, &v)| v + bias[i % c])
        .collect();
    let (mut max, mut argmax) = (vec![f32::NEG_INFINITY; c], vec![0u32; c]);
    let (mut min, mut argmin) = (vec![f32::INFINITY; c], vec![0u32; c]);
    let mut sq = vec![0.0f32; c];
    let mut ext = ChannelExtremes {
        max: &mut max,
        argmax: &mut argmax,
        min: &mut min,
        argmin: &mut argmin,
    };
    fold_extremes(&mut z, &bias, 100, &mut ext, Some((&mean, &mut sq))).unwrap();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(bits(&z) == bits(&want_z), "the bias is added in place");
    for ch in 0..c {
        let col: Vec<f32> = (0..rows).map(|i| want_z[i * c + ch]).collect();
        let (mut bi, mut si) = (0, 0);
        for (i, &v) in col.iter().enumerate() {
            if v > col[bi] || col[bi].is_nan() && !v.is_nan() {
                bi = i;
            }
            if v < col[si] || col[si].is_nan() && !v.is_nan() {
                si = i;
            }
        }
        assert_eq!(
            (max[ch], argmax[ch]),
            (col[bi], 100 + bi as u32),
            "max of {ch}"
        );
        assert_eq!(
            (min[ch], argmin[ch]),
            (col[si], 100 + si as u32),
            "min of {ch}"
        );
        if ch != 4 {
            let want: f64 = col.iter().map(|&v| ((v - mean[ch]) as f64).powi(2)).sum();
            assert!((sq[ch] as f64 - want).abs() <= 1e-5 * want, "sq of {ch}");
        }
    }
    assert_eq!(argmax[3], 105, "the first of two equal maxima");
    assert!(sq[4].is_nan());
    let mut short = vec![0.0; c - 1];
    let mut ext = ChannelExtremes {
        max: &mut short,
        argmax: &mut argmax,
        min: &mut min,
        argmin: &mut argmin,
    };
    let err = fold_extremes(&mut z, &bias, 0, &mut ext, None).unwrap_err();
    assert!(err.to_string().contains("max"), "{err}");
}

#[test]
fn concat_and_broadcast_layouts() {
    let a = [1.0, 2.0, 3.0, 4.0]; // [2 rows, 2]
    let b = [9.0, 8.0]; // [2 rows, 1]
    let mut y = [0.0; 6];
    concat_forward(&mut y, &a, &b, 2, 2, 1).unwrap();
    assert_eq!(y, [1.0, 2.0, 9.0, 3.0, 4.0, 8.0]);
    let v = [1.0, 2.0, 3.0, 4.0]; // [2 clouds, 2]
    let mut y = [0.0; 12]; // [2, 3 points, 2]
    broadcast_points_forward(&mut y, &v, 2, 3, 2).unwrap();
    assert_eq!(
        y,
        [1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 3.0, 4.0, 3.0, 4.0, 3.0, 4.0]
    );
    let seeds = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]; // [2 clouds, 3 points, 1]
    let mut y = [0.0; 18];
    broadcast_concat_forward(&mut y, &v, &seeds, 2, 3, 2, 1).unwrap();
    assert_eq!(&y[..6], &[1.0, 2.0, 0.1, 1.0, 2.0, 0.2]);
    assert_eq!(&y[15..], &[3.0, 4.0, 0.6]);
}

#[test]
fn in_place_activations_match_the_out_of_place_ones_bit_for_bit() {
    // Long enough to span several parallel chunks; NaN and ±0 included.
    let mut x: Vec<f32> = (0..100_000)
        .map(|i| ((i * 7919) % 2001) as f32 * 0.01 - 10.0)
        .collect();
    x[3] = f32::NAN;
    x[4] = -0.0;
    for par in [Par::Seq, Par::rayon(2)] {
        let mut want = vec![0.0; x.len()];
        relu_forward(&mut want, &x, par).unwrap();
        let mut got = x.clone();
        relu_in_place(&mut got, par);
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want), "relu");
        assert_eq!(got[3], 0.0, "NaN becomes 0 as in relu_forward");
        tanh_forward(&mut want, &x, par).unwrap();
        let mut got = x.clone();
        tanh_in_place(&mut got, par);
        assert_eq!(bits(&got[..3]), bits(&want[..3]), "tanh");
        assert!(got[3].is_nan());
        assert_eq!(bits(&got[4..]), bits(&want[4..]), "tanh");
        // The ReLU's backward in place against the accumulating one on a zero buffer, with
        // the output of a ReLU (zeros where the mask is off) and a gradient with a NaN.
        let mut y = vec![0.0; x.len()];
        relu_forward(&mut y, &x, par).unwrap();
        let mut g: Vec<f32> = (0..x.len()).map(|i| (i % 13) as f32 - 6.0).collect();
        g[7] = f32::NAN;
        let mut want = vec![0.0; x.len()];
        relu_backward(&mut want, &g, &y, par).unwrap();
        let mut got = g.clone();
        relu_backward_in_place(&mut got, &y, par).unwrap();
        assert_eq!(bits(&got), bits(&want), "relu backward");
        assert!(matches!(
            relu_backward_in_place(&mut got[1..], &y, par),
            Err(NnError::Shape { .. })
        ));
    }
}
