//! Bit-level fingerprints of a few training steps and an inference: run with `--ignored
//! --nocapture` before and after a change that must not alter any number.

mod common;

use completion::{EncoderKind, Loss, ModelConfig, SeedKind, TransSc};
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fnv(h: u64, xs: &[f32]) -> u64 {
    xs.iter().fold(h, |h, x| {
        x.to_bits()
            .to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
    })
}

fn run(cfg: ModelConfig, batch: usize, points: usize, par: Par) -> u64 {
    let mut m = TransSc::new(cfg, 7, par).unwrap();
    let n = m.output_points();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x: Vec<f32> = (0..batch * points * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let t: Vec<f32> = (0..batch * n * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let mut adam = Adam::new(AdamConfig::default(), m.store.num_params()).unwrap();
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for _ in 0..2 {
        let l = m
            .train_step(
                &mut adam,
                &Loss::ChamferL2,
                &x,
                &t,
                batch,
                points,
                n,
                &mut rng,
            )
            .unwrap();
        h = fnv(h, &[l as f32]);
        h = fnv(h, m.store.grads());
    }
    h = fnv(h, m.store.values());
    h = fnv(h, m.store.buffers());
    let out = m
        .forward(&x, batch, points, Mode::Eval, &mut rng)
        .unwrap()
        .to_vec();
    fnv(h, &out)
}

#[test]
#[ignore]
fn print_tiny_fingerprints() {
    for enc in [EncoderKind::PointNet, EncoderKind::Tmlp] {
        let h = run(common::tiny(enc, SeedKind::Flat, 40), 3, 17, Par::Seq);
        println!("FP tiny {enc:?}: {h:016x}");
    }
}

#[test]
#[ignore]
fn print_paper_fingerprint() {
    let h = run(
        ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat),
        2,
        2048,
        Par::rayon(2),
    );
    println!("FP paper b2: {h:016x}");
}
