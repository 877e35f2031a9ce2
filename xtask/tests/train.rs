//! `cargo xtask train`, `eval-completion` and `complete` as a user runs them, on a tiny
//! procedural dataset built once per test binary and `configs/tiny.toml`: the log and
//! checkpoint, bit-identical resumption, the JSON shape, the metres round trip, and clear
//! errors for bad checkpoints and clouds. Schedules, ablations, export, augmentation and
//! dense evaluation are in `train_recipes.rs`.

#[allow(dead_code)]
mod common;

use std::path::Path;

use common::{
    dataset, failed, manifest, ok, partial_in_metres, safetensors_metadata, step_lines,
    tiny_config, train, xtask,
};

#[test]
fn train_logs_every_step_and_writes_a_checkpoint_and_curve() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ok(&train(&run, &["--max-steps", "5"]));
    let steps = step_lines(&run);
    assert_eq!(steps.len(), 5);
    for (k, line) in steps.iter().enumerate() {
        assert_eq!(line["step"].as_u64(), Some(k as u64 + 1));
        assert!(
            line["loss"]
                .as_f64()
                .is_some_and(|l| l.is_finite() && l > 0.0)
        );
        assert!(line["samples_per_s"].as_f64().is_some());
        assert_eq!(line["lr"].as_f64(), Some(1e-3));
    }
    // tiny.toml validates every 2 steps and at each epoch end (batch 2, so every
    // floor(train / 2) steps).
    let train_samples = manifest()["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["split"] == "train")
        .count() as u64;
    let per_epoch = (train_samples / 2).max(1);
    let want: Vec<u64> = (1..=5)
        .filter(|s| s % 2 == 0 || s % per_epoch == 0)
        .collect();
    let log = std::fs::read_to_string(run.join("log.jsonl")).unwrap();
    let vals: Vec<u64> = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("val_emd").is_some())
        .map(|v| v["step"].as_u64().unwrap())
        .collect();
    assert_eq!(vals, want);
    assert!(run.join("checkpoint.safetensors").is_file());
    // best.safetensors is the checkpoint of the lowest validation EMD in the log.
    let (best_step, best_emd) = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter_map(|v| Some((v["step"].as_u64()?, v.get("val_emd")?.as_f64()?)))
        .fold(None, |best: Option<(u64, f64)>, (s, e)| match best {
            Some((_, b)) if b <= e => best,
            _ => Some((s, e)),
        })
        .unwrap();
    let meta = safetensors_metadata(&run.join("best.safetensors"));
    assert_eq!(meta["train.step"], best_step.to_string());
    assert_eq!(meta["train.best_val_emd"].parse::<f64>().unwrap(), best_emd);
    let png = std::fs::read(run.join("loss.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let md = std::fs::read_to_string(run.join("loss.md")).unwrap();
    assert!(md.contains("Last step 5"), "{md}");
    // The learning-rate panel: tiny.toml's constant 1e-3 from the first step to the last.
    assert!(
        md.contains("Learning rate: 1e-3 at step 1, 1e-3 at step 5."),
        "{md}"
    );
    assert!(
        md.contains(&format!("Best validation (step {best_step})")),
        "{md}"
    );
    // A second plain run into the same directory is refused rather than overwriting it.
    assert!(failed(&train(&run, &[])).contains("--resume"));
}

#[test]
fn resume_continues_bit_identically_and_refuses_a_changed_config() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, split) = (dir.path().join("whole"), dir.path().join("split"));
    ok(&train(&whole, &["--max-steps", "6"]));
    ok(&train(&split, &["--max-steps", "3"]));
    ok(&train(&split, &["--max-steps", "6", "--resume"]));
    let a = std::fs::read(whole.join("checkpoint.safetensors")).unwrap();
    let b = std::fs::read(split.join("checkpoint.safetensors")).unwrap();
    assert!(
        a == b,
        "resumed checkpoint differs from the uninterrupted one"
    );
    let losses = |run: &Path| -> Vec<f64> {
        step_lines(run)
            .iter()
            .map(|v| v["loss"].as_f64().unwrap())
            .collect()
    };
    assert_eq!(losses(&whole), losses(&split));

    let err = failed(&train(
        &split,
        &["--max-steps", "8", "--resume", "--surfaces", "4"],
    ));
    assert!(err.contains("model.surfaces"), "{err}");
}

#[test]
fn eval_json_has_every_model_and_object_with_counts_summing_to_the_test_split() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("tiny");
    ok(&train(&run, &["--max-steps", "2"]));
    let renders = dir.path().join("renders");
    let out = ok(&xtask()
        .args(["eval-completion", "--json", "--render-count", "2", "--data"])
        .arg(dataset())
        .arg("--checkpoint")
        .arg(run.join("checkpoint.safetensors"))
        .arg("--renders")
        .arg(&renders)
        .output()
        .unwrap());
    for k in 0..2 {
        let png = std::fs::read(renders.join(format!("tiny-{k}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }
    assert!(!renders.join("tiny-2.png").exists());
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let models = v["models"].as_object().unwrap();
    let names: Vec<&String> = models.keys().collect();
    assert_eq!(
        names,
        vec!["Oracle (resampled GT)", "Partial (input)", "tiny"]
    );
    let m = manifest();
    let test: Vec<&serde_json::Value> = m["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["split"] == "test")
        .collect();
    assert!(!test.is_empty());
    for (name, objects) in models {
        let mut total = 0;
        for (object, s) in objects.as_object().unwrap() {
            let n = s["n"].as_u64().unwrap() as usize;
            let want = test
                .iter()
                .filter(|t| t["object"] == object.as_str())
                .count();
            assert_eq!(n, want, "{name}/{object}");
            total += n;
            for key in ["emd", "cd"] {
                assert!(s[key].as_f64().is_some_and(|x| x.is_finite() && x >= 0.0));
            }
        }
        assert_eq!(total, test.len(), "{name}");
    }
    // The Oracle (a resampling of the truth) beats a network trained for two steps.
    let mean = |name: &str| {
        let o = models[name].as_object().unwrap();
        o.values().map(|s| s["emd"].as_f64().unwrap()).sum::<f64>() / o.len() as f64
    };
    assert!(mean("Oracle (resampled GT)") < mean("tiny"));
}

fn write_ascii_ply(path: &Path, points: &[[f32; 3]], nan_at: Option<usize>) {
    let mut text = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    );
    for (i, p) in points.iter().enumerate() {
        if nan_at == Some(i) {
            text.push_str("nan 0 0\n");
        } else {
            text.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
        }
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn complete_maps_a_metres_cloud_to_a_metres_completion_like_the_library_call() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ok(&train(&run, &["--max-steps", "2"]));
    let ckpt = run.join("checkpoint.safetensors");
    let (points, center, scale) = partial_in_metres();
    let input = dir.path().join("partial.ply");
    write_ascii_ply(&input, &points, None);
    let output = dir.path().join("full.ply");
    ok(&xtask()
        .arg("complete")
        .arg("--checkpoint")
        .arg(&ckpt)
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .output()
        .unwrap());
    let full = cloud::io::read_point_cloud(&output).unwrap();
    assert_eq!(full.len(), 32, "tiny.toml's output_points");
    // Metres: every point within a few object radii of the object's centre (a tanh bounds the
    // normalised output to the unit cube, and the estimated scale is near the true one).
    for p in full.points() {
        let d = ((p.x - center[0]).powi(2) + (p.y - center[1]).powi(2) + (p.z - center[2]).powi(2))
            .sqrt();
        assert!(
            d < 4.0 * scale,
            "{p:?} is {d} m from the centre (scale {scale} m)"
        );
    }
    // The library call gives the same cloud.
    let (net, meta) = completion::CompletionNet::load(&ckpt, nn::Par::Seq).unwrap();
    let settings = completion::InferenceSettings::from_metadata(&meta, &ckpt).unwrap();
    let partial = cloud::io::read_point_cloud(&input).unwrap();
    let lib = completion::complete_cloud(&net, &settings, &partial, 0).unwrap();
    for (a, b) in lib.points().iter().zip(full.points()) {
        assert!((a - b).norm() <= 1e-6 * scale.max(1.0), "{a:?} vs {b:?}");
    }
}

/// The safetensors `bytes` with the header's `transsc.config` replaced by `config`.
fn with_config(bytes: &[u8], config: &str) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    header["__metadata__"]["transsc.config"] = config.into();
    let mut new_header = serde_json::to_vec(&header).unwrap();
    new_header.resize(new_header.len().next_multiple_of(8), b' ');
    let mut out = (new_header.len() as u64).to_le_bytes().to_vec();
    out.extend(&new_header);
    out.extend(&bytes[8 + n..]);
    out
}

#[test]
fn bad_checkpoints_and_clouds_fail_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ok(&train(&run, &["--max-steps", "1"]));
    let ckpt = run.join("checkpoint.safetensors");
    let bytes = std::fs::read(&ckpt).unwrap();
    let (points, _, _) = partial_in_metres();
    let input = dir.path().join("partial.ply");
    write_ascii_ply(&input, &points, None);
    let complete = |ckpt: &Path, input: &Path| {
        xtask()
            .arg("complete")
            .arg("--checkpoint")
            .arg(ckpt)
            .arg("--input")
            .arg(input)
            .arg("--output")
            .arg(dir.path().join("out.ply"))
            .output()
            .unwrap()
    };

    // Truncated.
    let truncated = dir.path().join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let err = failed(&complete(&truncated, &input));
    assert!(err.contains("truncated.safetensors"), "{err}");

    // Another architecture: the header's configuration rewritten.
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let config = header["__metadata__"]["transsc.config"].as_str().unwrap();
    let other = with_config(
        &bytes,
        &config.replace("\"transsc\"", "\"no-such-architecture\""),
    );
    let foreign = dir.path().join("foreign.safetensors");
    std::fs::write(&foreign, other).unwrap();
    let err = failed(&complete(&foreign, &input));
    assert!(
        err.contains("foreign.safetensors") && err.contains("no-such-architecture"),
        "{err}"
    );
    let err = failed(
        &xtask()
            .args(["eval-completion", "--data"])
            .arg(dataset())
            .arg("--checkpoint")
            .arg(&foreign)
            .output()
            .unwrap(),
    );
    assert!(err.contains("foreign.safetensors"), "{err}");

    // Another version of the network: a header describing 4 surfaces over 2-surface tensors.
    let other_run = dir.path().join("other");
    ok(&train(&other_run, &["--max-steps", "1", "--surfaces", "4"]));
    let other_bytes = std::fs::read(other_run.join("checkpoint.safetensors")).unwrap();
    let m = u64::from_le_bytes(other_bytes[..8].try_into().unwrap()) as usize;
    let other_header: serde_json::Value = serde_json::from_slice(&other_bytes[8..8 + m]).unwrap();
    let four = other_header["__metadata__"]["transsc.config"]
        .as_str()
        .unwrap()
        .to_string();
    let mismatched = dir.path().join("mismatched.safetensors");
    std::fs::write(&mismatched, with_config(&bytes, &four)).unwrap();
    let err = failed(&complete(&mismatched, &input));
    assert!(
        err.contains("mismatched.safetensors") && err.contains("tensors"),
        "{err}"
    );

    // A non-finite point (as plyfile writes `nan`): dropped and counted, not a parse error.
    let nan = dir.path().join("nan.ply");
    write_ascii_ply(&nan, &points, Some(3));
    let run = complete(&ckpt, &nan);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(
        err.contains("nan.ply") && err.contains("dropped 1 points with a NaN"),
        "{err}"
    );

    // A cloud with no extent.
    let flat = dir.path().join("point.ply");
    write_ascii_ply(&flat, &[[0.1, 0.2, 0.3]; 4], None);
    let err = failed(&complete(&ckpt, &flat));
    assert!(err.contains("point.ply"), "{err}");
}

#[test]
fn a_diverging_run_names_the_step_and_parameter_and_stops() {
    let dir = tempfile::tempdir().unwrap();
    let config = std::fs::read_to_string(tiny_config())
        .unwrap()
        .replace("lr = 1e-3", "lr = 1e38");
    let config_path = dir.path().join("diverge.toml");
    std::fs::write(&config_path, config).unwrap();
    let run = dir.path().join("run");
    let out = xtask()
        .arg("train")
        .arg("--data")
        .arg(dataset())
        .arg("--config")
        .arg(&config_path)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    let err = failed(&out);
    assert!(
        err.contains("step 1") && err.contains("non-finite parameter"),
        "{err}"
    );
    assert!(
        !run.join("checkpoint.safetensors").exists(),
        "a broken network was saved"
    );
}

#[test]
fn config_errors_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let err = failed(&train(&run, &["--encoder", "no-such-encoder"]));
    assert!(err.contains("model.encoder"), "{err}");
    let err = failed(&train(&run, &["--surfaces", "5"]));
    assert!(
        err.contains("surfaces") || err.contains("output_points"),
        "{err}"
    );
    let text = std::fs::read_to_string(tiny_config()).unwrap() + "\nunknown_key = 1\n";
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let out = xtask()
        .arg("train")
        .arg("--data")
        .arg(dataset())
        .arg("--config")
        .arg(&path)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    let err = failed(&out);
    assert!(
        err.contains("bad.toml") && err.contains("unknown_key"),
        "{err}"
    );
}
