//! Shared tiny configurations for the integration tests.

#![allow(dead_code)]

use completion::{DecoderConfig, EncoderKind, EncoderWidths, ModelConfig, SeedKind};

/// Widths small enough that finite differences over every tensor take a moment.
pub fn tiny(encoder: EncoderKind, seed: SeedKind, output_points: usize) -> ModelConfig {
    ModelConfig {
        encoder,
        encoder_widths: EncoderWidths {
            point: vec![8, 16],
            latent: 24,
            heads: 2,
            feed_forward: 12,
            dropout: 0.1,
            cmlp: vec![6, 8, 10, 12, 14],
            msf: vec![6, 8, 10, 14],
        },
        decoder: DecoderConfig {
            surfaces: 2,
            seed,
            widths: [16, 10, 8],
            output_points,
        },
    }
}

/// A tiny network of `architecture` (PointNet encoder for the baselines; `encoder` for
/// TransSC), `output_points` points over two surfaces, and a tiny MSN refinement network.
pub fn tiny_net(
    architecture: completion::Architecture,
    encoder: EncoderKind,
    output_points: usize,
) -> completion::NetConfig {
    let encoder = match architecture {
        completion::Architecture::TransSc => encoder,
        _ => EncoderKind::PointNet,
    };
    let mut cfg =
        completion::NetConfig::new(architecture, tiny(encoder, SeedKind::Flat, output_points));
    cfg.msn.residual = completion::ResidualWidths {
        front: [6, 8, 10],
        head: [8, 6, 4],
    };
    cfg
}

/// Checks `analytic` (the store's gradient of `objective` at the current parameters) against
/// central finite differences of `objective`, at three entries of every tensor. The network is
/// piecewise smooth (ReLU, max-pool, sampling), and an f32 forward pass limits how small the
/// step can be, so an entry passes if the difference quotient agrees at one of four steps; a
/// wrong backward disagrees at all of them. The largest step is for parameters whose true
/// gradient is 0 (a bias just before a batch norm): their quotient is the objective's f32
/// noise over the step, measured at about 1e-5 for MSN's fusion network, which at 1e-3 sits
/// right at the tolerance.
pub fn check_gradients<M>(
    label: &str,
    floor: f64,
    model: &mut M,
    store: fn(&mut M) -> &mut nn::ParamStore,
    analytic: &[f32],
    mut objective: impl FnMut(&mut M) -> f64,
) {
    let entries = store(model).param_entries().to_vec();
    let (mut checked, mut worst) = (0, 0.0f64);
    for e in &entries {
        for k in 0..3 {
            let i = e.offset + (k * 7919 + 13) % e.len;
            let a = analytic[i] as f64;
            let orig = store(model).values()[i];
            let mut best = f64::INFINITY;
            let mut numerics = Vec::new();
            for eps in [3e-3f32, 1e-3, 3e-4, 1e-4] {
                store(model).values_mut()[i] = orig + eps;
                let up = objective(model);
                store(model).values_mut()[i] = orig - eps;
                let down = objective(model);
                store(model).values_mut()[i] = orig;
                let numeric = (up - down) / (2.0 * eps as f64);
                numerics.push(numeric);
                // The floor covers f32 rounding of the objective divided by the step, which
                // grows with the number of batch-normalised layers.
                let err = (numeric - a).abs() / (floor + numeric.abs().max(a.abs()));
                best = best.min(err);
            }
            worst = worst.max(best);
            assert!(
                best < 0.03,
                "{label}: {}[{}]: analytic {a}, numeric {numerics:?}",
                e.name,
                i - e.offset
            );
            checked += 1;
        }
    }
    assert!(checked >= 3 * entries.len());
    assert!(
        analytic.iter().any(|&g| g.abs() > 1e-3),
        "{label}: the gradient is not all zero"
    );
    eprintln!("{label}: {checked} entries, worst relative error {worst:.2e}");
}
