//! What the `train*` test binaries share: the xtask binary, `configs/tiny.toml`, a tiny
//! procedural dataset built once per binary, and output checks.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

pub fn tiny_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/tiny.toml")
}

/// Three procedural scenes of one frame: two train scenes, one test scene.
pub fn dataset() -> &'static Path {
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

pub fn manifest() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dataset().join("manifest.json")).unwrap()).unwrap()
}

pub fn train(out: &Path, extra: &[&str]) -> Output {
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

pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

pub fn failed(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure, got success");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub fn step_lines(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("loss").is_some())
        .collect()
}

/// A test partial cloud of the dataset in metres (stored · scale + center).
pub fn partial_in_metres() -> (Vec<[f32; 3]>, [f32; 3], f32) {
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

/// The `__metadata__` map of a safetensors file's header.
pub fn safetensors_metadata(path: &Path) -> HashMap<String, String> {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    serde_json::from_value(header["__metadata__"].clone()).unwrap()
}
