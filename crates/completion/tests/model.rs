//! Output shape and range, determinism, evaluation mode and typed shape errors of `TransSc`.

mod common;

use completion::{CompletionError, EncoderKind, Loss, SeedKind, TransSc};
use nn::{Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn input(batch: usize, points: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..batch * points * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect()
}

#[test]
fn every_variant_gives_the_right_shape_inside_the_unit_cube() {
    for encoder in [EncoderKind::PointNet, EncoderKind::Tmlp] {
        for seed in [
            SeedKind::Flat,
            SeedKind::Spatial,
            SeedKind::Gauss,
            SeedKind::Zero,
        ] {
            let mut m = TransSc::new(common::tiny(encoder, seed, 40), 1, Par::Seq).unwrap();
            let x = input(3, 17, 2);
            for mode in [Mode::Train, Mode::Eval] {
                let mut rng = ChaCha8Rng::seed_from_u64(3);
                let out = m.forward(&x, 3, 17, mode, &mut rng).unwrap();
                assert_eq!(out.len(), 3 * 40 * 3);
                assert!(
                    out.iter()
                        .all(|v| v.is_finite() && (-1.0..=1.0).contains(v))
                );
                // Points of different clouds differ (the latent carries the input).
                assert_ne!(out[..120], out[120..240]);
            }
        }
    }
}

#[test]
fn zero_seeds_collapse_each_surface_to_one_point() {
    let mut m = TransSc::new(
        common::tiny(EncoderKind::PointNet, SeedKind::Zero, 8),
        1,
        Par::Seq,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let out = m
        .forward(&input(2, 9, 4), 2, 9, Mode::Eval, &mut rng)
        .unwrap();
    // Two surfaces of four points each: within a surface all points coincide, across not.
    for cloud in out.chunks_exact(8 * 3) {
        for surface in cloud.chunks_exact(4 * 3) {
            assert!(surface.chunks_exact(3).all(|p| p == &surface[..3]));
        }
        assert_ne!(cloud[..3], cloud[12..15]);
    }
}

#[test]
fn same_seeds_give_the_same_bytes_and_other_seeds_do_not() {
    let cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Spatial, 32);
    let x = input(2, 20, 5);
    let run = |model_seed: u64, rng_seed: u64| {
        let mut m = TransSc::new(cfg.clone(), model_seed, Par::rayon(2)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
        m.forward(&x, 2, 20, Mode::Train, &mut rng)
            .unwrap()
            .to_vec()
    };
    assert_eq!(run(1, 2), run(1, 2));
    assert_ne!(run(1, 2), run(1, 3));
    assert_ne!(run(1, 2), run(4, 2));
}

#[test]
fn eval_mode_is_independent_of_the_batch_and_of_dropout() {
    // In evaluation BN uses running statistics and dropout is off, so a cloud's completion
    // does not depend on which other clouds share its batch (seeds held equal).
    let cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Zero, 16);
    let mut m = TransSc::new(cfg, 8, Par::Seq).unwrap();
    let x = input(2, 10, 6);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let both = m.forward(&x, 2, 10, Mode::Eval, &mut rng).unwrap().to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let first = m
        .forward(&x[..30], 1, 10, Mode::Eval, &mut rng)
        .unwrap()
        .to_vec();
    assert_eq!(first.len(), 48);
    for (a, b) in both[..48].iter().zip(&first) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn bad_shapes_and_configs_are_typed_errors() {
    let cfg = common::tiny(EncoderKind::PointNet, SeedKind::Flat, 32);
    let mut m = TransSc::new(cfg.clone(), 1, Par::Seq).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(
        m.backward(&[0.0; 6 * 32]),
        Err(CompletionError::NoForward { .. })
    ));
    let err = m
        .forward(&[0.0; 10], 1, 4, Mode::Train, &mut rng)
        .unwrap_err();
    assert!(matches!(
        err,
        CompletionError::Shape {
            what: "input",
            expected: 12,
            got: 10,
            ..
        }
    ));
    let mut nan = input(1, 4, 0);
    nan[5] = f32::NAN;
    assert!(matches!(
        m.forward(&nan, 1, 4, Mode::Train, &mut rng),
        Err(CompletionError::InvalidConfig { field: "input", .. })
    ));
    m.forward(&input(2, 4, 0), 2, 4, Mode::Train, &mut rng)
        .unwrap();
    assert!(matches!(
        m.backward(&[0.0; 5]),
        Err(CompletionError::Shape {
            what: "d_output",
            ..
        })
    ));

    let mut uneven = cfg.clone();
    uneven.decoder.output_points = 33;
    assert!(matches!(
        TransSc::new(uneven, 1, Par::Seq),
        Err(CompletionError::InvalidConfig {
            field: "output_points",
            ..
        })
    ));
    let mut heads = common::tiny(EncoderKind::Tmlp, SeedKind::Flat, 32);
    heads.encoder_widths.heads = 3;
    assert!(matches!(
        TransSc::new(heads, 1, Par::Seq),
        Err(CompletionError::InvalidConfig { field: "heads", .. })
    ));

    // EMD needs equal sizes; the loss says so instead of panicking.
    let pred = input(1, 4, 1);
    let target = input(1, 5, 2);
    let emd = Loss::Emd(metrics::AuctionEmd::default());
    assert!(matches!(
        emd.evaluate(&pred, &target, 1, 4, 5),
        Err(CompletionError::Metrics(_))
    ));
    assert!(Loss::ChamferL2.evaluate(&pred, &target, 1, 4, 5).is_ok());
    assert!(matches!(
        Loss::ChamferL2.evaluate(&pred, &target, 1, 4, 4),
        Err(CompletionError::Shape { what: "target", .. })
    ));
}

#[test]
fn paper_size_model_has_the_papers_layers_and_parameter_count() {
    let cfg = completion::ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat);
    let m = TransSc::new(cfg, 0, Par::Seq).unwrap();
    let lin = |i: usize, o: usize| i * o + o;
    let norm = |c: usize| 2 * c;
    let encoder = lin(3, 64)
        + norm(64)
        + lin(64, 128)
        + norm(128)
        + lin(128, 3 * 128) // attention input projections Q, K, V
        + lin(128, 128) // attention output projection
        + norm(128)
        + lin(128, 256)
        + lin(256, 128)
        + norm(128)
        + lin(128, 1024)
        + norm(1024);
    let surface = lin(1024 + 2, 1026)
        + norm(1026)
        + lin(1026, 513)
        + norm(513)
        + lin(513, 256)
        + norm(256)
        + lin(256, 3);
    assert_eq!(m.store.num_params(), encoder + 16 * surface);
    let shape = |name: &str| {
        m.store
            .param_entries()
            .iter()
            .find(|e| e.name == name)
            .map(|e| e.shape.clone())
    };
    assert_eq!(
        shape("encoder.mhsa.self_attn.in_proj_weight"),
        Some(vec![384, 128])
    );
    assert_eq!(shape("encoder.conv3.weight"), Some(vec![1024, 128]));
    assert_eq!(shape("decoder.0.conv1.weight"), Some(vec![1026, 1026]));
    assert_eq!(shape("decoder.15.conv4.weight"), Some(vec![3, 256]));
    assert_eq!(shape("decoder.16.conv1.weight"), None);
    // Spatial seeds add one input channel to each surface's first layer.
    let spatial = TransSc::new(
        completion::ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Spatial),
        0,
        Par::Seq,
    )
    .unwrap();
    assert_eq!(spatial.store.num_params(), m.store.num_params() + 16 * 1026);
}
