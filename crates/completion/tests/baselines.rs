//! Every architecture through the one `CompletionNet` handle: a few dozen Adam steps on a tiny
//! problem lower its loss, checkpoints round-trip, MSN reports its named loss terms and its
//! output is the right cloud; and the Oracle resamplers.

mod common;

use completion::{
    Architecture, CompletionNet, EncoderKind, Loss, NetConfig, oracle_from_mesh, oracle_from_points,
};
use metrics::AuctionEmd;
use nalgebra::Point3;
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 2;
const POINTS: usize = 32;
const OUT: usize = 32;

/// Partial inputs (random half-sphere points) and complete targets (a sphere of radius 0.6).
fn problem() -> (Vec<f32>, Vec<f32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut sphere = |upper: bool| -> Vec<f32> {
        (0..BATCH * POINTS)
            .flat_map(|_| {
                let z: f32 = rng.random_range(if upper { 0.0 } else { -1.0 }..1.0);
                let a: f32 = rng.random_range(0.0..std::f32::consts::TAU);
                let r = (1.0 - z * z).sqrt();
                [0.6 * r * a.cos(), 0.6 * r * a.sin(), 0.6 * z]
            })
            .collect()
    };
    (sphere(true), sphere(false))
}

fn emd() -> Loss {
    Loss::Emd(AuctionEmd::new(1e-3).unwrap())
}

fn train(cfg: NetConfig, loss: Loss, steps: usize) -> Vec<completion::StepLosses> {
    let (input, target) = problem();
    let mut net = CompletionNet::new(cfg, 3, Par::Seq).unwrap();
    let config = AdamConfig {
        lr: 3e-3,
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(config, net.store().num_params()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    (0..steps)
        .map(|_| {
            net.train_step(
                &mut adam, &loss, &input, &target, BATCH, POINTS, OUT, &mut rng,
            )
            .unwrap()
        })
        .collect()
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn every_architecture_lowers_its_loss() {
    let mut cases: Vec<(String, NetConfig, Loss)> = EncoderKind::ALL
        .into_iter()
        .map(|e| {
            (
                format!("transsc/{}", e.name()),
                common::tiny_net(Architecture::TransSc, e, OUT),
                emd(),
            )
        })
        .collect();
    for a in [
        Architecture::AtlasNet,
        Architecture::Msn,
        Architecture::MsnFusion,
    ] {
        let loss = if a.trains_with_chamfer() {
            Loss::ChamferL2
        } else {
            emd()
        };
        cases.push((
            a.name().to_string(),
            common::tiny_net(a, EncoderKind::PointNet, OUT),
            loss,
        ));
    }
    for (label, cfg, loss) in cases {
        let steps = train(cfg, loss, 60);
        let first = mean(steps[..4].iter().map(|s| s.loss));
        let last = mean(steps[56..].iter().map(|s| s.loss));
        eprintln!("{label}: {first:.4} → {last:.4}");
        assert!(last < 0.8 * first, "{label}: {first} → {last}");
        assert!(steps.iter().all(|s| s.loss.is_finite()));
    }
}

#[test]
fn msn_names_its_loss_terms_and_they_sum_to_the_loss() {
    for (a, names) in [
        (Architecture::Msn, vec!["emd_coarse", "expansion"]),
        (
            Architecture::MsnFusion,
            vec!["emd_coarse", "expansion", "emd_fine"],
        ),
    ] {
        let steps = train(common::tiny_net(a, EncoderKind::PointNet, OUT), emd(), 2);
        for s in &steps {
            let got: Vec<&str> = s.terms.iter().map(|t| t.0).collect();
            assert_eq!(got, names, "{}", a.name());
            let sum: f64 = s.terms.iter().map(|t| t.1).sum();
            assert!((sum - s.loss).abs() < 1e-9 * s.loss.abs().max(1.0));
            assert!(s.terms.iter().all(|t| t.1 >= 0.0));
        }
    }
    let chamfer = train(
        common::tiny_net(Architecture::Msn, EncoderKind::PointNet, OUT),
        Loss::ChamferL2,
        1,
    );
    assert_eq!(chamfer[0].terms[0].0, "chamfer_coarse");
    // Single-term architectures report no terms.
    let atlas = train(
        common::tiny_net(Architecture::AtlasNet, EncoderKind::PointNet, OUT),
        Loss::ChamferL2,
        1,
    );
    assert!(atlas[0].terms.is_empty());
}

#[test]
fn msn_fusion_outputs_the_refined_cloud_and_vanilla_the_coarse_one() {
    let (input, _) = problem();
    for a in [Architecture::Msn, Architecture::MsnFusion] {
        let mut net =
            CompletionNet::new(common::tiny_net(a, EncoderKind::PointNet, OUT), 2, Par::Seq)
                .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let out = net
            .forward(&input, BATCH, POINTS, Mode::Eval, &mut rng)
            .unwrap()
            .to_vec();
        assert_eq!(out.len(), BATCH * OUT * 3);
        let msn = net.as_msn().unwrap();
        if a == Architecture::MsnFusion {
            assert_eq!(out, msn.fine());
            assert_ne!(out, msn.coarse());
            // Every fine point is a picked point (of the coarse cloud or the input) moved by
            // an offset in (−1, 1).
            for (b, cloud) in out.chunks_exact(OUT * 3).enumerate() {
                let coarse = &msn.coarse()[b * OUT * 3..(b + 1) * OUT * 3];
                let inp = &input[b * POINTS * 3..(b + 1) * POINTS * 3];
                for p in cloud.chunks_exact(3) {
                    let near = coarse
                        .chunks_exact(3)
                        .chain(inp.chunks_exact(3))
                        .any(|q| p.iter().zip(q).all(|(a, b)| (a - b).abs() < 1.0));
                    assert!(near);
                }
            }
        } else {
            assert_eq!(out, msn.coarse());
            assert!(msn.fine().is_empty());
        }
        assert!(msn.expansion().is_some());
    }
}

#[test]
fn every_architecture_round_trips_through_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let (input, _) = problem();
    for a in Architecture::ALL {
        let cfg = common::tiny_net(a, EncoderKind::Msf, OUT);
        let mut net = CompletionNet::new(cfg, 7, Par::Seq).unwrap();
        let mut adam = Adam::new(AdamConfig::default(), net.store().num_params()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        net.train_step(
            &mut adam,
            &Loss::ChamferL2,
            &input,
            &input,
            BATCH,
            POINTS,
            POINTS,
            &mut rng,
        )
        .unwrap();
        let path = dir.path().join(format!("{}.safetensors", a.name()));
        net.save(&path, None).unwrap();
        assert_eq!(completion::read_config(&path).unwrap(), *net.config());
        let (mut back, _) = CompletionNet::load(&path, Par::Seq).unwrap();
        assert_eq!(back.config(), net.config(), "{}", a.name());
        assert_eq!(back.store().values(), net.store().values());
        assert_eq!(back.store().buffers(), net.store().buffers());
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(5), ChaCha8Rng::seed_from_u64(5));
        let oa = net
            .forward(&input, BATCH, POINTS, Mode::Eval, &mut ra)
            .unwrap()
            .to_vec();
        let ob = back
            .forward(&input, BATCH, POINTS, Mode::Eval, &mut rb)
            .unwrap();
        assert_eq!(oa, ob, "{}", a.name());
    }
    // A vanilla MSN's tensors under a header that says msn-fusion: the refinement tensors
    // are missing, and loading says so.
    let vanilla = CompletionNet::new(
        common::tiny_net(Architecture::Msn, EncoderKind::PointNet, OUT),
        1,
        Par::Seq,
    )
    .unwrap();
    let mut claimed = vanilla.config().clone();
    claimed.architecture = Architecture::MsnFusion;
    let meta = std::collections::HashMap::from([
        (
            completion::FORMAT_KEY.to_string(),
            completion::CHECKPOINT_FORMAT.to_string(),
        ),
        (completion::CONFIG_KEY.to_string(), claimed.to_json()),
    ]);
    let lying = dir.path().join("lying.safetensors");
    completion::save_checkpoint(vanilla.store(), &lying, Some(meta)).unwrap();
    let e = CompletionNet::load(&lying, Par::Seq).unwrap_err();
    assert!(
        matches!(e, completion::CompletionError::Checkpoint { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("lying.safetensors"), "{e}");
}

#[test]
fn configurations_without_msn_settings_still_parse() {
    // Checkpoints written before MSN existed carry no `msn` key.
    let cfg = common::tiny_net(Architecture::TransSc, EncoderKind::Tmlp, OUT);
    let mut json: serde_json::Value = serde_json::from_str(&cfg.to_json()).unwrap();
    json.as_object_mut().unwrap().remove("msn");
    json["model"]["encoder_widths"]
        .as_object_mut()
        .unwrap()
        .remove("cmlp");
    let back = NetConfig::from_json(&json.to_string(), std::path::Path::new("old.json")).unwrap();
    assert_eq!(back.msn, completion::MsnConfig::default());
    assert_eq!(
        back.model.encoder_widths.cmlp,
        vec![64, 128, 256, 512, 1024]
    );
    assert_eq!(back.architecture, Architecture::TransSc);
    for a in Architecture::ALL {
        let paper = NetConfig::paper(a);
        assert_eq!(paper.model.decoder.output_points, 2048);
        assert_eq!(paper.model.decoder.surfaces, 16);
        assert_eq!(
            NetConfig::from_json(&paper.to_json(), std::path::Path::new("p")).unwrap(),
            paper
        );
    }
}

fn square() -> cloud::TriangleMesh {
    let v = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
    ];
    cloud::TriangleMesh::new(v, vec![[0, 1, 2], [0, 2, 3]]).unwrap()
}

#[test]
fn the_oracle_resamples_the_surface_or_the_ground_truth() {
    let mesh = square();
    let a = oracle_from_mesh(&mesh, 500, 1).unwrap();
    assert_eq!(a.len(), 500);
    assert!(
        a.iter()
            .all(|p| p.z == 0.0 && (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y))
    );
    // Uniform over the area: each triangle (half the square) gets about half the points.
    let below = a.iter().filter(|p| p.y < p.x).count();
    assert!((200..300).contains(&below), "{below}");
    assert_eq!(a, oracle_from_mesh(&mesh, 500, 1).unwrap());
    assert_ne!(a, oracle_from_mesh(&mesh, 500, 2).unwrap());

    let gt: Vec<Point3<f32>> = (0..50).map(|i| Point3::new(i as f32, 0.0, 1.0)).collect();
    let b = oracle_from_points(&gt, 80, 3).unwrap();
    assert_eq!(b.len(), 80);
    assert!(b.iter().all(|p| gt.contains(p)));
    assert_eq!(b, oracle_from_points(&gt, 80, 3).unwrap());
    assert!(matches!(
        oracle_from_points(&[], 10, 0),
        Err(completion::CompletionError::InvalidConfig { .. })
    ));
    assert!(matches!(
        oracle_from_points(&gt, 0, 0),
        Err(completion::CompletionError::InvalidConfig { .. })
    ));
    assert!(matches!(
        oracle_from_mesh(&mesh, 0, 0),
        Err(completion::CompletionError::Cloud(
            cloud::CloudError::InvalidParameter { .. }
        ))
    ));
}
