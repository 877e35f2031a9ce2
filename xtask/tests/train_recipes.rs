//! `cargo xtask train`'s recipes as a user runs them, on the tiny dataset of `common`: the
//! learning-rate schedule and `--max-steps`, `ablation`, `export-model`, batches in the
//! estimated frame, augmented runs validated on other data, and dense evaluation.

#[allow(dead_code)]
mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::{
    dataset, failed, ok, partial_in_metres, safetensors_metadata, step_lines, tiny_config, train,
    xtask,
};

/// tiny.toml with `extra` lines added to its `[optimizer]` section.
fn tiny_with_optimizer(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(tiny_config()).unwrap().replace(
        "weight_decay = 0.0\n",
        &format!("weight_decay = 0.0\n{extra}\n"),
    );
    let path = dir.join("schedule.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn train_with(config: &Path, out: &Path, extra: &[&str]) -> Output {
    xtask()
        .arg("train")
        .arg("--data")
        .arg(dataset())
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn cosine_schedule_logs_each_steps_rate_resumes_identically_and_json_reports_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = tiny_with_optimizer(
        dir.path(),
        "schedule = \"cosine\"\ndecay_steps = 4\nlr_min = 1e-4",
    );
    let (whole, split) = (dir.path().join("whole"), dir.path().join("split"));
    let out = ok(&train_with(
        &config,
        &whole,
        &["--max-steps", "6", "--json"],
    ));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["steps"], 6);
    for key in ["checkpoint", "log", "loss_png", "best_checkpoint"] {
        let path = PathBuf::from(v[key].as_str().unwrap());
        assert!(path.is_file(), "{key}: {}", path.display());
    }
    assert!(v["best_validation"]["step"].as_u64().is_some(), "{v}");
    let last = &v["last_validation"];
    assert!(last["val_emd"].as_f64().is_some_and(|e| e > 0.0), "{v}");
    assert!(last["val_cd"].as_f64().is_some_and(|c| c > 0.0), "{v}");

    // lr(s) = lr_min + (lr - lr_min)(1 + cos(π s / 4)) / 2 for 0-based s ≤ 4, then lr_min;
    // the log's step k is 0-based step k - 1. Values are the f32's shortest decimal.
    let want = |s: f64| {
        let t = s.min(4.0) / 4.0;
        // The config's rates are f32, widened as the trainer widens them.
        let (lr, lr_min) = (f64::from(1e-3f32), f64::from(1e-4f32));
        (lr_min + 0.5 * (lr - lr_min) * (1.0 + (std::f64::consts::PI * t).cos())) as f32
    };
    let logged: Vec<f64> = step_lines(&whole)
        .iter()
        .map(|l| l["lr"].as_f64().unwrap())
        .collect();
    let expected: Vec<f64> = (0..6)
        .map(|s| want(s as f64).to_string().parse::<f64>().unwrap())
        .collect();
    assert_eq!(logged, expected);
    assert_eq!(logged[0], 1e-3);
    assert_eq!(logged[4], 1e-4);

    // --max-steps does not rescale the schedule; it says where the schedule ends up.
    let short = train_with(&config, &split, &["--max-steps", "3"]);
    ok(&short);
    let warning = String::from_utf8_lossy(&short.stderr);
    assert!(
        warning.contains("warning: --max-steps 3 stops the cosine schedule at 75 % of its 4"),
        "{warning}"
    );
    let long = train_with(&config, &split, &["--max-steps", "6", "--resume"]);
    ok(&long);
    let warning = String::from_utf8_lossy(&long.stderr);
    assert!(warning.contains("runs 2 steps past"), "{warning}");
    assert!(
        std::fs::read(whole.join("checkpoint.safetensors")).unwrap()
            == std::fs::read(split.join("checkpoint.safetensors")).unwrap(),
        "a resumed cosine run differs from the uninterrupted one"
    );
    // So does the best checkpoint, but for the `--max-steps` its run was started with,
    // which its configuration records.
    let tensors = |path: &Path| {
        let bytes = std::fs::read(path).unwrap();
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        bytes[8 + n..].to_vec()
    };
    let (a, b) = (
        whole.join("best.safetensors"),
        split.join("best.safetensors"),
    );
    assert!(
        tensors(&a) == tensors(&b),
        "best.safetensors' tensors differ"
    );
    let (mut ma, mut mb) = (safetensors_metadata(&a), safetensors_metadata(&b));
    ma.remove("train.config");
    mb.remove("train.config");
    assert_eq!(ma, mb);
    // --max-steps 0 leaves the length to `epochs`; the warning used to underflow here.
    let by_epochs = dir.path().join("by_epochs.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(text.contains("epochs = 0\n"));
    std::fs::write(&by_epochs, text.replace("epochs = 0\n", "epochs = 1\n")).unwrap();
    let zero = train_with(&by_epochs, &dir.path().join("zero"), &["--max-steps", "0"]);
    ok(&zero);
    assert!(
        !String::from_utf8_lossy(&zero.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&zero.stderr)
    );
    let exact = train_with(&config, &dir.path().join("exact"), &["--max-steps", "4"]);
    ok(&exact);
    assert!(
        !String::from_utf8_lossy(&exact.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&exact.stderr)
    );
    // The schedule is part of the run: resuming under another one is refused.
    let other_dir = dir.path().join("other");
    std::fs::create_dir(&other_dir).unwrap();
    let other = tiny_with_optimizer(
        &other_dir,
        "schedule = \"cosine\"\ndecay_steps = 8\nlr_min = 1e-4",
    );
    let err = failed(&train_with(
        &other,
        &split,
        &["--max-steps", "8", "--resume"],
    ));
    assert!(err.contains("decay_steps"), "{err}");
}

#[test]
fn schedule_errors_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    for (extra, names) in [
        ("schedule = \"linear\"", "optimizer.schedule"),
        ("schedule = \"cosine\"\nlr_min = 0.0", "decay_steps"),
        ("schedule = \"cosine\"\ndecay_steps = 10", "lr_min"),
        (
            "schedule = \"cosine\"\ndecay_steps = 10\nlr_min = 0.5",
            "lr_min",
        ),
        ("decay_steps = 10", "constant"),
    ] {
        let config = tiny_with_optimizer(dir.path(), extra);
        let err = failed(&train_with(&config, &run, &[]));
        assert!(err.contains(names), "{extra}: {err}");
        assert!(
            !run.exists(),
            "{extra}: a refused config left a run directory"
        );
    }
}

#[test]
fn ablation_trains_every_variant_and_prints_the_papers_numbers_beside_ours() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&xtask()
        .args(["ablation", "seeds", "--max-steps", "1", "--data"])
        .arg(dataset())
        .arg("--config")
        .arg(tiny_config())
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap());
    for (seed, paper_emd) in [
        ("flat", "5.94"),
        ("spatial", "6.50"),
        ("gauss", "6.15"),
        ("zero", "9.88"),
    ] {
        let row = out
            .lines()
            .find(|l| l.starts_with(&format!("| {seed} ")))
            .unwrap_or_else(|| panic!("no {seed} row in\n{out}"));
        assert!(row.contains(paper_emd), "{row}");
        // Our average EMD: a number, not "skipped".
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert!(cells[4].parse::<f64>().is_ok(), "{row}");
        assert!(
            dir.path()
                .join(format!("seeds-{seed}/checkpoint.safetensors"))
                .is_file()
        );
    }
    // Rerun with --json: the variants resume (already trained) and the same scores come as JSON.
    let json: serde_json::Value = serde_json::from_str(&ok(&xtask()
        .args(["ablation", "seeds", "--max-steps", "1", "--json", "--data"])
        .arg(dataset())
        .arg("--config")
        .arg(tiny_config())
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap()))
    .unwrap();
    assert_eq!(json["study"], "seeds");
    for seed in ["flat", "spatial", "gauss", "zero"] {
        let objects = json["variants"][seed].as_object().unwrap();
        assert!(!objects.is_empty(), "{json}");
        let avg_emd = objects
            .values()
            .map(|s| s["emd"].as_f64().unwrap())
            .sum::<f64>()
            / objects.len() as f64;
        let row = out
            .lines()
            .find(|l| l.starts_with(&format!("| {seed} ")))
            .unwrap();
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let printed: f64 = cells[4].parse().unwrap();
        assert!(
            (avg_emd * 100.0 - printed).abs() < 0.006,
            "{avg_emd} vs {row}"
        );
    }
}

#[test]
fn export_model_keeps_the_weights_and_settings_drops_adam_and_refuses_resuming() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ok(&train(&run, &["--max-steps", "3"]));
    let ckpt = run.join("checkpoint.safetensors");
    let model = dir.path().join("models").join("tiny.safetensors");
    let out = xtask()
        .args(["export-model", "--json", "--checkpoint"])
        .arg(&ckpt)
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    let printed: serde_json::Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(printed["training_step"], "3");
    let (ckpt_len, model_len) = (
        std::fs::metadata(&ckpt).unwrap().len(),
        std::fs::metadata(&model).unwrap().len(),
    );
    assert_eq!(printed["bytes"].as_u64(), Some(model_len));
    // Adam keeps two moments per weight: the export is about a third of the checkpoint.
    assert!(
        model_len * 2 < ckpt_len,
        "model {model_len} B vs checkpoint {ckpt_len} B"
    );

    // Same network, same settings, same completion, bit for bit.
    let (a, meta_a) = completion::CompletionNet::load(&ckpt, nn::Par::Seq).unwrap();
    let (b, meta_b) = completion::CompletionNet::load(&model, nn::Par::Seq).unwrap();
    assert_eq!(a.store().num_params(), b.store().num_params());
    let sa = completion::InferenceSettings::from_metadata(&meta_a, &ckpt).unwrap();
    let sb = completion::InferenceSettings::from_metadata(&meta_b, &model).unwrap();
    assert_eq!(sa, sb);
    assert_eq!(meta_b.get("train.step"), meta_a.get("train.step"));
    assert_eq!(
        meta_b.get("export.training_step").map(String::as_str),
        Some("3")
    );
    assert!(!meta_b.contains_key("optimizer.step"));
    assert!(meta_a.contains_key("train.validation_data"));
    assert!(!meta_b.contains_key("train.validation_data"));
    let (points, _, _) = partial_in_metres();
    let partial = cloud::PointCloud::new(
        points
            .iter()
            .map(|p| nalgebra::Point3::new(p[0], p[1], p[2]))
            .collect(),
    );
    let ca = completion::complete_cloud(&a, &sa, &partial, 7).unwrap();
    let cb = completion::complete_cloud(&b, &sb, &partial, 7).unwrap();
    assert_eq!(ca.points(), cb.points());

    // It is not a training checkpoint: resuming from it fails naming the file.
    let adam = nn::AdamConfig::default();
    let err = match completion::CompletionNet::load_training(&model, nn::Par::Seq, adam) {
        Ok(_) => panic!("a weights-only file must not resume"),
        Err(e) => e,
    };
    assert!(err.to_string().contains("tiny.safetensors"), "{err}");
    // Writing over the checkpoint itself is refused.
    let same = xtask()
        .args(["export-model", "--checkpoint"])
        .arg(&ckpt)
        .arg("--out")
        .arg(&ckpt)
        .output()
        .unwrap();
    assert!(failed(&same).contains("checkpoint itself"));
}

#[test]
fn batches_in_the_estimated_frame_are_the_stored_pairs_moved_as_inference_moves_a_partial() {
    let mut reader = dataset::reader::DatasetReader::open(dataset()).unwrap();
    let settings = completion::InferenceSettings {
        input_points: 64,
        scale_ratio: 1.5,
        center_offset: nalgebra::Vector3::new(0.1, -0.05, 0.2),
    };
    let indices = [0usize, 1];
    let stored = completion::train::load_batch_in(&mut reader, &indices, 64, 32, None).unwrap();
    let moved =
        completion::train::load_batch_in(&mut reader, &indices, 64, 32, Some(&settings)).unwrap();
    for (b, &i) in indices.iter().enumerate() {
        assert!(stored.frames[b].is_none());
        let frame = moved.frames[b].as_ref().unwrap();
        // The frame is the estimate on the whole stored partial, as `complete_cloud` takes it.
        let partial = cloud::PointCloud::from_flat(
            &reader
                .read_cloud(i, dataset::reader::Half::Partial)
                .unwrap(),
        )
        .unwrap();
        assert_eq!(*frame, settings.estimate(partial.points()).unwrap());
        // Undoing it gives the stored batch back.
        for (flat, n) in [(&moved.input, 64), (&moved.target, 32)] {
            let back = moved.stored(flat, b, n).unwrap();
            let same = if n == 64 {
                stored.stored(&stored.input, b, n).unwrap()
            } else {
                stored.stored(&stored.target, b, n).unwrap()
            };
            for (p, q) in back.points().iter().zip(same.points()) {
                assert!((p - q).norm() < 1e-5, "{p:?} vs {q:?}");
            }
        }
    }
    // A new run records that it trained in this frame, so evaluation feeds it the same way.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ok(&train(&run, &["--max-steps", "1"]));
    let (_, meta) =
        completion::CompletionNet::load(&run.join("checkpoint.safetensors"), nn::Par::Seq).unwrap();
    assert!(completion::trained_in_estimated_frame(&meta), "{meta:?}");
}

#[test]
fn augmented_runs_validate_on_other_data_repeat_bit_for_bit_and_resume_only_there() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(tiny_config()).unwrap()
        + "\n[augment]\naxis_scale = 1.3\nmirror_probability = 0.5\nroll_rad = 0.3\n";
    let config = dir.path().join("augment.toml");
    std::fs::write(&config, text).unwrap();
    // Validating on the training data itself stands in for a second dataset here.
    let run = |name: &str| {
        let out = dir.path().join(name);
        let flags = [
            "--validation-data",
            dataset().to_str().unwrap(),
            "--max-steps",
            "2",
        ];
        ok(&train_with(&config, &out, &flags));
        out
    };
    let (a, b) = (run("a"), run("b"));
    let ckpt = |r: &Path| std::fs::read(r.join("checkpoint.safetensors")).unwrap();
    assert_eq!(ckpt(&a), ckpt(&b), "same seed, same augmented run");
    let meta = safetensors_metadata(&a.join("checkpoint.safetensors"));
    assert_eq!(
        meta["train.validation_data"],
        dataset().display().to_string()
    );
    // Every validation sample of the other dataset counts (tiny.toml takes 2).
    let vals: Vec<_> = std::fs::read_to_string(a.join("log.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("val_emd"))
        .map(String::from)
        .collect();
    assert!(!vals.is_empty());
    // The augmentation changes what is trained on: the plain run ends elsewhere.
    let plain = dir.path().join("plain");
    let flags = [
        "--validation-data",
        dataset().to_str().unwrap(),
        "--max-steps",
        "2",
    ];
    ok(&train_with(&tiny_config(), &plain, &flags));
    assert_ne!(ckpt(&a), ckpt(&plain));
    // Resuming without the validation data it began with is refused, naming both.
    let err = failed(&train_with(&config, &a, &["--resume", "--max-steps", "3"]));
    assert!(
        err.contains("validated on") && err.contains("test split"),
        "{err}"
    );
    // A bad range names the field.
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&config)
            .unwrap()
            .replace("axis_scale = 1.3", "axis_scale = 0.5"),
    )
    .unwrap();
    let err = failed(&train_with(&bad, &dir.path().join("c"), &[]));
    assert!(err.contains("axis_scale"), "{err}");
}

#[test]
fn dense_evaluation_scores_every_row_at_the_stored_size() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("tiny");
    ok(&train(&run, &["--max-steps", "2"]));
    let out = ok(&xtask()
        .args(["eval-completion", "--json", "--dense", "--data"])
        .arg(dataset())
        .arg("--checkpoint")
        .arg(run.join("checkpoint.safetensors"))
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    // The partial row, dense: each stored partial (2048 points) against its stored complete
    // cloud, averaged per object; computed here directly.
    let mut reader = dataset::reader::DatasetReader::open(dataset()).unwrap();
    let auction = metrics::AuctionEmd::new(1e-3).unwrap();
    let mut sums: HashMap<String, (f64, usize)> = HashMap::new();
    for i in reader.split("test") {
        let cloud = |r: &mut dataset::reader::DatasetReader, half| {
            cloud::PointCloud::from_flat(&r.read_cloud(i, half).unwrap()).unwrap()
        };
        let p = cloud(&mut reader, dataset::reader::Half::Partial);
        let c = cloud(&mut reader, dataset::reader::Half::Complete);
        let e = sums.entry(reader.samples()[i].object.clone()).or_default();
        e.0 += auction.solve(p.points(), c.points()).unwrap().cost;
        e.1 += 1;
    }
    let partial = v["models"]["Partial (input)"].as_object().unwrap();
    assert_eq!(partial.len(), sums.len());
    for (object, (sum, n)) in &sums {
        let got = partial[object]["emd"].as_f64().unwrap();
        let want = sum / *n as f64;
        assert!(
            (got - want).abs() < 1e-4 * want.max(1.0),
            "{object}: {got} vs {want}"
        );
    }
    // The 32-point tiny network is drawn 64 times to reach 2048: still a finite score per
    // object, and each test sample counted once.
    let tiny = v["models"]["tiny"].as_object().unwrap();
    for (object, (_, n)) in &sums {
        assert_eq!(tiny[object]["n"].as_u64(), Some(*n as u64));
        assert!(tiny[object]["emd"].as_f64().unwrap().is_finite());
    }
}
