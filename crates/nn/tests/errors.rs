//! Wrong shapes and settings are typed errors naming the buffer or setting, never panics.

use nn::*;

fn shape_err<T: std::fmt::Debug>(r: Result<T>, buffer: &str) {
    match r {
        Err(NnError::Shape { buffer: b, .. }) if b == buffer => {}
        other => panic!("expected a shape error on `{buffer}`, got {other:?}"),
    }
}

fn invalid<T: std::fmt::Debug>(r: Result<T>, name: &str) {
    match r {
        Err(NnError::InvalidParameter { name: n, .. }) if n == name => {}
        other => panic!("expected an invalid `{name}`, got {other:?}"),
    }
}

#[test]
fn layer_functions_name_the_mismatched_buffer() {
    let s = Par::Seq;
    let mut out = vec![0.0; 12];
    shape_err(
        linear_forward(&mut out, &[0.0; 5], &[0.0; 8], None, 3, 2, 4, s),
        "inp",
    );
    shape_err(
        linear_forward(&mut out, &[0.0; 6], &[0.0; 7], None, 3, 2, 4, s),
        "weight",
    );
    shape_err(
        linear_forward(&mut out, &[0.0; 6], &[0.0; 8], Some(&[0.0; 3]), 3, 2, 4, s),
        "bias",
    );
    shape_err(
        linear_forward(&mut out[..11], &[0.0; 6], &[0.0; 8], None, 3, 2, 4, s),
        "out",
    );
    invalid(linear_forward(&mut out, &[], &[], None, 3, 0, 4, s), "c_in");
    let mut dw = vec![0.0; 8];
    shape_err(
        linear_backward(
            Some(&mut [0.0; 5]),
            &mut dw,
            None,
            &[0.0; 12],
            &[0.0; 6],
            &[0.0; 8],
            3,
            2,
            4,
            s,
        ),
        "dinp",
    );
    shape_err(
        linear_backward(
            None,
            &mut dw[..7],
            None,
            &[0.0; 12],
            &[0.0; 6],
            &[0.0; 8],
            3,
            2,
            4,
            s,
        ),
        "dweight",
    );

    let mut cache = LayerNormCache::default();
    shape_err(
        layer_norm_forward(
            &mut out, &mut cache, &[0.0; 12], &[1.0; 3], &[0.0; 4], 3, 4, 1e-5, s,
        ),
        "gamma",
    );
    invalid(
        layer_norm_forward(
            &mut out, &mut cache, &[0.0; 12], &[1.0; 4], &[0.0; 4], 3, 4, 0.0, s,
        ),
        "eps",
    );
    layer_norm_forward(
        &mut out, &mut cache, &[0.0; 12], &[1.0; 4], &[0.0; 4], 3, 4, 1e-5, s,
    )
    .unwrap();
    let (mut dg, mut db) = (vec![0.0; 4], vec![0.0; 4]);
    shape_err(
        layer_norm_backward(
            None, &mut dg, &mut db, &[0.0; 12], &[0.0; 12], &[1.0; 4], &cache, 2, 6, s,
        ),
        "gamma",
    );

    let (mut rm, mut rv) = (vec![0.0; 4], vec![1.0; 3]);
    let mut bc = BatchNormCache::default();
    let cfg = BatchNormConfig::default();
    let t = BatchNormTensors {
        gamma: &[1.0; 4],
        beta: &[0.0; 4],
        running_mean: &mut rm,
        running_var: &mut rv,
    };
    shape_err(
        batch_norm_forward(&mut out, &mut bc, t, &[0.0; 12], 3, 4, cfg, Mode::Train, s),
        "running_var",
    );
    let mut rv = vec![1.0; 4];
    let t = BatchNormTensors {
        gamma: &[1.0; 4],
        beta: &[0.0; 4],
        running_mean: &mut rm,
        running_var: &mut rv,
    };
    invalid(
        batch_norm_forward(
            &mut out[..4],
            &mut bc,
            t,
            &[0.0; 4],
            1,
            4,
            cfg,
            Mode::Train,
            s,
        ),
        "rows",
    );
    invalid(
        batch_norm_backward(
            None,
            &mut dg,
            &mut db,
            &[0.0; 12],
            &[0.0; 12],
            &[1.0; 4],
            &BatchNormCache {
                mean: vec![0.0; 4],
                rstd: vec![1.0; 4],
                mode: None,
            },
            3,
            4,
            s,
        ),
        "cache",
    );

    shape_err(relu_forward(&mut out, &[0.0; 11], s), "out");
    shape_err(
        tanh_backward(&mut [0.0; 12], &[0.0; 12], &[0.0; 10], s),
        "dout",
    );
    invalid(
        dropout_forward(
            &mut out,
            &mut Vec::new(),
            &[0.0; 12],
            -0.1,
            Mode::Train,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0),
        ),
        "p",
    );
    shape_err(concat_forward(&mut out, &[0.0; 6], &[0.0; 5], 3, 2, 2), "b");
    shape_err(add_forward(&mut out, &[0.0; 12], &[0.0; 13]), "b");
    shape_err(broadcast_points_forward(&mut out, &[0.0; 3], 2, 3, 2), "v");
    shape_err(
        broadcast_concat_forward(&mut out[..10], &[0.0; 2], &[0.0; 6], 2, 3, 1, 1),
        "out",
    );

    let mut am = Vec::new();
    shape_err(
        max_pool_points_forward(&mut [0.0; 4], &mut am, &[0.0; 11], 2, 3, 2, s),
        "inp",
    );
    invalid(
        max_pool_points_forward(&mut [0.0; 4], &mut am, &[], 2, 0, 2, s),
        "points",
    );
    invalid(
        max_pool_points_backward(&mut out, &[0.0; 4], &[0, 1, 7, 0], 2, 3, 2),
        "argmax",
    );
    assert!(
        out.iter().all(|&v| v == 0.0),
        "a rejected backward must not write"
    );

    let shape = AttentionShape {
        batch_heads: 2,
        points: 3,
        d_head: 2,
        query_chunk: 2,
    };
    let mut st = AttentionStats::default();
    shape_err(
        attention_forward(
            &mut out, &mut st, &[0.0; 12], &[0.0; 11], &[0.0; 12], shape, s,
        ),
        "k",
    );
    invalid(
        attention_forward(
            &mut out,
            &mut st,
            &[0.0; 12],
            &[0.0; 12],
            &[0.0; 12],
            AttentionShape {
                query_chunk: 0,
                ..shape
            },
            s,
        ),
        "query_chunk",
    );
    let (mut a, mut b, mut c) = (vec![0.0; 12], vec![0.0; 12], vec![0.0; 12]);
    shape_err(
        attention_backward(
            &mut a,
            &mut b,
            &mut c,
            &[0.0; 12],
            &[0.0; 12],
            &[0.0; 12],
            &[0.0; 12],
            &[0.0; 12],
            &AttentionStats::default(),
            shape,
            s,
        ),
        "stats.row_max",
    );
    let mut d = vec![0.0f32; 10];
    shape_err(
        gemm::gemm(
            &mut d,
            &[0.0; 6],
            gemm::Op::N,
            &[0.0; 6],
            gemm::Op::T,
            (2, 5, 3),
            1.0,
            false,
            s,
        ),
        "b",
    );
}

#[test]
fn layer_structs_reject_bad_configuration_and_stale_caches() {
    let mut store = ParamStore::new(0);
    invalid(MultiHeadAttention::new(&mut store, "a", 10, 3), "heads");
    invalid(Linear::new(&mut store, "l", 0, 3, true), "c_in");
    invalid(BatchNorm1d::new(&mut store, "bn", 0), "channels");
    let mha = MultiHeadAttention::new(&mut store, "attn", 8, 2).unwrap();
    let x = vec![0.1f32; 2 * 3 * 8];
    let mut y = vec![0.0; x.len()];
    let mut cache = MhaCache::default();
    invalid(
        mha.backward(&mut store, &x, &y.clone(), None, &mut cache, 2, 3, Par::Seq),
        "cache",
    );
    mha.forward(&store, &x, &mut y, &mut cache, 2, 3, Par::Seq)
        .unwrap();
    invalid(
        mha.backward(
            &mut store,
            &x[..24],
            &y[..24],
            None,
            &mut cache,
            1,
            3,
            Par::Seq,
        ),
        "cache",
    );
    shape_err(
        mha.forward(&store, &x[..5], &mut y, &mut cache, 2, 3, Par::Seq),
        "inp",
    );

    let other = ParamStore::new(0);
    let lin = Linear::new(&mut store, "fc", 4, 4, true).unwrap();
    assert!(matches!(
        lin.forward(&other, &[0.0; 4], &mut [0.0; 4], 1, Par::Seq),
        Err(NnError::ForeignHandle { .. })
    ));
}
