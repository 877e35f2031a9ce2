//! `cargo xtask build-dataset` as a user runs it: the manifest's documented
//! keys, resumption, and refusal of bad flags.

use std::process::Command;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

#[test]
fn build_dataset_writes_the_manifest_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let args = [
        "build-dataset",
        "--procedural",
        "--scenes",
        "1",
        "--frames",
        "1",
        "--frame",
        "camera",
        "--jobs",
        "1",
    ];
    let run = xtask().args(args).arg("--out").arg(&out).output().unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let first = std::fs::read(out.join("manifest.json")).unwrap();
    let manifest: serde_json::Value = serde_json::from_slice(&first).unwrap();
    let samples = manifest["samples"].as_array().unwrap();
    assert!(!samples.is_empty());
    for s in samples {
        for key in ["object", "split", "scene", "frame", "shard", "index"] {
            assert!(!s[key].is_null(), "sample lacks {key}: {s}");
        }
        assert_eq!(s["frame_variant"], "camera");
        assert_eq!(s["frame"], 1);
    }

    let again = xtask().args(args).arg("--out").arg(&out).output().unwrap();
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("1 already complete"));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), first);
}

#[test]
fn build_dataset_refuses_bad_flags() {
    let dir = tempfile::tempdir().unwrap();
    let run = xtask()
        .args(["build-dataset", "--procedural", "--scenes", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("scenes"));
    // Without a source the command does not start.
    let run = xtask()
        .args(["build-dataset", "--scenes", "1", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!run.status.success());
    // Two sources at once are refused.
    let run = xtask()
        .args([
            "build-dataset",
            "--procedural",
            "--ycb-video",
            "x",
            "--scenes",
            "1",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("cannot be used with"));
    // A YCB-Video root without scenes names what is missing.
    let run = xtask()
        .args(["build-dataset", "--ycb-video"])
        .arg(dir.path())
        .args(["--scenes", "1", "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("data"));
}
