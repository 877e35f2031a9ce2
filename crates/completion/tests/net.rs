//! `CompletionNet` checkpoints carry their configuration: a file loads into the network it
//! describes with no other input, resumes training with the optimiser's state, and files of
//! another format, a damaged header or a configuration that does not fit the tensors are
//! typed errors naming the file.

mod common;

use completion::{
    CONFIG_KEY, CompletionError, CompletionNet, EncoderKind, FORMAT_KEY, Loss, NetConfig, SeedKind,
    save_checkpoint,
};
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

fn batch(seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..2 * 16 * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect()
}

fn net(encoder: EncoderKind, seed: u64) -> CompletionNet {
    let cfg = NetConfig::transsc(common::tiny(encoder, SeedKind::Flat, 16));
    CompletionNet::new(cfg, seed, Par::Seq).unwrap()
}

#[test]
fn a_checkpoint_rebuilds_its_network_without_being_told_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("net.safetensors");
    for encoder in [EncoderKind::PointNet, EncoderKind::Tmlp] {
        let mut a = net(encoder, 3);
        let x = batch(1);
        let mut adam = Adam::new(AdamConfig::default(), a.store().num_params()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        a.train_step(&mut adam, &Loss::ChamferL2, &x, &x, 2, 16, 16, &mut rng)
            .unwrap();
        let extra = HashMap::from([("step".to_string(), "1".to_string())]);
        a.save(&path, Some(extra.clone())).unwrap();
        let (mut b, meta) = CompletionNet::load(&path, Par::Seq).unwrap();
        assert_eq!(meta, extra, "own keys are stripped, the caller's kept");
        assert_eq!(b.config(), a.config());
        assert_eq!(b.store().values(), a.store().values());
        assert_eq!(b.store().buffers(), a.store().buffers());
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(5), ChaCha8Rng::seed_from_u64(5));
        let oa = a.forward(&x, 2, 16, Mode::Eval, &mut ra).unwrap().to_vec();
        let ob = b.forward(&x, 2, 16, Mode::Eval, &mut rb).unwrap().to_vec();
        assert_eq!(oa, ob);
    }
}

#[test]
fn training_resumes_bit_identically_from_a_training_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("train.safetensors");
    let x = batch(2);
    let step = |net: &mut CompletionNet, adam: &mut Adam, rng: &mut ChaCha8Rng| {
        net.train_step(adam, &Loss::ChamferL2, &x, &x, 2, 16, 16, rng)
            .unwrap()
            .loss
    };
    // Uninterrupted: four steps.
    let mut a = net(EncoderKind::Tmlp, 4);
    let mut adam_a = Adam::new(AdamConfig::default(), a.store().num_params()).unwrap();
    let mut rng_a = ChaCha8Rng::seed_from_u64(11);
    let losses_a: Vec<f64> = (0..4)
        .map(|_| step(&mut a, &mut adam_a, &mut rng_a))
        .collect();
    // Interrupted after two, resumed from the file; the generator carries on (a trainer
    // derives each step's generator from the run seed and the step, so it needs no state).
    let mut b = net(EncoderKind::Tmlp, 4);
    let mut adam_b = Adam::new(AdamConfig::default(), b.store().num_params()).unwrap();
    let mut rng_b = ChaCha8Rng::seed_from_u64(11);
    let mut losses_b: Vec<f64> = (0..2)
        .map(|_| step(&mut b, &mut adam_b, &mut rng_b))
        .collect();
    b.save_training(&adam_b, &path, None).unwrap();
    drop(b);
    let (mut c, mut adam_c, _) =
        CompletionNet::load_training(&path, Par::Seq, AdamConfig::default()).unwrap();
    losses_b.extend((0..2).map(|_| step(&mut c, &mut adam_c, &mut rng_b)));
    assert_eq!(losses_a, losses_b);
    assert_eq!(a.store().values(), c.store().values());
}

#[test]
fn foreign_damaged_or_mismatched_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let a = net(EncoderKind::Tmlp, 1);

    // A plain store checkpoint: no format key.
    let plain = dir.path().join("plain.safetensors");
    save_checkpoint(a.store(), &plain, None).unwrap();
    let e = CompletionNet::load(&plain, Par::Seq).unwrap_err();
    assert!(matches!(e, CompletionError::Checkpoint { .. }), "{e}");
    assert!(e.to_string().contains("plain.safetensors") && e.to_string().contains(FORMAT_KEY));

    // Another format version.
    let future = dir.path().join("future.safetensors");
    let meta = HashMap::from([
        (FORMAT_KEY.to_string(), "transsc-checkpoint-99".to_string()),
        (CONFIG_KEY.to_string(), a.config().to_json()),
    ]);
    save_checkpoint(a.store(), &future, Some(meta)).unwrap();
    let e = CompletionNet::load(&future, Par::Seq).unwrap_err();
    assert!(e.to_string().contains("transsc-checkpoint-99"), "{e}");

    // A header that says PointNet over TMLP tensors: the tensor check names what differs.
    let lying = dir.path().join("lying.safetensors");
    let other = net(EncoderKind::PointNet, 1);
    let meta = HashMap::from([
        (
            FORMAT_KEY.to_string(),
            completion::CHECKPOINT_FORMAT.to_string(),
        ),
        (CONFIG_KEY.to_string(), other.config().to_json()),
    ]);
    save_checkpoint(a.store(), &lying, Some(meta)).unwrap();
    let e = CompletionNet::load(&lying, Par::Seq).unwrap_err();
    assert!(matches!(e, CompletionError::Checkpoint { .. }), "{e}");

    // A configuration that is not JSON of a NetConfig.
    let garbled = dir.path().join("garbled.safetensors");
    let meta = HashMap::from([
        (
            FORMAT_KEY.to_string(),
            completion::CHECKPOINT_FORMAT.to_string(),
        ),
        (
            CONFIG_KEY.to_string(),
            "{\"architecture\":\"pointr\"}".to_string(),
        ),
    ]);
    save_checkpoint(a.store(), &garbled, Some(meta)).unwrap();
    let e = CompletionNet::load(&garbled, Par::Seq).unwrap_err();
    assert!(e.to_string().contains(CONFIG_KEY), "{e}");

    // Truncated files: inside the length prefix, inside the header, inside the tensors.
    let good = dir.path().join("good.safetensors");
    a.save(&good, None).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    for cut in [4, 40, bytes.len() - 10] {
        let t = dir.path().join(format!("cut{cut}.safetensors"));
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let e = CompletionNet::load(&t, Par::Seq).unwrap_err();
        assert!(e.to_string().contains(&format!("cut{cut}")), "{e}");
    }
    let e = CompletionNet::load(&dir.path().join("absent.safetensors"), Par::Seq).unwrap_err();
    assert!(matches!(e, CompletionError::Io { .. }), "{e}");
}

#[test]
fn names_parse_back_and_unknown_names_list_the_choices() {
    for k in EncoderKind::ALL {
        assert_eq!(k.name().parse::<EncoderKind>().unwrap(), k);
    }
    for k in SeedKind::ALL {
        assert_eq!(k.name().parse::<SeedKind>().unwrap(), k);
    }
    for a in completion::Architecture::ALL {
        assert_eq!(a.name().parse::<completion::Architecture>().unwrap(), a);
    }
    let e = "pointr".parse::<completion::Architecture>().unwrap_err();
    assert!(e.to_string().contains("transsc"), "{e}");
    let e = "cnn".parse::<EncoderKind>().unwrap_err();
    assert!(e.to_string().contains("tmlp"), "{e}");
}
