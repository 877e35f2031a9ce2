//! `cargo xtask train`, `eval-completion` and `complete` as a user runs them, on a tiny
//! procedural dataset built once per test binary and `configs/tiny.toml`: the log and
//! checkpoint, bit-identical resumption, the JSON shape, the metres round trip, and clear
//! errors for bad checkpoints and clouds.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

fn tiny_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/tiny.toml")
}

/// Three procedural scenes of one frame: two train scenes, one test scene.
fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = xtask()
            .args([
                "build-dataset",
                "--procedural",
                "--scenes",
                "3",
                "--frames",
                "1",
            ])
            .args(["--frame", "camera", "--jobs", "2", "--out"])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    })
    .path()
}

fn manifest() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dataset().join("manifest.json")).unwrap()).unwrap()
}

fn train(out: &Path, extra: &[&str]) -> Output {
    xtask()
        .arg("train")
        .arg("--data")
        .arg(dataset())
        .arg("--config")
        .arg(tiny_config())
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn failed(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure, got success");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn step_lines(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("loss").is_some())
        .collect()
}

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

/// A test partial cloud of the dataset in metres (stored · scale + center).
fn partial_in_metres() -> (Vec<[f32; 3]>, [f32; 3], f32) {
    let m = manifest();
    let s = m["samples"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["split"] == "test")
        .unwrap()
        .clone();
    let path = dataset().join(format!(
        "shards/{}-partial.npy",
        s["shard"].as_str().unwrap()
    ));
    let bytes = std::fs::read(path).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let points = m["points"].as_u64().unwrap() as usize;
    let row = s["index"].as_u64().unwrap() as usize;
    let start = 10 + header_len + row * points * 12;
    let scale = s["scale"].as_f64().unwrap() as f32;
    let c: Vec<f32> = (0..3)
        .map(|k| s["center"][k].as_f64().unwrap() as f32)
        .collect();
    let pts = bytes[start..start + points * 12]
        .chunks_exact(12)
        .map(|b| {
            let f = |k: usize| f32::from_le_bytes(b[k * 4..k * 4 + 4].try_into().unwrap());
            [
                f(0) * scale + c[0],
                f(1) * scale + c[1],
                f(2) * scale + c[2],
            ]
        })
        .collect();
    (pts, [c[0], c[1], c[2]], scale)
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

/// tiny.toml with `extra` lines added to its `[optimizer]` section.
/// The `__metadata__` map of a safetensors file's header.
fn safetensors_metadata(path: &Path) -> HashMap<String, String> {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    serde_json::from_value(header["__metadata__"].clone()).unwrap()
}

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
