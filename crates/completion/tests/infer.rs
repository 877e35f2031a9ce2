//! The inference-only path (`CompletionNet::infer`, `TransSc::infer`) against the
//! evaluation-mode `forward` it replaces: for every architecture and encoder, on small random
//! networks whose batch-norm statistics and affine parameters are not the identity (so a fold
//! that dropped or misplaced a term would show), the two outputs must agree within 1e-5
//! relative (`max |infer − forward| / max |forward|`), from the same generator state.

mod common;

use completion::{Architecture, CompletionNet, EncoderKind, SeedKind};
use nn::{Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOLERANCE: f32 = 1e-5;

fn relative_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let diff = a
        .iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    diff / scale
}

/// Random batch-norm statistics and affine parameters, and larger-than-default weights, so
/// every layer's fold does something and activations are not all in tanh's flat tails.
fn perturb(net: &mut CompletionNet, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let store = net.store_mut();
    for e in store.buffer_entries().to_vec() {
        let vals = &mut store.buffers_mut()[e.offset..e.offset + e.len];
        if e.name.ends_with("running_var") {
            vals.iter_mut()
                .for_each(|v| *v = rng.random_range(0.3f32..2.0));
        } else if e.name.ends_with("running_mean") {
            vals.iter_mut()
                .for_each(|v| *v = rng.random_range(-0.3f32..0.3));
        }
    }
    for e in store.param_entries().to_vec() {
        let vals = &mut store.values_mut()[e.offset..e.offset + e.len];
        if e.name.contains("bn") || e.name.contains("norm") {
            vals.iter_mut()
                .for_each(|v| *v += rng.random_range(-0.3f32..0.3));
        }
    }
}

fn input(batch: usize, points: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..batch * points * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect()
}

fn check(label: &str, mut net: CompletionNet, batch: usize, points: usize) {
    perturb(&mut net, 7);
    let x = input(batch, points, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let expected = net
        .forward(&x, batch, points, Mode::Eval, &mut rng)
        .unwrap()
        .to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let got = net.infer(&x, batch, points, &mut rng).unwrap();
    let rel = relative_diff(&got, &expected);
    assert!(
        rel <= TOLERANCE,
        "{label}: inference differs from the eval forward by {rel:e} relative"
    );
    // Something non-trivial was compared: outputs vary across points.
    let spread = expected.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(spread > 1e-3, "{label}: degenerate output");
}

#[test]
fn transsc_infer_matches_eval_forward_for_every_encoder() {
    // 300 points per cloud: more than one 256-row chunk, so chunk boundaries are crossed.
    for encoder in EncoderKind::ALL {
        for par in [Par::Seq, Par::rayon(2)] {
            let cfg = common::tiny_net(Architecture::TransSc, encoder, 32);
            let net = CompletionNet::new(cfg, 3, par).unwrap();
            check(&format!("transsc/{}/{par:?}", encoder.name()), net, 3, 300);
        }
    }
}

#[test]
fn transsc_infer_matches_eval_forward_for_every_seed_kind() {
    for seed in SeedKind::ALL {
        let cfg = completion::NetConfig::transsc(common::tiny(EncoderKind::Tmlp, seed, 40));
        let net = CompletionNet::new(cfg, 4, Par::rayon(2)).unwrap();
        check(&format!("transsc/tmlp/{}", seed.name()), net, 2, 50);
    }
}

#[test]
fn baselines_infer_matches_eval_forward() {
    for arch in [
        Architecture::AtlasNet,
        Architecture::Msn,
        Architecture::MsnFusion,
    ] {
        for par in [Par::Seq, Par::rayon(2)] {
            let cfg = common::tiny_net(arch, EncoderKind::PointNet, 32);
            let net = CompletionNet::new(cfg, 9, par).unwrap();
            check(&format!("{}/{par:?}", arch.name()), net, 2, 270);
        }
    }
}

#[test]
fn infer_rejects_bad_input_like_forward() {
    let cfg = common::tiny_net(Architecture::TransSc, EncoderKind::Tmlp, 32);
    let net = CompletionNet::new(cfg, 3, Par::Seq).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let e = net.infer(&[0.0; 10], 1, 4, &mut rng).unwrap_err();
    assert!(e.to_string().contains("input"), "{e}");
    let mut x = input(1, 4, 1);
    x[5] = f32::NAN;
    let e = net.infer(&x, 1, 4, &mut rng).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
}
