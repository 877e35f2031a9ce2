//! Building a dataset directory: manifest contents, shards matching it, splits
//! by scene, independence of the job count, and byte-identical resumption;
//! and a build from the two real YCB-Video frames.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use dataset::build::{BuildConfig, Source, build_dataset};
use dataset::pairs::{PairConfig, PairFrame};
use dataset::synthetic::{SceneConfig, SensorModel};

fn config(out: &Path, jobs: usize) -> BuildConfig {
    BuildConfig {
        out: out.to_path_buf(),
        source: Source::Procedural,
        scenes: 5,
        every: 5,
        variants: vec![PairFrame::Canonical, PairFrame::Camera],
        seed: 3,
        pair: PairConfig::default(),
        scene: SceneConfig {
            frames: 6,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        jobs,
    }
}

/// Asserts two snapshots are equal, naming the files that differ.
fn assert_same(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) {
    let names: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let differ: Vec<&&String> = names.iter().filter(|n| a.get(**n) != b.get(**n)).collect();
    assert!(differ.is_empty(), "files differ: {differ:?}");
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn read_npy(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let file = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    let shape = file.shape().to_vec();
    (shape, file.into_vec::<f32>().unwrap())
}

#[test]
fn build_writes_a_consistent_manifest_and_resumes_byte_identically() {
    let a = tempfile::tempdir().unwrap();
    let report = build_dataset(&config(a.path(), 1), &|| {}).unwrap();
    assert_eq!(report.shards_built, 5);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("manifest.json")).unwrap()).unwrap();
    let samples = manifest["samples"].as_array().unwrap();
    assert_eq!(samples.len(), report.samples);
    assert!(samples.len() >= 10, "{} samples", samples.len());

    // Splits: 4 train and 1 test scene, every sample's split is its scene's.
    let train: Vec<&str> = manifest["train_scenes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let test: Vec<&str> = manifest["test_scenes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!((train.len(), test.len()), (4, 1));
    for s in samples {
        for key in [
            "object",
            "split",
            "scene",
            "frame",
            "shard",
            "index",
            "scale",
            "visible_fraction",
            "seed",
        ] {
            assert!(!s[key].is_null(), "sample lacks {key}: {s}");
        }
        let scene = s["scene"].as_str().unwrap();
        let expected = if train.contains(&scene) {
            "train"
        } else {
            "test"
        };
        assert_eq!(s["split"], expected);
        let v = s["visible_fraction"].as_f64().unwrap();
        assert!(v > 0.0 && v <= 1.0, "{v}");
        assert!([1, 6].contains(&s["frame"].as_u64().unwrap()));
    }

    // Shard arrays hold one row per record; the stored GT is in the unit ball
    // and undoing the stored normalisation of a camera-variant GT gives points
    // in front of the camera.
    for shard in manifest["shards"].as_array().unwrap() {
        let shard = shard.as_str().unwrap();
        let rows: Vec<&serde_json::Value> =
            samples.iter().filter(|s| s["shard"] == shard).collect();
        let (shape, partial) = read_npy(&a.path().join(format!("shards/{shard}-partial.npy")));
        let (cshape, complete) = read_npy(&a.path().join(format!("shards/{shard}-complete.npy")));
        assert_eq!(shape, vec![rows.len() as u64, 2048, 3]);
        assert_eq!(cshape, shape);
        assert!(partial.iter().all(|x| x.is_finite()));
        for r in &rows {
            let i = r["index"].as_u64().unwrap() as usize;
            let gt = &complete[i * 2048 * 3..(i + 1) * 2048 * 3];
            let max = gt
                .chunks(3)
                .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
                .fold(0.0, f32::max);
            assert!((max - 1.0).abs() < 1e-5);
            if r["frame_variant"] == "camera" {
                let scale = r["scale"].as_f64().unwrap() as f32;
                let cz = r["center"][2].as_f64().unwrap() as f32;
                assert!(gt.chunks(3).all(|p| p[2] * scale + cz > 0.2));
            }
        }
    }

    // More jobs, same bytes.
    let b = tempfile::tempdir().unwrap();
    build_dataset(&config(b.path(), 2), &|| {}).unwrap();
    let full = snapshot(a.path());
    assert_same(&snapshot(b.path()), &full);

    // Interrupted build: the manifest and the last two shards never got
    // written (one half-way: a truncated array, no record; one with only an
    // array). Resuming skips the three complete shards and ends with the
    // same bytes.
    std::fs::remove_file(b.path().join("manifest.json")).unwrap();
    for s in ["0003", "0004"] {
        std::fs::remove_file(b.path().join(format!("shards/{s}.json"))).unwrap();
    }
    std::fs::remove_file(b.path().join("shards/0004-partial.npy")).unwrap();
    std::fs::write(b.path().join("shards/0003-partial.npy"), b"truncated").unwrap();
    let report = build_dataset(&config(b.path(), 2), &|| {}).unwrap();
    assert_eq!((report.shards_built, report.shards_skipped), (2, 3));
    assert_same(&snapshot(b.path()), &full);
}

#[test]
fn bad_build_parameters_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path(), 1);
    c.every = 0;
    assert!(build_dataset(&c, &|| {}).is_err());
    let mut c = config(dir.path(), 1);
    c.variants.clear();
    assert!(build_dataset(&c, &|| {}).is_err());
}

#[test]
fn build_from_real_ycb_video_frames() {
    let (Some(data), Some(models)) = (
        common::shared_data("formats/ycb_video/data"),
        common::shared_data("formats/ycb_video/models"),
    ) else {
        return;
    };
    // A YCB-Video root whose scene 0000 holds the shared frames 000001/000002.
    let root = tempfile::tempdir().unwrap();
    std::fs::create_dir(root.path().join("data")).unwrap();
    std::os::unix::fs::symlink(&data, root.path().join("data/0000")).unwrap();
    std::os::unix::fs::symlink(&models, root.path().join("models")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut c = config(out.path(), 1);
    c.source = Source::YcbVideo {
        root: root.path().to_path_buf(),
    };
    c.scenes = 1;
    c.every = 1;
    c.variants = vec![PairFrame::Canonical];
    let report = build_dataset(&c, &|| {}).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["source"], "ycb_video");
    let samples = manifest["samples"].as_array().unwrap();
    assert_eq!(samples.len(), report.samples);
    // Frame 1 shows 3 classes, frame 2 four; the shared models cover 5 of those 7.
    assert!(samples.len() >= 5, "{}", samples.len());
    let frames: std::collections::BTreeSet<u64> = samples
        .iter()
        .map(|s| s["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, [1, 2].into_iter().collect());
    assert!(
        samples
            .iter()
            .all(|s| s["visible_fraction"].is_null() && s["scene"] == "0000")
    );
    assert!(!out.path().join("frames").exists());
    // --every 5 keeps frame 1 only (frames 1, 6, 11, ...).
    let out5 = tempfile::tempdir().unwrap();
    c.out = out5.path().to_path_buf();
    c.every = 5;
    build_dataset(&c, &|| {}).unwrap();
    let m5: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out5.path().join("manifest.json")).unwrap()).unwrap();
    assert!(
        m5["samples"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["frame"] == 1)
    );
    // Asking for more scenes than exist names the directory.
    c.scenes = 2;
    let err = build_dataset(&c, &|| {}).unwrap_err();
    assert!(err.to_string().contains("scene directories"), "{err}");
}
