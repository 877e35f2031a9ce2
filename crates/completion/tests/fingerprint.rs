//! Bit-level fingerprints of a few training steps and an inference, checked against golden
//! values: a change that must not alter any number must keep them, and one that does must
//! say so by updating them.
//!
//! Every run is inside a rayon pool of [`THREADS`] threads (matrix products, losses), so the
//! numbers do not depend on the machine's core count. They do depend on the SIMD level the
//! matrix kernels pick at run time (the summation order differs), so the goldens are those
//! of x86_64 with AVX2 and FMA but no AVX-512 ([`recorded_level`]); elsewhere the tests print
//! their fingerprints and check only that two runs agree.
//!
//! The tiny runs take under half a second together; the paper-sized one about 14 s in the
//! dev profile on 2 cores and is `#[ignore]`d (`cargo test -p transsc-completion --test fingerprint --
//! --ignored`).

mod common;

use completion::{Architecture, CompletionNet, EncoderKind, Loss, ModelConfig, SeedKind, TransSc};
use metrics::AuctionEmd;
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Threads of the pool every fingerprint runs in.
const THREADS: usize = 2;

fn fnv(h: u64, xs: &[f32]) -> u64 {
    xs.iter().fold(h, |h, x| {
        x.to_bits()
            .to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
    })
}

const FNV_START: u64 = 0xcbf2_9ce4_8422_2325;

/// Whether this machine's SIMD level is the one the goldens were recorded at.
fn recorded_level() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && !std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `f` twice in a pool of [`THREADS`] threads and checks the fingerprint against
/// `golden` (at the recorded SIMD level) or the two runs against each other (elsewhere).
fn check(what: &str, golden: u64, f: impl Fn() -> u64 + Sync) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()
        .unwrap();
    let (h, again) = pool.install(|| (f(), f()));
    println!("FP {what}: {h:016x}");
    assert_eq!(h, again, "{what}: two runs differ");
    if recorded_level() {
        assert_eq!(
            h, golden,
            "{what}: fingerprint {h:016x}, golden {golden:016x}: a number changed"
        );
    } else {
        eprintln!("{what}: not the recorded SIMD level; golden {golden:016x} not checked");
    }
}

fn random(rng: &mut ChaCha8Rng, len: usize) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// Two Chamfer training steps of a [`TransSc`] (loss, gradients), then its parameters,
/// buffers and an eval-mode forward pass.
fn run(cfg: ModelConfig, batch: usize, points: usize, par: Par) -> u64 {
    let mut m = TransSc::new(cfg, 7, par).unwrap();
    let n = m.output_points();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x = random(&mut rng, batch * points * 3);
    let t = random(&mut rng, batch * n * 3);
    let mut adam = Adam::new(AdamConfig::default(), m.store.num_params()).unwrap();
    let mut h = FNV_START;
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

/// Through [`CompletionNet`]: two EMD training steps (loss, named terms, gradients), then
/// the parameters, buffers, an eval-mode forward pass and an inference.
fn run_net(architecture: Architecture) -> u64 {
    let (batch, points, out) = (2, 24, 32);
    let cfg = common::tiny_net(architecture, EncoderKind::Tmlp, out);
    let mut net = CompletionNet::new(cfg, 5, Par::Seq).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let x = random(&mut rng, batch * points * 3);
    let t = random(&mut rng, batch * out * 3);
    let loss = Loss::Emd(AuctionEmd::new(1e-3).unwrap());
    let mut adam = Adam::new(AdamConfig::default(), net.store().num_params()).unwrap();
    let mut h = FNV_START;
    for _ in 0..2 {
        let s = net
            .train_step(&mut adam, &loss, &x, &t, batch, points, out, &mut rng)
            .unwrap();
        h = fnv(h, &[s.loss as f32]);
        for (name, v) in &s.terms {
            h = fnv(h, &[name.len() as f32, *v as f32]);
        }
        h = fnv(h, net.store().grads());
    }
    h = fnv(h, net.store().values());
    h = fnv(h, net.store().buffers());
    let eval = net
        .forward(&x, batch, points, Mode::Eval, &mut rng)
        .unwrap()
        .to_vec();
    h = fnv(h, &eval);
    let inferred = net.infer(&x, batch, points, &mut rng).unwrap();
    fnv(h, &inferred)
}

#[test]
fn tiny_transsc_fingerprints() {
    for (enc, golden) in [
        (EncoderKind::PointNet, 0xbb4a_e855_efc2_387c),
        (EncoderKind::Tmlp, 0x5dd3_fab0_9df9_bd3c),
    ] {
        check(&format!("tiny {enc:?}"), golden, || {
            run(common::tiny(enc, SeedKind::Flat, 40), 3, 17, Par::Seq)
        });
    }
}

#[test]
fn every_architecture_through_completion_net() {
    for (architecture, golden) in [
        (Architecture::TransSc, 0xe998_b64c_fc55_df14),
        (Architecture::AtlasNet, 0x5558_7662_f268_4ffb),
        (Architecture::Msn, 0x8ef6_de96_3c33_c7a4),
        (Architecture::MsnFusion, 0xd1b6_0143_86b5_bf54),
    ] {
        check(architecture.name(), golden, || run_net(architecture));
    }
}

#[test]
#[ignore = "paper-sized: about 14 s in the dev profile"]
fn paper_fingerprint() {
    check("paper b2", 0xa2ec_c99f_102e_3c63, || {
        run(
            ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat),
            2,
            2048,
            Par::rayon(THREADS),
        )
    });
}
