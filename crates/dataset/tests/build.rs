//! Building a dataset directory: manifest contents, shards matching it, splits
//! by scene, independence of the job count, and byte-identical resumption;
//! and a build from the two real YCB-Video frames.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::snapshot;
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
        objects: Vec::new(),
        jobs,
    }
}

/// Asserts two snapshots are equal, naming the files that differ.
fn assert_same(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) {
    let names: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let differ: Vec<&&String> = names.iter().filter(|n| a.get(**n) != b.get(**n)).collect();
    assert!(differ.is_empty(), "files differ: {differ:?}");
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
    assert!(matches!(
        build_dataset(&c, &|| {}),
        Err(dataset::DatasetError::InvalidParameter { .. })
    ));
    let mut c = config(dir.path(), 1);
    c.variants.clear();
    assert!(matches!(
        build_dataset(&c, &|| {}),
        Err(dataset::DatasetError::InvalidParameter { .. })
    ));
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
    // Resuming with other parameters is refused, naming the field and both values.
    c.every = 1;
    let err = build_dataset(&c, &|| {}).unwrap_err().to_string();
    assert!(
        err.contains("every = 5")
            && err.contains("this run has every = 1")
            && err.contains("(`force`)"),
        "{err}"
    );
    // Asking for more scenes than exist names the directory.
    let out2 = tempfile::tempdir().unwrap();
    c.out = out2.path().to_path_buf();
    c.scenes = 2;
    let err = build_dataset(&c, &|| {}).unwrap_err();
    assert!(err.to_string().contains("scene directories"), "{err}");
}

/// YCB-Video's camera at a quarter of its resolution: the same views with
/// 16× fewer pixels, which keeps the bad-input and piece tests fast.
fn quarter_camera() -> cloud::camera::PinholeCamera {
    let c = cloud::camera::PinholeCamera::ycb_video();
    cloud::camera::PinholeCamera {
        fx: c.fx / 4.0,
        fy: c.fy / 4.0,
        cx: c.cx / 4.0,
        cy: c.cy / 4.0,
        width: c.width / 4,
        height: c.height / 4,
    }
}

/// A YCB-Video root rendered from procedural scenes: `data/0000` and
/// `data/0001` with frames 1..=4 each, and a `points.xyz` model per class
/// (surface samples of the procedural meshes, named as YCB-Video classes).
fn ycb_video_root(root: &Path) {
    use dataset::synthetic::generate_scene;
    use dataset::ycb::YCB_VIDEO_CLASSES;
    let scene_config = SceneConfig {
        frames: 4,
        objects: (3, 3),
        camera: quarter_camera(),
        ..SceneConfig::default()
    };
    for (s, name) in ["0000", "0001"].into_iter().enumerate() {
        let scene = generate_scene(&scene_config, 100 + s as u64).unwrap();
        let dir = root.join("data").join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for i in 0..4 {
            let frame = scene
                .frame(i, &SensorModel::default(), 7 + i as u64)
                .unwrap();
            frame.write(&dir, i as u32 + 1).unwrap();
        }
        for o in &scene.objects {
            let model = root
                .join("models")
                .join(YCB_VIDEO_CLASSES[o.class_index as usize - 1]);
            std::fs::create_dir_all(&model).unwrap();
            let points = cloud::sampling::sample_points_uniformly(&o.mesh, 3000, 1).unwrap();
            cloud::io::write_point_cloud(&model.join("points.xyz"), &points).unwrap();
        }
    }
}

fn ycb_config(root: &Path, out: &Path) -> BuildConfig {
    BuildConfig {
        source: Source::YcbVideo {
            root: root.to_path_buf(),
        },
        scenes: 2,
        every: 1,
        variants: vec![PairFrame::Camera],
        ..config(out, 1)
    }
}

fn manifest_of(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn bad_frames_are_skipped_and_counted_or_fatal_with_strict() {
    use dataset::build::{BuildOptions, build_dataset_with};
    use dataset::skips::{SkipKind, SkipPolicy, count_by_kind};
    use dataset::ycb::{FramePaths, GrayImage, write_u8_png};

    let root = tempfile::tempdir().unwrap();
    ycb_video_root(root.path());
    let good = tempfile::tempdir().unwrap();
    let clean = build_dataset(&ycb_config(root.path(), good.path()), &|| {}).unwrap();
    assert!(clean.skipped.is_empty());
    let clean_manifest = manifest_of(good.path());

    // Scene 0001: frame 2's depth PNG is cut short, frame 3's meta lacks
    // `poses`, frame 4's label image is 10×10.
    let scene = root.path().join("data/0001");
    let depth = FramePaths::new(&scene, 2).depth;
    let bytes = std::fs::read(&depth).unwrap();
    std::fs::write(&depth, &bytes[..bytes.len() / 2]).unwrap();
    let meta_path = FramePaths::new(&scene, 3).meta;
    let meta = dataset::ycb::read_meta(&meta_path).unwrap();
    let mut mat = matrw::MatFile::new();
    let k = &meta.intrinsic_matrix;
    for (name, dims, values) in [
        (
            "cls_indexes",
            vec![meta.cls_indexes.len(), 1],
            meta.cls_indexes
                .iter()
                .map(|&c| c as f64)
                .collect::<Vec<_>>(),
        ),
        (
            "intrinsic_matrix",
            vec![3, 3],
            (0..9).map(|i| k[i % 3][i / 3]).collect(),
        ),
        ("factor_depth", vec![1, 1], vec![meta.factor_depth]),
    ] {
        let array = matrw::NumericArray::new(dims, matrw::MatlabType::F64(values), None).unwrap();
        mat.insert(name, matrw::MatVariable::NumericArray(array));
    }
    matrw::save_matfile_v7(meta_path.to_str().unwrap(), mat, true).unwrap();
    let label = FramePaths::new(&scene, 4).label;
    write_u8_png(
        &label,
        &GrayImage {
            width: 10,
            height: 10,
            data: vec![0; 100],
        },
    )
    .unwrap();

    // Default: the build succeeds without those three frames.
    let out = tempfile::tempdir().unwrap();
    let report = build_dataset(&ycb_config(root.path(), out.path()), &|| {}).unwrap();
    let counts = count_by_kind(&report.skipped);
    assert_eq!(
        counts.into_iter().collect::<Vec<_>>(),
        vec![
            (SkipKind::CorruptImage, 1),
            (SkipKind::MissingField, 1),
            (SkipKind::BadField, 1)
        ]
    );
    let manifest = manifest_of(out.path());
    let skipped = manifest["skipped"].as_array().unwrap();
    let got: Vec<(u64, &str, &str)> = skipped
        .iter()
        .map(|s| {
            assert_eq!(s["scene"], "0001");
            (
                s["frame"].as_u64().unwrap(),
                s["kind"].as_str().unwrap(),
                s["field"].as_str().unwrap_or(""),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            (2, "corrupt_image", ""),
            (3, "missing_field", "poses"),
            (4, "bad_field", "image size")
        ]
    );
    assert!(
        skipped[0]["file"]
            .as_str()
            .unwrap()
            .ends_with("000002-depth.png")
    );
    assert!(
        skipped[1]["file"]
            .as_str()
            .unwrap()
            .ends_with("000003-meta.mat")
    );
    assert!(
        skipped[2]["file"]
            .as_str()
            .unwrap()
            .ends_with("000004-label.png")
    );
    // Exactly the clean build's samples of the intact frames remain.
    let keep = |m: &serde_json::Value| -> Vec<serde_json::Value> {
        m["samples"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["scene"] == "0000" || s["frame"] == 1)
            .map(|s| {
                let mut s = s.clone();
                s["index"] = serde_json::Value::Null;
                s
            })
            .collect()
    };
    let samples = manifest["samples"].as_array().unwrap();
    assert_eq!(keep(&manifest).len(), samples.len());
    assert_eq!(keep(&manifest), keep(&clean_manifest));
    assert_eq!(
        std::fs::read(out.path().join("shards/0000-partial.npy")).unwrap(),
        std::fs::read(good.path().join("shards/0000-partial.npy")).unwrap()
    );

    // --strict: the first bad file is the error; the finished directory
    // is left exactly as it was, and a fresh directory keeps scene 0000.
    let before = snapshot(out.path());
    let strict = BuildOptions {
        skip_policy: SkipPolicy::Strict,
        ..BuildOptions::default()
    };
    let err = build_dataset_with(&ycb_config(root.path(), out.path()), &strict, &|| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("000002-depth.png"), "{err}");
    assert_same(&snapshot(out.path()), &before);
    let fresh = tempfile::tempdir().unwrap();
    assert!(matches!(
        build_dataset_with(&ycb_config(root.path(), fresh.path()), &strict, &|| {}),
        Err(dataset::DatasetError::Png { .. })
    ));
    assert!(!fresh.path().join("manifest.json").exists());
    for f in ["0000.json", "0000-partial.npy", "0000-complete.npy"] {
        assert_eq!(
            std::fs::read(fresh.path().join("shards").join(f)).unwrap(),
            before[&format!("shards/{f}")],
            "{f}"
        );
    }
    assert!(!fresh.path().join("shards/0001.json").exists());

    // Thresholds reject objects without an error: with an unreachable
    // minimum every annotated object of the 5 intact frames is counted.
    let mut c = ycb_config(root.path(), tempfile::tempdir().unwrap().path());
    let rejected_dir = tempfile::tempdir().unwrap();
    c.out = rejected_dir.path().to_path_buf();
    c.pair = PairConfig {
        min_visible_points: usize::MAX,
        ..PairConfig::default()
    };
    let report = build_dataset(&c, &|| {}).unwrap();
    assert_eq!(report.samples, 0);
    assert_eq!(report.skipped.len(), 3);
    let annotated = 4 * 3 + 3;
    assert_eq!(report.rejected.too_few_points, annotated);
    assert_eq!(
        manifest_of(rejected_dir.path())["rejected"]["too_few_points"],
        annotated
    );

    // A model that fails to load is skipped (its objects have no model) or,
    // with --strict, names its file.
    let first_class = clean_manifest["samples"][0]["object"]
        .as_str()
        .unwrap()
        .to_string();
    let model = root
        .path()
        .join("models")
        .join(&first_class)
        .join("points.xyz");
    std::fs::write(&model, "1 2 three\n").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let report = build_dataset(&ycb_config(root.path(), dir.path()), &|| {}).unwrap();
    assert_eq!(report.skipped[0].kind, SkipKind::Model);
    assert!(report.skipped[0].scene.is_none());
    assert!(report.skipped[0].file.ends_with("points.xyz"));
    assert!(report.rejected.no_model >= 1);
    let err = build_dataset_with(&ycb_config(root.path(), dir.path()), &strict, &|| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&first_class) && err.contains("points.xyz"),
        "{err}"
    );
}

/// Copies every file of `from` into `to` (directories created as needed).
fn copy_tree(from: &Path, to: &Path) {
    for (rel, bytes) in snapshot(from) {
        let dest = to.join(rel);
        std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
        std::fs::write(dest, bytes).unwrap();
    }
}

#[test]
fn pieces_of_a_split_build_merge_into_the_one_shot_dataset() {
    use dataset::build::{BuildOptions, Piece, build_dataset_with};
    use dataset::merge::merge_pieces;

    let small = |out: &Path| {
        let mut c = config(out, 2);
        c.scenes = 4;
        c.scene.camera = quarter_camera();
        c
    };
    let whole = tempfile::tempdir().unwrap();
    build_dataset(&small(whole.path()), &|| {}).unwrap();
    let whole_files = snapshot(whole.path());

    // Three pieces, each in its own directory, as node-local cluster jobs.
    let pieces: Vec<tempfile::TempDir> = (0..3).map(|_| tempfile::tempdir().unwrap()).collect();
    for (i, dir) in pieces.iter().enumerate() {
        let options = BuildOptions {
            piece: Some(Piece::new(i, 3).unwrap()),
            ..BuildOptions::default()
        };
        let report = build_dataset_with(&small(dir.path()), &options, &|| {}).unwrap();
        assert_eq!(report.shards_built, [2, 1, 1][i]);
        assert!(!dir.path().join("manifest.json").exists());
        assert!(
            report
                .manifest
                .ends_with(format!("manifest.piece-{i}-of-3.json"))
        );
    }
    let dirs: Vec<std::path::PathBuf> = pieces.iter().map(|d| d.path().to_path_buf()).collect();
    let merged = tempfile::tempdir().unwrap();
    let report = merge_pieces(merged.path(), &dirs).unwrap();
    assert_eq!((report.pieces, report.shards), (3, 4));
    let merged_files = snapshot(merged.path());
    assert_eq!(merged_files["manifest.json"], whole_files["manifest.json"]);
    // Every shard and rendered frame is in place, byte for byte.
    assert_same(&merged_files, &whole_files);

    // All jobs writing to one shared directory: merging it copies nothing.
    let shared = tempfile::tempdir().unwrap();
    for d in &dirs {
        copy_tree(d, shared.path());
    }
    let report = merge_pieces(shared.path(), &[]).unwrap();
    assert_eq!(report.files_copied, 0);
    let mut shared_files = snapshot(shared.path());
    for i in 0..3 {
        shared_files
            .remove(&format!("manifest.piece-{i}-of-3.json"))
            .unwrap();
    }
    assert_same(&shared_files, &whole_files);

    // Pieces that do not form one build are refused before anything is written.
    let err = |dirs: &[std::path::PathBuf]| {
        let out = tempfile::tempdir().unwrap();
        let e = merge_pieces(out.path(), dirs).unwrap_err().to_string();
        assert!(!out.path().join("manifest.json").exists());
        e
    };
    let e = err(&dirs[..2]);
    assert!(e.contains("manifest.piece-2-of-3.json"), "{e}");
    let e = err(&[dirs[0].clone(), dirs[0].clone(), dirs[2].clone()]);
    assert!(e.contains("piece.index") && e.contains("0 again"), "{e}");
    let e = err(&[whole.path().to_path_buf()]);
    assert!(e.contains("manifest.piece-I-of-K.json"), "{e}");
    let edit = |key: &str, value: serde_json::Value| {
        let dir = tempfile::tempdir().unwrap();
        copy_tree(&dirs[1], dir.path());
        let path = dir.path().join("manifest.piece-1-of-3.json");
        let mut m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        m[key] = value;
        std::fs::write(&path, serde_json::to_vec(&m).unwrap()).unwrap();
        let e = err(&[dirs[0].clone(), dir.path().to_path_buf(), dirs[2].clone()]);
        assert!(e.contains("manifest.piece-1-of-3.json"), "{e}");
        e
    };
    let e = edit("seed", 4.into());
    assert!(e.contains("field `seed`: expected 3"), "{e}");
    let e = edit("every", 1.into());
    assert!(e.contains("field `every`"), "{e}");
    let e = edit("shards", serde_json::json!(["0001", "0002"]));
    assert!(e.contains("field `shards`"), "{e}");
    // A bad piece index is a parameter error.
    assert!(matches!(
        Piece::new(3, 3),
        Err(dataset::DatasetError::InvalidParameter { .. })
    ));
}

#[test]
fn off_image_rule_is_recorded_and_refuses_to_resume_a_build_without_it() {
    // Without the rule the records carry no trace of it, spelled as before it existed.
    let plain = tempfile::tempdir().unwrap();
    let base = build_dataset(&config(plain.path(), 2), &|| {}).unwrap();
    let manifest = manifest_of(plain.path());
    assert!(manifest.get("skip_off_image").is_none());
    assert!(manifest["rejected"].get("off_image").is_none());
    let params: serde_json::Value =
        serde_json::from_slice(&std::fs::read(plain.path().join("build-params.json")).unwrap())
            .unwrap();
    assert_eq!(
        params["params"]["pair settings"],
        "PairConfig { points: 2048, outlier_nb_points: 10, outlier_radius_m: 0.01, \
         min_visible_points: 100 }"
    );
    assert!(params["params"].get("--skip-off-image").is_none());

    // With it: recorded, counted, and the kept samples are a subset of the plain build's.
    let ruled = tempfile::tempdir().unwrap();
    let mut c = config(ruled.path(), 2);
    c.pair.skip_off_image = true;
    let report = build_dataset(&c, &|| {}).unwrap();
    let manifest = manifest_of(ruled.path());
    assert_eq!(manifest["skip_off_image"], true);
    let off = report.rejected.off_image;
    assert!(
        off > 0,
        "the 5 procedural scenes have objects cut by the image edge"
    );
    assert_eq!(manifest["rejected"]["off_image"], off);
    // Two variants per object, each object kept or dropped as a whole, and every object
    // counted once: as a pair, too few points, or (first) off the image.
    assert!(report.samples < base.samples);
    assert_eq!(
        report.samples / 2 + report.rejected.too_few_points + off,
        base.samples / 2 + base.rejected.too_few_points
    );
    let key = |s: &serde_json::Value| {
        format!(
            "{}/{}/{}/{}",
            s["scene"], s["frame"], s["object"], s["frame_variant"]
        )
    };
    let all: std::collections::BTreeSet<String> = manifest_of(plain.path())["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(key)
        .collect();
    for s in manifest["samples"].as_array().unwrap() {
        assert!(all.contains(&key(s)), "{}", key(s));
    }
    let params: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ruled.path().join("build-params.json")).unwrap())
            .unwrap();
    assert_eq!(params["params"]["--skip-off-image"], true);

    // Resuming the plain build with the rule is refused, naming it.
    let mut resume = config(plain.path(), 2);
    resume.pair.skip_off_image = true;
    let e = build_dataset(&resume, &|| {}).unwrap_err().to_string();
    assert!(e.contains("skip-off-image"), "{e}");
}
