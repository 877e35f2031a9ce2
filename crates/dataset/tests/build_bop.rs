//! Building a dataset from a BOP split: the samples and arrays are exactly
//! what `extract_bop_pairs` gives on each chosen image, a corrupt mask is
//! skipped and counted (or fatal with `Strict`), and a killed build resumes
//! byte-identically.

mod bop_fixture;
mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bop_fixture::{fixture, meshes, pose, render_frame};
use common::snapshot;
use dataset::bop::{BopScene, extract_bop_pairs, load_bop_models, mask_visib_path, write_scene};
use dataset::build::{BuildConfig, BuildOptions, Source, build_dataset, build_dataset_with};
use dataset::pairs::{PairConfig, PairFrame};
use dataset::skips::{SkipKind, SkipPolicy};
use dataset::synthetic::{SceneConfig, SensorModel};
use nalgebra::Vector3;

const POINTS: usize = 256;

/// `root/test/{000001,000002,000003}` and `root/models` (objects 1 and 2).
/// Scene 000002 has images 2, 3, 5; 000003 exists to check that only the
/// first `scenes` are used.
fn bop_root(root: &Path) -> PathBuf {
    let (cube, slab) = meshes();
    let split = root.join("test");
    write_scene(&split.join("000001"), &fixture(&cube, &slab)).unwrap();
    let second = [
        render_frame(
            2,
            &[
                (2, &slab, pose(-0.05, 0.0, 0.6, Vector3::new(0.2, 0.1, 0.3))),
                (1, &cube, pose(0.1, 0.04, 0.7, Vector3::new(0.5, 0.0, 0.2))),
            ],
        ),
        render_frame(
            3,
            &[(1, &cube, pose(0.0, 0.0, 0.5, Vector3::new(0.1, 0.6, 0.0)))],
        ),
        render_frame(
            5,
            &[
                (1, &cube, pose(-0.1, 0.03, 0.6, Vector3::new(0.0, 0.3, 0.9))),
                (
                    2,
                    &slab,
                    pose(0.08, -0.03, 0.65, Vector3::new(0.7, 0.2, 0.0)),
                ),
            ],
        ),
    ];
    write_scene(&split.join("000002"), &second).unwrap();
    write_scene(&split.join("000003"), &second[..1]).unwrap();
    dataset::bop::write_bop_models(&root.join("models"), &[(1, &cube), (2, &slab)]).unwrap();
    split
}

fn config(split: &Path, out: &Path, every: u32) -> BuildConfig {
    BuildConfig {
        out: out.to_path_buf(),
        source: Source::Bop {
            split_dir: split.to_path_buf(),
            models_dir: split.join("../models"),
        },
        scenes: 2,
        every,
        variants: vec![PairFrame::Canonical, PairFrame::Camera],
        seed: 11,
        pair: PairConfig {
            points: POINTS,
            ..PairConfig::default()
        },
        scene: SceneConfig::default(),
        sensor: SensorModel::default(),
        objects: Vec::new(),
        jobs: 2,
    }
}

/// One expected sample: its record fields and its two arrays.
#[derive(Debug, PartialEq)]
struct Expected {
    scene: String,
    frame: u64,
    object: String,
    class_index: u64,
    variant: String,
    visible_fraction: f64,
    seed: u64,
    mask_pixels: u64,
    partial: Vec<f32>,
    complete: Vec<f32>,
}

/// The pairs of `images` per scene straight from `extract_bop_pairs`.
fn direct(split: &Path, c: &BuildConfig, images: &[(&str, &[u32])]) -> Vec<Expected> {
    let (library, _) = load_bop_models(&split.join("../models"), POINTS, c.seed).unwrap();
    let mut out = Vec::new();
    for (scene, ids) in images {
        let s = BopScene::open(&split.join(scene)).unwrap();
        for &id in *ids {
            let frame = s.read_frame(id).unwrap();
            let ex =
                extract_bop_pairs(&frame, &library, &c.pair, &c.variants, scene, c.seed).unwrap();
            assert!(ex.skipped.is_empty(), "{:?}", ex.skipped);
            for b in ex.samples {
                let flat = |p: &[nalgebra::Point3<f32>]| -> Vec<f32> {
                    p.iter().flat_map(|q| [q.x, q.y, q.z]).collect()
                };
                out.push(Expected {
                    scene: scene.to_string(),
                    frame: id as u64,
                    object: b.sample.object.clone(),
                    class_index: b.sample.class_index as u64,
                    variant: b.sample.frame.name().to_string(),
                    visible_fraction: b.visib_fract.unwrap(),
                    seed: b.sample.seed,
                    mask_pixels: b.sample.mask_pixels as u64,
                    partial: flat(&b.sample.partial),
                    complete: flat(&b.sample.complete),
                });
            }
        }
    }
    out
}

fn read_npy(path: &Path) -> Vec<f32> {
    let file = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    file.into_vec::<f32>().unwrap()
}

fn manifest_of(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// The built samples in manifest order, arrays read from the shards.
fn built(out: &Path) -> Vec<Expected> {
    let manifest = manifest_of(out);
    let n = POINTS * 3;
    let mut arrays = BTreeMap::new();
    let mut out_samples = Vec::new();
    for s in manifest["samples"].as_array().unwrap() {
        let shard = s["shard"].as_str().unwrap().to_string();
        let (partial, complete) = arrays
            .entry(shard.clone())
            .or_insert_with(|| {
                (
                    read_npy(&out.join(format!("shards/{shard}-partial.npy"))),
                    read_npy(&out.join(format!("shards/{shard}-complete.npy"))),
                )
            })
            .clone();
        let i = s["index"].as_u64().unwrap() as usize;
        out_samples.push(Expected {
            scene: s["scene"].as_str().unwrap().to_string(),
            frame: s["frame"].as_u64().unwrap(),
            object: s["object"].as_str().unwrap().to_string(),
            class_index: s["class_index"].as_u64().unwrap(),
            variant: s["frame_variant"].as_str().unwrap().to_string(),
            visible_fraction: s["visible_fraction"].as_f64().unwrap(),
            seed: s["seed"].as_u64().unwrap(),
            mask_pixels: s["mask_pixels"].as_u64().unwrap(),
            partial: partial[i * n..(i + 1) * n].to_vec(),
            complete: complete[i * n..(i + 1) * n].to_vec(),
        });
    }
    out_samples
}

#[test]
fn a_bop_split_builds_the_pairs_extract_bop_pairs_gives() {
    let root = tempfile::tempdir().unwrap();
    let split = bop_root(root.path());
    let out = tempfile::tempdir().unwrap();
    let c = config(&split, out.path(), 1);
    let report = build_dataset(&c, &|| {}).unwrap();
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let expected = direct(&split, &c, &[("000001", &[0, 7]), ("000002", &[2, 3, 5])]);
    // 2 + 3 + 2 + 1 + 2 instances, two variants each.
    assert_eq!(expected.len(), 20);
    assert_eq!(report.samples, expected.len());
    assert_eq!(built(out.path()), expected);
    let manifest = manifest_of(out.path());
    assert_eq!(manifest["source"], "bop");
    assert!(manifest["frames_per_scene"].is_null());
    let mut scenes: Vec<&str> = manifest["train_scenes"]
        .as_array()
        .unwrap()
        .iter()
        .chain(manifest["test_scenes"].as_array().unwrap())
        .map(|v| v.as_str().unwrap())
        .collect();
    scenes.sort();
    assert_eq!(scenes, ["000001", "000002"]);
    assert!(!out.path().join("frames").exists());

    // --every 2: image ids 0 of 000001 (ids 0, 7) and 2, 5 of 000002.
    let out2 = tempfile::tempdir().unwrap();
    let c2 = config(&split, out2.path(), 2);
    build_dataset(&c2, &|| {}).unwrap();
    let expected2 = direct(&split, &c2, &[("000001", &[0]), ("000002", &[2, 5])]);
    assert_eq!(built(out2.path()), expected2);

    // --objects keeps one object's samples and refuses unknown names.
    let out3 = tempfile::tempdir().unwrap();
    let mut c3 = config(&split, out3.path(), 1);
    c3.objects = vec!["obj_000002".into()];
    build_dataset(&c3, &|| {}).unwrap();
    let only: Vec<Expected> = expected
        .into_iter()
        .filter(|e| e.object == "obj_000002")
        .collect();
    assert!(only.iter().all(|e| e.class_index == 2));
    assert_eq!(built(out3.path()), only);
    c3.objects = vec!["obj_000009".into()];
    let e = build_dataset(&c3, &|| {}).unwrap_err().to_string();
    assert!(e.contains("obj_000009") && e.contains("obj_000001"), "{e}");

    // Killed build: the manifest and one shard record never got written.
    let full = snapshot(out.path());
    std::fs::remove_file(out.path().join("manifest.json")).unwrap();
    std::fs::remove_file(out.path().join("shards/000002.json")).unwrap();
    let report = build_dataset(&c, &|| {}).unwrap();
    assert_eq!((report.shards_built, report.shards_skipped), (1, 1));
    assert_eq!(snapshot(out.path()), full);

    // More scenes than the split holds names the directory.
    let mut c4 = config(&split, out.path(), 1);
    c4.scenes = 4;
    let e = build_dataset(&c4, &|| {}).unwrap_err().to_string();
    assert!(e.contains("scene directories"), "{e}");
}

#[test]
fn a_corrupt_bop_mask_is_skipped_and_counted_or_fatal_with_strict() {
    let root = tempfile::tempdir().unwrap();
    let split = bop_root(root.path());
    let mask = mask_visib_path(&split.join("000002"), 3, 0);
    std::fs::write(&mask, b"\x89PNG\r\n\x1a\n not really").unwrap();
    let out = tempfile::tempdir().unwrap();
    let c = config(&split, out.path(), 1);
    let report = build_dataset(&c, &|| {}).unwrap();
    assert_eq!(report.skipped.len(), 1);
    let skip = &report.skipped[0];
    assert_eq!(skip.kind, SkipKind::CorruptImage);
    assert_eq!(
        (skip.scene.as_deref(), skip.frame),
        (Some("000002"), Some(3))
    );
    assert_eq!(Path::new(&skip.file), mask);
    let manifest = manifest_of(out.path());
    assert_eq!(manifest["skipped"][0]["kind"], "corrupt_image");
    // Everything but image 3 of 000002 is still there.
    let expected = direct(&split, &c, &[("000001", &[0, 7]), ("000002", &[2, 5])]);
    assert_eq!(built(out.path()), expected);

    let strict = BuildOptions {
        skip_policy: SkipPolicy::Strict,
        ..BuildOptions::default()
    };
    let fresh = tempfile::tempdir().unwrap();
    let e = build_dataset_with(&config(&split, fresh.path(), 1), &strict, &|| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("000003_000000.png"), "{e}");
    assert!(!fresh.path().join("manifest.json").exists());

    // A missing mask and a scene whose scene_gt.json does not parse.
    std::fs::remove_file(&mask).unwrap();
    std::fs::write(split.join("000001/scene_gt.json"), "{\"0\": [").unwrap();
    let out = tempfile::tempdir().unwrap();
    let report = build_dataset(&config(&split, out.path(), 1), &|| {}).unwrap();
    let got: Vec<(Option<&str>, Option<u32>, SkipKind)> = report
        .skipped
        .iter()
        .map(|s| (s.scene.as_deref(), s.frame, s.kind))
        .collect();
    assert_eq!(
        got,
        vec![
            (Some("000001"), None, SkipKind::BadField),
            (Some("000002"), Some(3), SkipKind::MissingFile),
        ]
    );
    assert_eq!(report.samples, expected.len() - 10);
}
