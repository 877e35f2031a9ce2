//! A few Adam steps on a fixed set of procedural (partial, complete) pairs lower the loss, and
//! training is deterministic for a seed.

mod common;

use cloud::fps::{farthest_point_down_sample, resample_to_count};
use cloud::normalize::UnitSphereNormalization;
use cloud::partial_view::{random_view_around, simulate_partial_view};
use cloud::procedural::ProceduralObject;
use cloud::sampling::sample_points_uniformly;
use completion::{EncoderKind, Loss, SeedKind, TransSc};
use metrics::AuctionEmd;
use nn::{Adam, AdamConfig, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const POINTS: usize = 64;

/// `(partial, complete)` flattened `[batch, POINTS, 3]`, both normalised by the complete
/// cloud's unit sphere, as the paper's dataset does.
fn pairs(objects: &[ProceduralObject]) -> (Vec<f32>, Vec<f32>) {
    let (mut partial, mut complete) = (Vec::new(), Vec::new());
    for (i, obj) in objects.iter().enumerate() {
        let seed = 100 + i as u64;
        let mesh = obj.generate(seed);
        let dense = sample_points_uniformly(&mesh, 2000, seed).unwrap();
        let idx = farthest_point_down_sample(dense.points(), POINTS).unwrap();
        let gt = dense.select(&idx);
        let view = random_view_around(mesh.aabb().unwrap(), (0.5, 0.8), seed).unwrap();
        let seen = simulate_partial_view(&mesh, &view).unwrap();
        assert!(seen.len() > 10, "{obj}: the view sees the object");
        let seen = resample_to_count(&seen, POINTS, seed).unwrap();
        let norm = UnitSphereNormalization::fit(gt.points()).unwrap();
        for p in norm.apply(&seen).points() {
            partial.extend_from_slice(&[p.x, p.y, p.z]);
        }
        for p in norm.apply(&gt).points() {
            complete.extend_from_slice(&[p.x, p.y, p.z]);
        }
    }
    (partial, complete)
}

fn train(loss: Loss, steps: usize) -> Vec<f64> {
    let objects = [
        ProceduralObject::Box,
        ProceduralObject::Can,
        ProceduralObject::Mug,
        ProceduralObject::Banana,
    ];
    let (partial, complete) = pairs(&objects);
    let b = objects.len();
    let cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Flat, POINTS);
    let mut model = TransSc::new(cfg, 3, Par::Seq).unwrap();
    let config = AdamConfig {
        lr: 3e-3,
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(config, model.store.num_params()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    (0..steps)
        .map(|_| {
            model
                .train_step(
                    &mut adam, &loss, &partial, &complete, b, POINTS, POINTS, &mut rng,
                )
                .unwrap()
        })
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn emd_training_lowers_the_loss_deterministically() {
    let emd = Loss::Emd(AuctionEmd::new(1e-3).unwrap());
    let losses = train(emd, 30);
    // Fresh seeds each step make single losses noisy; compare the first and last few.
    let (first, last) = (mean(&losses[..3]), mean(&losses[27..]));
    eprintln!("EMD: first {first:.4}, last {last:.4}: {losses:.4?}");
    assert!(last < 0.7 * first, "EMD {first} → {last}");
    assert_eq!(losses, train(emd, 30));
}

#[test]
fn chamfer_and_squared_emd_training_lower_their_losses() {
    for loss in [
        Loss::ChamferL2,
        Loss::EmdSquared(AuctionEmd::new(1e-3).unwrap()),
    ] {
        let losses = train(loss, 30);
        let (first, last) = (mean(&losses[..3]), mean(&losses[27..]));
        eprintln!("{loss:?}: first {first:.4}, last {last:.4}");
        assert!(last < 0.7 * first, "{loss:?}: {first} → {last}");
    }
}
