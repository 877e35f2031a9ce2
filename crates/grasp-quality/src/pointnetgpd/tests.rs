//! Tests of the whole classifier: gradients against finite differences, learning a separable
//! task, checkpoints, scores and errors.

use super::*;
use nalgebra::Point3;
use nn::Mode;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn tiny(points: usize, n_classes: usize, dropout: f32) -> PointNetGpdConfig {
    PointNetGpdConfig {
        points,
        n_classes,
        point_widths: vec![6, 8, 10],
        head_widths: vec![7, 5],
        dropout,
        learning_rate: 1e-2,
    }
}

/// Coordinates in ±`half` metres.
fn random_clouds(batch: usize, points: usize, seed: u64, half: f32) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..batch * points * 3)
        .map(|_| rng.random_range(-half..half))
        .collect()
}

/// Mean cross-entropy in training mode with the dropout stream restarted, so every
/// evaluation sees the same masks.
fn objective(net: &mut PointNetGpd, x: &[f32], labels: &[u8]) -> f64 {
    net.reseed_dropout(77);
    let k = net.config().n_classes;
    let logits = net.forward(Mode::Train, x, labels.len()).unwrap().to_vec();
    softmax_cross_entropy(&logits, labels, k, None).unwrap()
}

#[test]
fn classifier_gradient_matches_finite_differences() {
    for (n_classes, dropout) in [(2, 0.0), (3, 0.3)] {
        let (batch, points) = (4, 9);
        let mut net = PointNetGpd::new(tiny(points, n_classes, dropout), 3).unwrap();
        // Coordinates of ±0.5 m rather than a hand's few centimetres: the check is of the algebra,
        // and at centimetre scale f32 rounding in the first batch norm's centring is as large as
        // the difference quotients of its (exactly zero) bias gradient.
        let x = random_clouds(batch, points, 4, 0.5);
        let labels: Vec<u8> = (0..batch).map(|i| (i % n_classes) as u8).collect();
        net.reseed_dropout(77);
        let logits = net.forward(Mode::Train, &x, batch).unwrap().to_vec();
        let mut d = vec![0.0; logits.len()];
        softmax_cross_entropy(&logits, &labels, n_classes, Some(&mut d)).unwrap();
        net.store_mut().zero_grad();
        net.backward(&d).unwrap();
        let analytic = net.store().grads().to_vec();
        let entries = net.store().param_entries().to_vec();
        let mut worst = 0.0f64;
        for e in &entries {
            for k in 0..3 {
                let i = e.offset + (k * 7919 + 13) % e.len;
                let a = analytic[i] as f64;
                let orig = net.store().values()[i];
                // ReLU and max-pool are piecewise linear and the forward pass is f32: an entry
                // passes if one of three steps agrees; a wrong backward disagrees at all.
                let mut best = f64::INFINITY;
                let mut numerics = Vec::new();
                for eps in [1e-2f32, 3e-3, 1e-3] {
                    net.store_mut().values_mut()[i] = orig + eps;
                    let up = objective(&mut net, &x, &labels);
                    net.store_mut().values_mut()[i] = orig - eps;
                    let down = objective(&mut net, &x, &labels);
                    net.store_mut().values_mut()[i] = orig;
                    let numeric = (up - down) / (2.0 * eps as f64);
                    numerics.push(numeric);
                    best = best.min((numeric - a).abs() / (1e-3 + numeric.abs().max(a.abs())));
                }
                worst = worst.max(best);
                assert!(
                    best < 0.03,
                    "{n_classes} classes: {}[{}]: analytic {a}, numeric {numerics:?}",
                    e.name,
                    i - e.offset
                );
            }
        }
        assert!(analytic.iter().filter(|g| g.abs() > 1e-3).count() > analytic.len() / 4);
        eprintln!("{n_classes} classes, dropout {dropout}: worst relative error {worst:.2e}");
    }
}

/// Points filling a box of half-extents `half` centred at `centre` in the closing region.
fn box_points(
    rng: &mut ChaCha8Rng,
    count: usize,
    centre: [f32; 3],
    half: [f32; 3],
) -> Vec<Point3<f32>> {
    (0..count)
        .map(|_| {
            Point3::new(
                centre[0] + rng.random_range(-half[0]..half[0]),
                centre[1] + rng.random_range(-half[1]..half[1]),
                centre[2] + rng.random_range(-half[2]..half[2]),
            )
        })
        .collect()
}

/// Class 1: a thin plate (3 mm thick along the closing axis) between the fingers; class 0: a
/// block 30 mm thick. Both at a random depth and offset, with 40 to 300 points.
fn plate_or_block(count: usize, seed: u64) -> Vec<GraspSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|i| {
            let class = (i % 2) as u8;
            let thickness = if class == 1 { 0.0015 } else { 0.015 };
            let centre = [
                rng.random_range(0.03f32..0.09),
                rng.random_range(-0.01f32..0.01),
                rng.random_range(-0.005f32..0.005),
            ];
            let n = rng.random_range(40..300);
            GraspSample {
                points_in_hand_frame: box_points(&mut rng, n, centre, [0.03, thickness, 0.01]),
                class,
            }
        })
        .collect()
}

#[test]
fn learns_plate_versus_block_to_over_90_percent_validation_accuracy() {
    let samples = plate_or_block(240, 11);
    let config = TrainConfig {
        model: PointNetGpdConfig {
            points: 64,
            n_classes: 2,
            point_widths: vec![16, 32, 64],
            head_widths: vec![32, 16],
            dropout: 0.0,
            learning_rate: 0.005,
        },
        // Batch norm's running variance starts at 1 and forgets it by 0.9 a step, while
        // metre-scale coordinates give first-layer variances near 1e-5: evaluation mode is
        // only right after ~100 steps. 15 epochs of 12 batches.
        epochs: 15,
        batch_size: 16,
        val_fraction: 0.25,
        seed: 5,
        ..TrainConfig::paper(PointNetGpdConfig::paper(64, 2))
    };
    let mut batches = 0;
    let mut epochs_seen = 0;
    let (mut net, report) = train_pointnetgpd(&samples, &config, &mut |p| match p {
        TrainProgress::Batch { .. } => batches += 1,
        TrainProgress::Epoch(_) => epochs_seen += 1,
    })
    .unwrap();
    for e in &report.epochs {
        eprintln!("{e:?}");
    }
    assert_eq!((report.train_samples, report.val_samples), (180, 60));
    assert_eq!(epochs_seen, 15);
    // 180 training samples: 11 batches of 16 and one of 4.
    assert_eq!(batches, 15 * 12);
    let last = report.epochs.last().unwrap();
    let val = last.val_accuracy.unwrap();
    assert!(val > 0.9, "validation accuracy {val}");
    assert!(last.train_loss < report.epochs[0].train_loss);
    // Fresh grasps: the score ranks plates above blocks.
    let fresh = plate_or_block(40, 99);
    let (mut right, mut total) = (0, 0);
    for s in &fresh {
        let score = net.score(&s.points_in_hand_frame, 1).unwrap();
        assert!((0.0..=1.0).contains(&score));
        right += usize::from((score > 0.5) == (s.class == 1));
        total += 1;
    }
    assert!(
        right * 10 > total * 9,
        "{right}/{total} fresh grasps scored right"
    );
}

#[test]
fn training_is_deterministic_for_a_seed_and_checks_its_input() {
    let samples = plate_or_block(20, 3);
    let mut config = TrainConfig::paper(tiny(16, 2, 0.2));
    config.epochs = 2;
    config.batch_size = 4;
    let run = |c: &TrainConfig| train_pointnetgpd(&samples, c, &mut |_| {}).unwrap();
    let (mut a, ra) = run(&config);
    let (mut b, rb) = run(&config);
    assert_eq!(ra, rb);
    assert_eq!(a.store().values(), b.store().values());
    let x = random_clouds(3, 16, 1, 0.04);
    assert_eq!(a.predict(&x, 3).unwrap(), b.predict(&x, 3).unwrap());
    config.seed = 1;
    let (c, _) = run(&config);
    assert_ne!(a.store().values(), c.store().values());

    let mut bad = samples.clone();
    bad[7].class = 2;
    let e = train_pointnetgpd(&bad, &config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 7") && e.contains("class 2"), "{e}");
    let mut bad = samples.clone();
    bad[4].points_in_hand_frame.clear();
    let e = train_pointnetgpd(&bad, &config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 4") && e.contains("no points"), "{e}");
    bad[4]
        .points_in_hand_frame
        .push(Point3::new(0.0, f32::NAN, 0.0));
    let e = train_pointnetgpd(&bad, &config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 4") && e.contains("not finite"), "{e}");
    let e = train_pointnetgpd(
        &samples[..2],
        &TrainConfig {
            val_fraction: 0.5,
            ..config.clone()
        },
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("need at least 2"), "{e}");
    let e = train_pointnetgpd(
        &samples,
        &TrainConfig {
            batch_size: 1,
            ..config
        },
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("batch_size"), "{e}");
}

#[test]
fn an_interrupted_run_resumes_to_the_same_network() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("train.safetensors");
    let samples = plate_or_block(24, 6);
    let mut config = TrainConfig::paper(tiny(12, 2, 0.2));
    config.batch_size = 5;
    config.epochs = 3;
    config.lr_step_epochs = 2;
    let (mut straight, full) = train_pointnetgpd(&samples, &config, &mut |_| {}).unwrap();
    // Killed after two epochs (the checkpoint is written after each), then run again.
    let mut first = config.clone();
    first.epochs = 2;
    first.checkpoint = Some(path.clone());
    train_pointnetgpd(&samples, &first, &mut |_| {}).unwrap();
    let mut epochs_run = Vec::new();
    let resumed_config = TrainConfig {
        epochs: 3,
        ..first.clone()
    };
    let (mut resumed, report) = train_pointnetgpd(&samples, &resumed_config, &mut |p| {
        if let TrainProgress::Epoch(e) = p {
            epochs_run.push(e.epoch)
        }
    })
    .unwrap();
    assert_eq!(epochs_run, [2]);
    assert_eq!(report, full);
    assert_eq!(resumed.store().values(), straight.store().values());
    assert_eq!(resumed.store().buffers(), straight.store().buffers());
    assert_eq!(resumed.adam().exp_avg(), straight.adam().exp_avg());
    let x = random_clouds(2, 12, 9, 0.04);
    assert_eq!(
        resumed.predict(&x, 2).unwrap(),
        straight.predict(&x, 2).unwrap()
    );
    // Other settings or other samples: refused, naming the file.
    let other = TrainConfig {
        seed: 9,
        ..resumed_config.clone()
    };
    let e = train_pointnetgpd(&samples, &other, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("train.safetensors") && e.contains("seed = ") && e.contains("has 9"),
        "{e}"
    );
    let e = train_pointnetgpd(&samples[1..], &resumed_config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("train.safetensors") && e.contains("was written with samples"),
        "{e}"
    );
    // The training checkpoint restores Adam exactly; a weights-only one has no Adam to restore.
    let (loaded, _) = PointNetGpd::load_training(&path).unwrap();
    assert_eq!(loaded.adam().step_count(), resumed.adam().step_count());
    let weights = dir.path().join("weights.safetensors");
    resumed.save(&weights).unwrap();
    let e = PointNetGpd::load_training(&weights)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("weights.safetensors") && e.contains("optimiser"),
        "{e}"
    );
    assert!(PointNetGpd::load(&path).is_ok());
}

#[test]
fn checkpoint_round_trip_gives_identical_logits_and_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gpd.safetensors");
    let samples = plate_or_block(12, 8);
    let mut config = TrainConfig::paper(tiny(20, 3, 0.1));
    config.epochs = 1;
    config.batch_size = 4;
    config.val_fraction = 0.0;
    let samples: Vec<GraspSample> = samples
        .into_iter()
        .enumerate()
        .map(|(i, mut s)| {
            s.class = (i % 3) as u8;
            s
        })
        .collect();
    let (mut net, _) = train_pointnetgpd(&samples, &config, &mut |_| {}).unwrap();
    net.save(&path).unwrap();
    let mut back = PointNetGpd::load(&path).unwrap();
    assert_eq!(back.config(), net.config());
    let x = random_clouds(5, 20, 2, 0.04);
    let want = net.forward(Mode::Eval, &x, 5).unwrap().to_vec();
    assert_eq!(back.forward(Mode::Eval, &x, 5).unwrap(), want.as_slice());
    assert_eq!(back.store().buffers(), net.store().buffers());
    // Same network, same bytes.
    let again = dir.path().join("again.safetensors");
    back.save(&again).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
    // No temporary files are left beside it.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

/// A safetensors file with its JSON header rewritten by `f` (which must change it).
fn edit_header(bytes: &[u8], f: impl Fn(&str) -> String) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    let mut edited = f(header).into_bytes();
    assert_ne!(edited, header.as_bytes(), "the edit must change the header");
    edited.resize(edited.len().next_multiple_of(8), b' ');
    let mut out = (edited.len() as u64).to_le_bytes().to_vec();
    out.extend(edited);
    out.extend(&bytes[8 + n..]);
    out
}

#[test]
fn truncated_foreign_and_mismatched_checkpoints_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gpd.safetensors");
    let net = PointNetGpd::new(tiny(8, 2, 0.0), 1).unwrap();
    net.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let expect_err = |name: &str, data: &[u8], needle: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        let e = PointNetGpd::load(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(needle), "{e}");
    };
    expect_err(
        "truncated.safetensors",
        &bytes[..bytes.len() - 10],
        "safetensors",
    );
    expect_err("header-cut.safetensors", &bytes[..20], "header");
    expect_err("empty.safetensors", &[], "header");
    let e = PointNetGpd::load(&dir.path().join("missing.safetensors"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.safetensors"), "{e}");

    // A header of another format version, and one without the key (another tool's file).
    let other = edit_header(&bytes, |h| {
        h.replacen(CHECKPOINT_FORMAT, "transsc-pointnetgpd-0", 1)
    });
    expect_err("old.safetensors", &other, "transsc-pointnetgpd-0");
    let foreign = edit_header(&bytes, |h| h.replacen(FORMAT_KEY, "other.format", 1));
    expect_err(
        "foreign.safetensors",
        &foreign,
        "not a PointNetGPD checkpoint",
    );

    // A configuration that does not build the stored tensors: 3 classes over a 2-class file.
    let three = edit_header(&bytes, |h| {
        h.replacen("\\\"n_classes\\\":2", "\\\"n_classes\\\":3", 1)
    });
    expect_err("three.safetensors", &three, "fc3.weight");
    // A configuration that is not one.
    let junk = edit_header(&bytes, |h| {
        h.replacen("\\\"points\\\":8", "\\\"points\\\":\\\"x\\\"", 1)
    });
    expect_err("junk.safetensors", &junk, CONFIG_KEY);
}

#[test]
fn predictions_are_probabilities_and_bad_calls_are_errors() {
    let mut net = PointNetGpd::new(tiny(10, 3, 0.0), 2).unwrap();
    let e = net.backward(&[0.0; 3]).unwrap_err();
    assert!(matches!(e, PointNetGpdError::NoForward), "{e}");
    let x = random_clouds(4, 10, 3, 0.04);
    let p = net.predict(&x, 4).unwrap();
    assert_eq!(p.len(), 12);
    for row in p.chunks_exact(3) {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
    // score = Σ P(k)·k/2 of the same resampled points.
    let pts: Vec<Point3<f32>> = x[..30]
        .chunks_exact(3)
        .map(|c| Point3::new(c[0], c[1], c[2]))
        .collect();
    let s = net.score(&pts, 0).unwrap();
    let resampled: Vec<f32> = resample_to(&pts, 10, 0)
        .unwrap()
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let q = net.predict(&resampled, 1).unwrap();
    assert!((s - (q[1] * 0.5 + q[2])).abs() < 1e-6, "{s} vs {q:?}");
    // Batched scoring (two passes for 20 grasps) agrees with one grasp at a time.
    let clouds: Vec<Vec<Point3<f32>>> = (0..20)
        .map(|i| {
            random_clouds(1, 3 + i, i as u64, 0.04)
                .chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2]))
                .collect()
        })
        .collect();
    let refs: Vec<&[Point3<f32>]> = clouds.iter().map(Vec::as_slice).collect();
    let batched = net.score_batch(&refs, 40).unwrap();
    assert_eq!(batched.len(), 20);
    for (i, c) in clouds.iter().enumerate() {
        let one = net.score(c, 40 + i as u64).unwrap();
        assert!(
            (one - batched[i]).abs() < 1e-5,
            "grasp {i}: {one} vs {}",
            batched[i]
        );
    }
    let mut with_empty = refs.clone();
    with_empty[18] = &[];
    let e = net.score_batch(&with_empty, 0).unwrap_err().to_string();
    assert!(e.contains("grasp 18"), "{e}");
    let e = net.score(&[], 0).unwrap_err().to_string();
    assert!(e.contains("grasp 0") && e.contains("no points"), "{e}");
    let e = net
        .forward(Mode::Eval, &x[..29], 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected 30"), "{e}");
    let mut nan = x.clone();
    nan[35] = f32::NAN;
    let e = net.forward(Mode::Eval, &nan, 4).unwrap_err().to_string();
    assert!(e.contains("grasp 1") && e.contains("point 1"), "{e}");
    assert!(matches!(
        net.forward(Mode::Train, &x[..30], 1),
        Err(PointNetGpdError::InvalidInput { .. })
    ));
    assert!(matches!(
        net.train_step(&x, &[0, 1, 3, 0]),
        Err(PointNetGpdError::InvalidInput { .. })
    ));
    for bad in [
        PointNetGpdConfig {
            n_classes: 1,
            ..tiny(10, 2, 0.0)
        },
        PointNetGpdConfig {
            points: 0,
            ..tiny(10, 2, 0.0)
        },
        PointNetGpdConfig {
            point_widths: vec![],
            ..tiny(10, 2, 0.0)
        },
        PointNetGpdConfig {
            dropout: 1.0,
            ..tiny(10, 2, 0.0)
        },
    ] {
        let e = PointNetGpd::new(bad, 0);
        assert!(
            matches!(e, Err(PointNetGpdError::InvalidConfig { .. })),
            "{:?}",
            e.err()
        );
    }
    // The paper's network registers PointNetGPD's tensors.
    let paper = PointNetGpd::new(PointNetGpdConfig::paper(1000, 2), 0).unwrap();
    let names: Vec<&str> = paper
        .store()
        .param_entries()
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "feat.conv1.weight",
            "feat.conv1.bias",
            "feat.bn1.weight",
            "feat.bn1.bias",
            "feat.conv2.weight",
            "feat.conv2.bias",
            "feat.bn2.weight",
            "feat.bn2.bias",
            "feat.conv3.weight",
            "feat.conv3.bias",
            "feat.bn3.weight",
            "feat.bn3.bias",
            "fc1.weight",
            "fc1.bias",
            "bn1.weight",
            "bn1.bias",
            "fc2.weight",
            "fc2.bias",
            "bn2.weight",
            "bn2.bias",
            "fc3.weight",
            "fc3.bias",
        ]
    );
    // 3·64+64 + 64·128+128 + 128·1024+1024 + BN 2·(64+128+1024) + 1024·512+512 + 512·256+256
    // + BN 2·(512+256) + 256·2+2.
    assert_eq!(paper.store().num_params(), 801_282);
}
