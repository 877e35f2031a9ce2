//! Checkpoints round-trip bit for bit (parameters and BatchNorm statistics), and files that do
//! not fit the model are typed errors that leave the model unchanged.

mod common;

use completion::{
    CompletionError, EncoderKind, Loss, SeedKind, TransSc, load_checkpoint, save_checkpoint,
};
use nn::{Adam, AdamConfig, Mode, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

fn trained(seed: u64) -> TransSc {
    let cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Spatial, 16);
    let mut m = TransSc::new(cfg, seed, Par::Seq).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<f32> = (0..2 * 16 * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let mut adam = Adam::new(AdamConfig::default(), m.store.num_params()).unwrap();
    // Two steps move the parameters and the running statistics away from their initial values.
    for _ in 0..2 {
        m.train_step(&mut adam, &Loss::ChamferL2, &x, &x, 2, 16, 16, &mut rng)
            .unwrap();
    }
    m
}

#[test]
fn round_trip_restores_every_value_and_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    let a = trained(1);
    let meta = HashMap::from([("step".to_string(), "2".to_string())]);
    save_checkpoint(&a.store, &path, Some(meta.clone())).unwrap();
    let mut b = trained(2);
    assert_ne!(a.store.values(), b.store.values());
    assert_ne!(a.store.buffers(), b.store.buffers());
    assert_eq!(load_checkpoint(&mut b.store, &path).unwrap(), Some(meta));
    assert_eq!(a.store.values(), b.store.values());
    assert_eq!(a.store.buffers(), b.store.buffers());
    let x = vec![0.25f32; 16 * 3];
    let mut a = a;
    let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(5), ChaCha8Rng::seed_from_u64(5));
    let oa = a.forward(&x, 1, 16, Mode::Eval, &mut ra).unwrap().to_vec();
    let ob = b.forward(&x, 1, 16, Mode::Eval, &mut rb).unwrap().to_vec();
    assert_eq!(oa, ob);
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn mismatched_or_broken_files_are_errors_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    save_checkpoint(&trained(1).store, &path, None).unwrap();

    // Another architecture: same names, other widths.
    let mut cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Spatial, 16);
    cfg.encoder_widths.latent = 20;
    let mut other = TransSc::new(cfg, 3, Par::Seq).unwrap();
    let before = other.store.values().to_vec();
    let err = load_checkpoint(&mut other.store, &path).unwrap_err();
    assert!(
        matches!(&err, CompletionError::Checkpoint { message, .. } if message.contains("shape")),
        "{err}"
    );
    assert_eq!(other.store.values(), &before[..]);

    // Another encoder: other tensors altogether.
    let mut pointnet = TransSc::new(
        common::tiny(EncoderKind::PointNet, SeedKind::Spatial, 16),
        3,
        Par::Seq,
    )
    .unwrap();
    assert!(matches!(
        load_checkpoint(&mut pointnet.store, &path),
        Err(CompletionError::Checkpoint { .. })
    ));

    // A truncated file.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let mut m = trained(4);
    let err = load_checkpoint(&mut m.store, &cut).unwrap_err();
    // In words, with both sizes: the header describes more data than the file holds.
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let (want, have) = (bytes.len() - 8 - header, bytes.len() / 2 - 8 - header);
    assert!(
        matches!(&err, CompletionError::Checkpoint { message, .. }
            if message.contains("truncated")
                && message.contains(&format!("{want} bytes of tensor data"))
                && message.contains(&format!("holds {have}"))),
        "{err}"
    );
    // Cut inside the header, and inside the length itself.
    for len in [header / 2, 5] {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        let err = load_checkpoint(&mut m.store, &cut).unwrap_err().to_string();
        assert!(
            err.contains("cut.safetensors") && err.contains("bytes"),
            "{err}"
        );
        assert!(!err.contains("incomplete metadata"), "{err}");
    }

    // A model without Adam's moments cannot be resumed from, and says why.
    let err = completion::load_training_checkpoint(&mut m.store, &path, nn::AdamConfig::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("optimiser state") && err.contains("export-model"),
        "{err}"
    );

    // A missing file names its path.
    let missing = dir.path().join("absent.safetensors");
    let err = load_checkpoint(&mut m.store, &missing).unwrap_err();
    assert!(matches!(&err, CompletionError::Io { path, .. } if path == &missing));
}

#[test]
fn training_resumes_bit_identically_from_a_training_checkpoint() {
    use completion::{load_training_checkpoint, save_training_checkpoint};
    let cfg = common::tiny(EncoderKind::Tmlp, SeedKind::Flat, 16);
    let mut data = ChaCha8Rng::seed_from_u64(8);
    let x: Vec<f32> = (0..2 * 16 * 3)
        .map(|_| data.random_range(-1.0f32..1.0))
        .collect();
    let y: Vec<f32> = x.iter().map(|v| v * 0.5).collect();
    let loss = Loss::ChamferL2;
    let config = AdamConfig {
        lr: 1e-3,
        ..AdamConfig::default()
    };
    let step = |m: &mut TransSc, adam: &mut Adam, rng: &mut ChaCha8Rng| {
        m.train_step(adam, &loss, &x, &y, 2, 16, 16, rng).unwrap()
    };

    // Four steps straight through.
    let mut straight = TransSc::new(cfg.clone(), 1, Par::Seq).unwrap();
    let mut adam = Adam::new(config, straight.store.num_params()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let all: Vec<f64> = (0..4)
        .map(|_| step(&mut straight, &mut adam, &mut rng))
        .collect();

    // Two steps, a checkpoint, a fresh model from another seed, two more steps.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("train.safetensors");
    let mut first = TransSc::new(cfg.clone(), 1, Par::Seq).unwrap();
    let mut adam = Adam::new(config, first.store.num_params()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut resumed: Vec<f64> = (0..2)
        .map(|_| step(&mut first, &mut adam, &mut rng))
        .collect();
    let meta = HashMap::from([("note".to_string(), "half way".to_string())]);
    save_training_checkpoint(&first.store, &adam, &path, Some(meta.clone())).unwrap();
    let mut second = TransSc::new(cfg, 99, Par::Seq).unwrap();
    let (mut adam2, got) = load_training_checkpoint(&mut second.store, &path, config).unwrap();
    assert_eq!(got, Some(meta));
    assert_eq!(adam2.step_count(), 2);
    resumed.extend((0..2).map(|_| step(&mut second, &mut adam2, &mut rng)));
    assert_eq!(all, resumed);
    assert_eq!(straight.store.values(), second.store.values());
    assert_eq!(straight.store.buffers(), second.store.buffers());

    // The model alone loads from a training checkpoint; a model-only checkpoint has no
    // optimiser state to resume from.
    let mut inference = TransSc::new(
        common::tiny(EncoderKind::Tmlp, SeedKind::Flat, 16),
        5,
        Par::Seq,
    )
    .unwrap();
    load_checkpoint(&mut inference.store, &path).unwrap();
    assert_eq!(inference.store.values(), first.store.values());
    let model_only = dir.path().join("model.safetensors");
    save_checkpoint(&first.store, &model_only, None).unwrap();
    assert!(matches!(
        load_training_checkpoint(&mut inference.store, &model_only, config),
        Err(CompletionError::Checkpoint { .. })
    ));
}
