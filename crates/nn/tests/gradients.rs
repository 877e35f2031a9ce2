//! Every layer's backward pass against central finite differences of a random linear
//! functional of its output (loss accumulated in f64), for inputs and parameters alike.

mod common;

use common::*;
use nn::*;

const SEQ: Par = Par::Seq;

#[test]
fn linear_gradients_direct_and_gemm_paths() {
    // The first shape is below the size at which products go to faer, the second above it.
    for &(rows, c_in, c_out) in &[(7, 3, 5), (40, 20, 12)] {
        let mut r = rng(10 + c_in as u64);
        let mut store = ParamStore::new(1);
        let lin = Linear::new(&mut store, "fc", c_in, c_out, true).unwrap();
        let x = rand_vec(&mut r, rows * c_in, -1.0, 1.0);
        let w_r = rand_vec(&mut r, rows * c_out, -1.0, 1.0);
        let loss = |s: &ParamStore, x: &[f32]| {
            let mut y = vec![0.0; rows * c_out];
            lin.forward(s, x, &mut y, rows, SEQ).unwrap();
            dot(&w_r, &y)
        };
        let mut dx = vec![0.0; rows * c_in];
        lin.backward(&mut store, &x, &w_r, Some(&mut dx), rows, SEQ)
            .unwrap();
        let num = numeric_grad(&x, EPS, |xp| loss(&store, xp));
        assert_grad_close("linear dx", &dx, &num, RTOL, ATOL);
        for p in [lin.weight, lin.bias.unwrap()] {
            let v0 = store.value(p).unwrap().to_vec();
            let num = numeric_grad(&v0, EPS, |vp| {
                let mut s = store.clone();
                s.value_mut(p).unwrap().copy_from_slice(vp);
                loss(&s, &x)
            });
            assert_grad_close("linear dparam", store.grad(p).unwrap(), &num, RTOL, ATOL);
        }
    }
}

#[test]
fn linear_backward_accumulates_and_skips_input_grad() {
    let (rows, c_in, c_out) = (6, 5, 4);
    let mut r = rng(3);
    let mut store = ParamStore::new(2);
    let lin = Linear::new(&mut store, "fc", c_in, c_out, false).unwrap();
    let x = rand_vec(&mut r, rows * c_in, -1.0, 1.0);
    let g = rand_vec(&mut r, rows * c_out, -1.0, 1.0);
    let mut dx = vec![0.0; rows * c_in];
    lin.backward(&mut store, &x, &g, Some(&mut dx), rows, SEQ)
        .unwrap();
    let once_w = store.grad(lin.weight).unwrap().to_vec();
    let once_x = dx.clone();
    lin.backward(&mut store, &x, &g, Some(&mut dx), rows, SEQ)
        .unwrap();
    for (a, b) in store.grad(lin.weight).unwrap().iter().zip(&once_w) {
        assert!((a - 2.0 * b).abs() <= 1e-6 * b.abs().max(1.0));
    }
    for (a, b) in dx.iter().zip(&once_x) {
        assert!((a - 2.0 * b).abs() <= 1e-6 * b.abs().max(1.0));
    }
    lin.backward(&mut store, &x, &g, None, rows, SEQ).unwrap();
    assert_eq!(store.num_params(), c_in * c_out);
}

#[test]
fn batch_norm_train_and_eval_gradients() {
    let (rows, c) = (12, 5);
    for mode in [Mode::Train, Mode::Eval] {
        let mut r = rng(20);
        let mut store = ParamStore::new(4);
        let bn = BatchNorm1d::new(&mut store, "bn", c).unwrap();
        // Non-trivial γ, β and running statistics so every term of the gradient matters.
        let g0 = rand_vec(&mut r, c, 0.5, 1.5);
        store.value_mut(bn.gamma).unwrap().copy_from_slice(&g0);
        let b0 = rand_vec(&mut r, c, -0.5, 0.5);
        store.value_mut(bn.beta).unwrap().copy_from_slice(&b0);
        let rm = rand_vec(&mut r, c, -0.3, 0.3);
        store
            .buffer_values_mut(bn.running_mean)
            .unwrap()
            .copy_from_slice(&rm);
        let rv = rand_vec(&mut r, c, 0.5, 2.0);
        store
            .buffer_values_mut(bn.running_var)
            .unwrap()
            .copy_from_slice(&rv);
        let x: Vec<f32> = rand_vec(&mut r, rows * c, -2.0, 2.0);
        let w_r = rand_vec(&mut r, rows * c, -1.0, 1.0);
        let loss = |s: &ParamStore, x: &[f32]| {
            let mut s = s.clone();
            let mut y = vec![0.0; rows * c];
            let mut cache = BatchNormCache::default();
            bn.forward(&mut s, x, &mut y, &mut cache, rows, mode, SEQ)
                .unwrap();
            dot(&w_r, &y)
        };
        let mut y = vec![0.0; rows * c];
        let mut cache = BatchNormCache::default();
        let mut s = store.clone();
        bn.forward(&mut s, &x, &mut y, &mut cache, rows, mode, SEQ)
            .unwrap();
        let mut dx = vec![0.0; rows * c];
        bn.backward(&mut s, &x, &w_r, Some(&mut dx), &cache, rows, SEQ)
            .unwrap();
        let num = numeric_grad(&x, EPS, |xp| loss(&store, xp));
        assert_grad_close(&format!("bn {mode:?} dx"), &dx, &num, RTOL, ATOL);
        for (name, p) in [("gamma", bn.gamma), ("beta", bn.beta)] {
            let v0 = store.value(p).unwrap().to_vec();
            let num = numeric_grad(&v0, EPS, |vp| {
                let mut t = store.clone();
                t.value_mut(p).unwrap().copy_from_slice(vp);
                loss(&t, &x)
            });
            assert_grad_close(
                &format!("bn {mode:?} {name}"),
                s.grad(p).unwrap(),
                &num,
                RTOL,
                ATOL,
            );
        }
    }
}

#[test]
fn layer_norm_gradients_for_input_gamma_and_beta() {
    let (rows, c) = (6, 7);
    let mut r = rng(30);
    let mut store = ParamStore::new(5);
    let ln = LayerNorm::new(&mut store, "ln", c).unwrap();
    let g0 = rand_vec(&mut r, c, 0.5, 1.5);
    store.value_mut(ln.gamma).unwrap().copy_from_slice(&g0);
    let b0 = rand_vec(&mut r, c, -0.5, 0.5);
    store.value_mut(ln.beta).unwrap().copy_from_slice(&b0);
    let x = rand_vec(&mut r, rows * c, -2.0, 2.0);
    let w_r = rand_vec(&mut r, rows * c, -1.0, 1.0);
    let loss = |s: &ParamStore, x: &[f32]| {
        let mut y = vec![0.0; rows * c];
        let mut cache = LayerNormCache::default();
        ln.forward(s, x, &mut y, &mut cache, rows, SEQ).unwrap();
        dot(&w_r, &y)
    };
    let mut y = vec![0.0; rows * c];
    let mut cache = LayerNormCache::default();
    ln.forward(&store, &x, &mut y, &mut cache, rows, SEQ)
        .unwrap();
    let mut dx = vec![0.0; rows * c];
    ln.backward(&mut store, &x, &w_r, Some(&mut dx), &cache, rows, SEQ)
        .unwrap();
    let num = numeric_grad(&x, EPS, |xp| loss(&store, xp));
    assert_grad_close("ln dx", &dx, &num, RTOL, ATOL);
    for (name, p) in [("gamma", ln.gamma), ("beta", ln.beta)] {
        let v0 = store.value(p).unwrap().to_vec();
        let num = numeric_grad(&v0, EPS, |vp| {
            let mut t = store.clone();
            t.value_mut(p).unwrap().copy_from_slice(vp);
            loss(&t, &x)
        });
        assert_grad_close(
            &format!("ln {name}"),
            store.grad(p).unwrap(),
            &num,
            RTOL,
            ATOL,
        );
    }
}

#[test]
fn relu_tanh_and_dropout_gradients() {
    let mut r = rng(40);
    let n = 50;
    // Keep ReLU inputs at least 0.05 from its kink so ±eps never crosses it.
    let x: Vec<f32> = rand_vec(&mut r, n, 0.05, 1.0)
        .into_iter()
        .enumerate()
        .map(|(i, v)| if i % 2 == 0 { v } else { -v })
        .collect();
    let w_r = rand_vec(&mut r, n, -1.0, 1.0);
    let relu = |x: &[f32]| {
        let mut y = vec![0.0; n];
        relu_forward(&mut y, x, SEQ).unwrap();
        y
    };
    let y = relu(&x);
    let mut dx = vec![0.0; n];
    relu_backward(&mut dx, &w_r, &y, SEQ).unwrap();
    assert_grad_close(
        "relu",
        &dx,
        &numeric_grad(&x, EPS, |xp| dot(&w_r, &relu(xp))),
        RTOL,
        ATOL,
    );

    let th = |x: &[f32]| {
        let mut y = vec![0.0; n];
        tanh_forward(&mut y, x, SEQ).unwrap();
        y
    };
    let y = th(&x);
    let mut dx = vec![0.0; n];
    tanh_backward(&mut dx, &w_r, &y, SEQ).unwrap();
    assert_grad_close(
        "tanh",
        &dx,
        &numeric_grad(&x, EPS, |xp| dot(&w_r, &th(xp))),
        RTOL,
        ATOL,
    );

    // Dropout with its mask held fixed is linear in the input.
    let mut mask = Vec::new();
    let mut y = vec![0.0; n];
    dropout_forward(&mut y, &mut mask, &x, 0.3, Mode::Train, &mut rng(1)).unwrap();
    let mut dx = vec![0.0; n];
    dropout_backward(&mut dx, &w_r, &mask, Par::Seq).unwrap();
    let fixed = |xp: &[f32]| {
        let mut y = vec![0.0; n];
        apply_mask(&mut y, xp, &mask).unwrap();
        dot(&w_r, &y)
    };
    assert_grad_close("dropout", &dx, &numeric_grad(&x, EPS, fixed), RTOL, ATOL);
}

#[test]
fn attention_core_gradients_with_ragged_query_chunks() {
    let shape = AttentionShape {
        batch_heads: 2,
        points: 7,
        d_head: 4,
        query_chunk: 3,
    };
    let len = shape.batch_heads * shape.points * shape.d_head;
    let mut r = rng(50);
    let q = rand_vec(&mut r, len, -1.5, 1.5);
    let k = rand_vec(&mut r, len, -1.5, 1.5);
    let v = rand_vec(&mut r, len, -1.0, 1.0);
    let w_r = rand_vec(&mut r, len, -1.0, 1.0);
    let fwd = |q: &[f32], k: &[f32], v: &[f32]| {
        let mut o = vec![0.0; len];
        let mut st = AttentionStats::default();
        attention_forward(&mut o, &mut st, q, k, v, shape, SEQ).unwrap();
        (o, st)
    };
    let (o, st) = fwd(&q, &k, &v);
    let (mut dq, mut dk, mut dv) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
    attention_backward(
        &mut dq, &mut dk, &mut dv, &w_r, &q, &k, &v, &o, &st, shape, SEQ,
    )
    .unwrap();
    let nq = numeric_grad(&q, EPS, |x| dot(&w_r, &fwd(x, &k, &v).0));
    let nk = numeric_grad(&k, EPS, |x| dot(&w_r, &fwd(&q, x, &v).0));
    let nv = numeric_grad(&v, EPS, |x| dot(&w_r, &fwd(&q, &k, x).0));
    assert_grad_close("attention dq", &dq, &nq, RTOL, ATOL);
    assert_grad_close("attention dk", &dk, &nk, RTOL, ATOL);
    assert_grad_close("attention dv", &dv, &nv, RTOL, ATOL);
}

#[test]
fn multi_head_attention_gradients_for_input_and_all_four_projections() {
    let (batch, points, d, heads) = (2, 5, 8, 2);
    let rows = batch * points;
    let mut r = rng(60);
    let mut store = ParamStore::new(6);
    let mut mha = MultiHeadAttention::new(&mut store, "attn", d, heads).unwrap();
    mha.query_chunk = 2;
    // Non-zero biases so their gradients are exercised through the softmax.
    for p in [mha.in_proj_bias, mha.out_proj_bias] {
        let b = rand_vec(&mut r, p.len(), -0.3, 0.3);
        store.value_mut(p).unwrap().copy_from_slice(&b);
    }
    let x = rand_vec(&mut r, rows * d, -1.5, 1.5);
    let w_r = rand_vec(&mut r, rows * d, -1.0, 1.0);
    let loss = |s: &ParamStore, x: &[f32]| {
        let mut y = vec![0.0; rows * d];
        let mut cache = MhaCache::default();
        mha.forward(s, x, &mut y, &mut cache, batch, points, SEQ)
            .unwrap();
        dot(&w_r, &y)
    };
    let mut y = vec![0.0; rows * d];
    let mut cache = MhaCache::default();
    mha.forward(&store, &x, &mut y, &mut cache, batch, points, SEQ)
        .unwrap();
    let mut dx = vec![0.0; rows * d];
    mha.backward(
        &mut store,
        &x,
        &w_r,
        Some(&mut dx),
        &mut cache,
        batch,
        points,
        SEQ,
    )
    .unwrap();
    assert_grad_close(
        "mha dx",
        &dx,
        &numeric_grad(&x, EPS, |xp| loss(&store, xp)),
        RTOL,
        ATOL,
    );
    let grad_of = |p: Param| {
        let v0 = store.value(p).unwrap().to_vec();
        numeric_grad(&v0, EPS, |vp| {
            let mut t = store.clone();
            t.value_mut(p).unwrap().copy_from_slice(vp);
            loss(&t, &x)
        })
    };
    // in_proj_weight's row blocks are W_q, W_k, W_v: check each on its own.
    let num_w = grad_of(mha.in_proj_weight);
    let ana_w = store.grad(mha.in_proj_weight).unwrap();
    for (i, name) in ["W_q", "W_k", "W_v"].iter().enumerate() {
        let blk = i * d * d..(i + 1) * d * d;
        assert_grad_close(name, &ana_w[blk.clone()], &num_w[blk], RTOL, ATOL);
    }
    let num_b = grad_of(mha.in_proj_bias);
    let ana_b = store.grad(mha.in_proj_bias).unwrap();
    // K's bias adds the same amount to every score of a query row, which softmax cancels:
    // its true gradient is zero, so check it absolutely and the others relatively.
    for (i, name) in ["b_q", "b_k", "b_v"].iter().enumerate() {
        let blk = i * d..(i + 1) * d;
        if *name == "b_k" {
            assert!(
                ana_b[blk.clone()].iter().all(|g| g.abs() < 1e-5),
                "b_k grad {:?}",
                &ana_b[blk]
            );
        } else {
            assert_grad_close(name, &ana_b[blk.clone()], &num_b[blk], RTOL, ATOL);
        }
    }
    for (name, p) in [("W_o", mha.out_proj_weight), ("b_o", mha.out_proj_bias)] {
        assert_grad_close(name, store.grad(p).unwrap(), &grad_of(p), RTOL, ATOL);
    }
}

#[test]
fn max_pool_concat_broadcast_and_residual_gradients() {
    let (batch, points, c) = (2, 6, 3);
    let mut r = rng(70);
    // Distinct values at least 0.05 apart so ±eps cannot change the argmax.
    let mut x: Vec<f32> = (0..batch * points * c).map(|i| i as f32 * 0.05).collect();
    for i in (1..x.len()).rev() {
        let j = rand::Rng::random_range(&mut r, 0..=i);
        x.swap(i, j);
    }
    let w_r = rand_vec(&mut r, batch * c, -1.0, 1.0);
    let pool = |x: &[f32]| {
        let mut y = vec![0.0; batch * c];
        let mut am = Vec::new();
        max_pool_points_forward(&mut y, &mut am, x, batch, points, c, SEQ).unwrap();
        (y, am)
    };
    let (_, am) = pool(&x);
    let mut dx = vec![0.0; x.len()];
    max_pool_points_backward(&mut dx, &w_r, &am, batch, points, c).unwrap();
    let num = numeric_grad(&x, EPS, |xp| dot(&w_r, &pool(xp).0));
    assert_grad_close("max pool", &dx, &num, RTOL, ATOL);

    // broadcast ⊕ concat: latent [batch, 4] with seeds [batch, points, 2].
    let (cg, cl) = (4, 2);
    let g = rand_vec(&mut r, batch * cg, -1.0, 1.0);
    let l = rand_vec(&mut r, batch * points * cl, -1.0, 1.0);
    let w_r = rand_vec(&mut r, batch * points * (cg + cl), -1.0, 1.0);
    let bc = |g: &[f32], l: &[f32]| {
        let mut y = vec![0.0; batch * points * (cg + cl)];
        broadcast_concat_forward(&mut y, g, l, batch, points, cg, cl).unwrap();
        dot(&w_r, &y)
    };
    let (mut dg, mut dl) = (vec![0.0; g.len()], vec![0.0; l.len()]);
    broadcast_concat_backward(Some(&mut dg), Some(&mut dl), &w_r, batch, points, cg, cl).unwrap();
    assert_grad_close(
        "bc global",
        &dg,
        &numeric_grad(&g, EPS, |x| bc(x, &l)),
        RTOL,
        ATOL,
    );
    assert_grad_close(
        "bc local",
        &dl,
        &numeric_grad(&l, EPS, |x| bc(&g, x)),
        RTOL,
        ATOL,
    );

    // Plain broadcast.
    let w_b = rand_vec(&mut r, batch * points * cg, -1.0, 1.0);
    let br = |g: &[f32]| {
        let mut y = vec![0.0; batch * points * cg];
        broadcast_points_forward(&mut y, g, batch, points, cg).unwrap();
        dot(&w_b, &y)
    };
    let mut dg = vec![0.0; g.len()];
    broadcast_points_backward(&mut dg, &w_b, batch, points, cg).unwrap();
    assert_grad_close("broadcast", &dg, &numeric_grad(&g, EPS, br), RTOL, ATOL);

    // Concat of two per-point buffers, and the residual sum.
    let rows = batch * points;
    let a = rand_vec(&mut r, rows * 3, -1.0, 1.0);
    let b = rand_vec(&mut r, rows * 2, -1.0, 1.0);
    let w_c = rand_vec(&mut r, rows * 5, -1.0, 1.0);
    let cat = |a: &[f32], b: &[f32]| {
        let mut y = vec![0.0; rows * 5];
        concat_forward(&mut y, a, b, rows, 3, 2).unwrap();
        dot(&w_c, &y)
    };
    let (mut da, mut db) = (vec![0.0; a.len()], vec![0.0; b.len()]);
    concat_backward(Some(&mut da), Some(&mut db), &w_c, rows, 3, 2).unwrap();
    assert_grad_close(
        "concat a",
        &da,
        &numeric_grad(&a, EPS, |x| cat(x, &b)),
        RTOL,
        ATOL,
    );
    assert_grad_close(
        "concat b",
        &db,
        &numeric_grad(&b, EPS, |x| cat(&a, x)),
        RTOL,
        ATOL,
    );
    let a2 = rand_vec(&mut r, a.len(), -1.0, 1.0);
    let w_a = rand_vec(&mut r, a.len(), -1.0, 1.0);
    let add = |x: &[f32], y: &[f32]| {
        let mut o = vec![0.0; a.len()];
        add_forward(&mut o, x, y).unwrap();
        dot(&w_a, &o)
    };
    let mut d1 = vec![0.0; a.len()];
    add_backward(&mut d1, &w_a).unwrap();
    assert_grad_close(
        "add a",
        &d1,
        &numeric_grad(&a, EPS, |x| add(x, &a2)),
        RTOL,
        ATOL,
    );
    assert_grad_close(
        "add b",
        &d1,
        &numeric_grad(&a2, EPS, |x| add(&a, x)),
        RTOL,
        ATOL,
    );
}

#[test]
fn broadcast_concat_linear_gradients() {
    let (batch, points, cg, cl, c_out) = (2, 5, 6, 2, 4);
    let mut r = rng(80);
    let mut store = ParamStore::new(7);
    let layer = BroadcastConcatLinear::new(&mut store, "dec", cg, cl, c_out, true).unwrap();
    let g = rand_vec(&mut r, batch * cg, -1.0, 1.0);
    let l = rand_vec(&mut r, batch * points * cl, -1.0, 1.0);
    let w_r = rand_vec(&mut r, batch * points * c_out, -1.0, 1.0);
    let loss = |s: &ParamStore, g: &[f32], l: &[f32]| {
        let mut y = vec![0.0; batch * points * c_out];
        layer.forward(s, g, l, &mut y, batch, points, SEQ).unwrap();
        dot(&w_r, &y)
    };
    let (mut dg, mut dl) = (vec![0.0; g.len()], vec![0.0; l.len()]);
    layer
        .backward(
            &mut store,
            &g,
            &l,
            &w_r,
            Some(&mut dg),
            Some(&mut dl),
            batch,
            points,
            SEQ,
        )
        .unwrap();
    assert_grad_close(
        "bcl global",
        &dg,
        &numeric_grad(&g, EPS, |x| loss(&store, x, &l)),
        RTOL,
        ATOL,
    );
    assert_grad_close(
        "bcl local",
        &dl,
        &numeric_grad(&l, EPS, |x| loss(&store, &g, x)),
        RTOL,
        ATOL,
    );
    for p in [layer.weight, layer.bias.unwrap()] {
        let v0 = store.value(p).unwrap().to_vec();
        let num = numeric_grad(&v0, EPS, |vp| {
            let mut t = store.clone();
            t.value_mut(p).unwrap().copy_from_slice(vp);
            loss(&t, &g, &l)
        });
        assert_grad_close("bcl param", store.grad(p).unwrap(), &num, RTOL, ATOL);
    }
}

#[test]
fn fused_batch_norm_relu_backward_equals_relu_then_batch_norm_backward_bit_for_bit() {
    let (rows, c) = (300, 24);
    let mut r = rng(11);
    let x = rand_vec(&mut r, rows * c, -3.0, 3.0);
    let dy = rand_vec(&mut r, rows * c, -1.0, 1.0);
    for mode in [Mode::Train, Mode::Eval] {
        let mut store = ParamStore::new(5);
        let bn = BatchNorm1d::new(&mut store, "bn", c).unwrap();
        store
            .value_mut(bn.gamma)
            .unwrap()
            .copy_from_slice(&rand_vec(&mut r, c, 0.5, 1.5));
        store
            .value_mut(bn.beta)
            .unwrap()
            .copy_from_slice(&rand_vec(&mut r, c, -0.5, 0.5));
        let mut cache = BatchNormCache::default();
        let mut y = vec![0.0; rows * c];
        let relu = EpilogueActivation::Relu;
        bn.forward_act(
            &mut store,
            &x,
            &mut y,
            &mut cache,
            rows,
            mode,
            relu,
            Par::rayon(2),
        )
        .unwrap();
        assert!(y.contains(&0.0) && y.iter().any(|&v| v > 0.0));
        let mut separate = store.clone();
        let mut d_act = vec![0.0; rows * c];
        relu_backward(&mut d_act, &dy, &y, Par::Seq).unwrap();
        let mut want = vec![0.0; rows * c];
        bn.backward(
            &mut separate,
            &x,
            &d_act,
            Some(&mut want),
            &cache,
            rows,
            Par::rayon(2),
        )
        .unwrap();
        let mut got = vec![0.0; rows * c];
        bn.backward_relu(
            &mut store,
            &x,
            &y,
            &dy,
            Some(&mut got),
            &cache,
            rows,
            Par::rayon(2),
        )
        .unwrap();
        assert_eq!(bits(&got), bits(&want), "{mode:?} input gradient");
        assert_eq!(bits(store.grads()), bits(separate.grads()), "{mode:?} γ, β");
    }
}
