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

    let again = xtask()
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("1 already complete"));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), first);
    // --json: one object whose counts agree with the manifest.
    let summary: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(summary["samples"].as_u64(), Some(samples.len() as u64));
    assert_eq!(
        (
            summary["samples_built"].as_u64(),
            summary["shards"].as_u64()
        ),
        (Some(0), Some(1))
    );
    assert_eq!(summary["shards_already_complete"], 1);
    assert_eq!(
        std::path::PathBuf::from(summary["manifest"].as_str().unwrap()),
        out.join("manifest.json")
    );
    assert_eq!(summary["skipped"]["count"], 0);
    assert_eq!(summary["rejected"], manifest["rejected"]);
    assert!(summary["seconds"].as_f64().is_some_and(|s| s >= 0.0));
    assert_eq!(summary["shards_repaired"], serde_json::json!([]));

    // The same folder with another seed: refused by name with both values, nothing touched
    // (it used to say "1 already complete" and keep seed 0's shards under a seed-5 manifest).
    let other = xtask()
        .args(args)
        .args(["--seed", "5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(
        err.contains("--seed 0")
            && err.contains("this run has --seed 5")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), first);
    // --force rebuilds it as seed 5.
    let forced = xtask()
        .args(args)
        .args(["--seed", "5", "--force", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["seed"], 5);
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

fn run_ok(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn pieces_built_apart_merge_into_the_one_shot_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "build-dataset",
        "--procedural",
        "--scenes",
        "3",
        "--frames",
        "1",
        "--frame",
        "camera",
        "--jobs",
        "1",
    ];
    let whole = dir.path().join("whole");
    let run = run_ok(xtask().args(args).arg("--out").arg(&whole));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("pairs/s"), "{stderr}");
    assert!(stderr.contains("peak RSS"), "{stderr}");
    let mut pieces = Vec::new();
    for i in 0..2 {
        let out = dir.path().join(format!("job{i}"));
        let run = run_ok(
            xtask()
                .args(args)
                .args(["--shard-index", &i.to_string(), "--num-shards", "2"])
                .arg("--out")
                .arg(&out),
        );
        let piece = out.join(format!("manifest.piece-{i}-of-2.json"));
        assert_eq!(
            String::from_utf8_lossy(&run.stdout).trim(),
            piece.display().to_string()
        );
        assert!(!out.join("manifest.json").exists());
        pieces.push(out);
    }
    let merged = dir.path().join("merged");
    let run = run_ok(
        xtask()
            .args(["merge-dataset", "--json", "--out"])
            .arg(&merged)
            .args(&pieces),
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(
        (summary["pieces"].as_u64(), summary["shards"].as_u64()),
        (Some(2), Some(3))
    );
    assert!(
        summary["files_copied"].as_u64().is_some_and(|n| n > 0),
        "{summary}"
    );
    assert_eq!(
        summary["manifest"].as_str(),
        merged.join("manifest.json").to_str()
    );
    assert_eq!(
        std::fs::read(merged.join("manifest.json")).unwrap(),
        std::fs::read(whole.join("manifest.json")).unwrap()
    );
    for s in ["0000", "0001", "0002"] {
        for f in [format!("{s}-partial.npy"), format!("{s}.json")] {
            assert_eq!(
                std::fs::read(merged.join("shards").join(&f)).unwrap(),
                std::fs::read(whole.join("shards").join(&f)).unwrap(),
                "{f}"
            );
        }
    }
    // A missing piece is named; an index past the count is refused.
    let run = xtask()
        .args(["merge-dataset", "--out"])
        .arg(dir.path().join("m2"))
        .arg(&pieces[0])
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("manifest.piece-1-of-2.json"));
    let run = xtask()
        .args(args)
        .args(["--shard-index", "2", "--num-shards", "2", "--out"])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("shard-index"));
}

/// A YCB-Video root with one class model (a 3000-point sphere of 5 cm) and
/// scene 0000 frames 1 (a 20×20-pixel patch of the object at 1 m) and 2 (the
/// same, its depth PNG cut short).
fn ycb_root(root: &std::path::Path) {
    use dataset::ycb::{FrameMeta, GrayImage, YCB_VIDEO_CLASSES, YcbFrame};
    let model = root.join("models").join(YCB_VIDEO_CLASSES[0]);
    std::fs::create_dir_all(&model).unwrap();
    let mut xyz = String::new();
    for i in 0..3000 {
        // Fibonacci sphere.
        let y = 1.0 - 2.0 * (i as f64 + 0.5) / 3000.0;
        let r = (1.0 - y * y).sqrt();
        let t = i as f64 * 2.399_963_229_728_653;
        xyz += &format!(
            "{} {} {}\n",
            0.05 * r * t.cos(),
            0.05 * y,
            0.05 * r * t.sin()
        );
    }
    std::fs::write(model.join("points.xyz"), xyz).unwrap();
    let scene = root.join("data/0000");
    std::fs::create_dir_all(&scene).unwrap();
    let (w, h) = (64u32, 48u32);
    let label: Vec<u8> = (0..w * h)
        .map(|i| u8::from((20..40).contains(&(i % w)) && (14..34).contains(&(i / w))))
        .collect();
    let frame = YcbFrame {
        depth: GrayImage {
            width: w,
            height: h,
            data: label
                .iter()
                .map(|&l| if l == 1 { 10000 } else { 0 })
                .collect(),
        },
        label: GrayImage {
            width: w,
            height: h,
            data: label,
        },
        meta: FrameMeta {
            cls_indexes: vec![1],
            poses: vec![[
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 1.0],
            ]],
            intrinsic_matrix: [
                [1066.778, 0.0, 32.0],
                [0.0, 1067.487, 24.0],
                [0.0, 0.0, 1.0],
            ],
            factor_depth: 10000.0,
        },
    };
    for n in [1, 2] {
        frame.write(&scene, n).unwrap();
    }
    let depth = scene.join("000002-depth.png");
    let bytes = std::fs::read(&depth).unwrap();
    std::fs::write(&depth, &bytes[..bytes.len() / 2]).unwrap();
}

#[test]
fn bad_frames_are_summarised_or_fatal_with_strict() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("root");
    ycb_root(&root);
    let args = |out: &str| {
        let mut c = xtask();
        c.args(["build-dataset", "--ycb-video"])
            .arg(&root)
            .args([
                "--scenes", "1", "--every", "1", "--frame", "camera", "--jobs", "1",
            ])
            .arg("--out")
            .arg(dir.path().join(out));
        c
    };
    let run = run_ok(&mut args("lenient"));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("skipped 1 bad inputs (corrupt_image 1)")
            && stderr.contains("scene 0000 frame 000002")
            && stderr.contains("000002-depth.png"),
        "{stderr}"
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("lenient/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["samples"].as_array().unwrap().len(), 1);
    assert_eq!(manifest["skipped"][0]["kind"], "corrupt_image");
    assert_eq!(manifest["skipped"][0]["frame"], 2);

    let run = args("strict").arg("--strict").output().unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("000002-depth.png"), "{stderr}");
    assert!(!dir.path().join("strict/manifest.json").exists());
}

/// `$TRANSSC_SHARED_DATA/ycb`, or `None` (with a note) outside CI when it is absent.
fn shared_ycb_models() -> Option<std::path::PathBuf> {
    let root = std::env::var_os("TRANSSC_SHARED_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
        });
    let dir = root.join("ycb");
    if dir.is_dir() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!("CI is set but {} does not exist", dir.display());
    } else {
        eprintln!("skipping: {} not found", dir.display());
        None
    }
}

#[test]
fn real_ycb_meshes_build_a_dataset_restricted_with_objects() {
    let Some(models) = shared_ycb_models() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let chosen = ["004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle"];
    run_ok(
        xtask()
            .args(["build-dataset", "--models"])
            .arg(&models)
            .args(["--objects", &chosen.join(",")])
            .args([
                "--scenes", "1", "--frames", "5", "--every", "5", "--jobs", "1",
            ])
            .args(["--frame", "canonical", "--out"])
            .arg(&out),
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["source"], "models");
    let samples = manifest["samples"].as_array().unwrap();
    assert!(
        !samples.is_empty(),
        "no pair from three settled YCB objects"
    );
    for s in samples {
        let object = s["object"].as_str().unwrap();
        assert!(chosen.contains(&object), "{object} was not asked for");
        // Class index = 1 + position among the sorted model directories.
        let mut names: Vec<String> = std::fs::read_dir(&models)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let expected = names.iter().position(|n| n == object).unwrap() + 1;
        assert_eq!(s["class_index"], expected as u64);
    }

    // An unknown name is refused with the choices listed.
    let run = xtask()
        .args(["build-dataset", "--models"])
        .arg(&models)
        .args(["--objects", "teapot", "--scenes", "1", "--out"])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("teapot") && err.contains("004_sugar_box"),
        "{err}"
    );
}

/// A BOP dataset root: `split/000001` with images 0 and 4 showing one 6 cm
/// cube (obj_id 3) 0.5 m in front of the camera, and `models/obj_000003.ply`
/// (BOP's layout, so `--bop root/split` finds `root/models` by default).
fn bop_root(root: &std::path::Path) -> std::path::PathBuf {
    use dataset::bop::{BopCamera, BopFrame, BopGtInfo, BopInstance, write_bop_models};
    use dataset::synthetic::{LabeledMesh, render_labeled};
    use dataset::ycb::{GrayImage, isometry_to_pose};
    use nalgebra::{Isometry3, Point3, Vector3};
    // The mixed split, as the cube these renders were first made with.
    let h = Point3::new(0.03f32, 0.03, 0.03);
    let cube = cloud::TriangleMesh::axis_aligned_box(-h, h, cloud::FaceDiagonal::Mixed).unwrap();
    let camera = cloud::camera::PinholeCamera {
        fx: 200.0,
        fy: 200.0,
        cx: 79.5,
        cy: 59.5,
        width: 160,
        height: 120,
    };
    let frames: Vec<BopFrame> = [(0u32, 0.3f32), (4, -0.4)]
        .into_iter()
        .map(|(image_id, angle)| {
            let pose = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::new(angle, 0.5, 0.1));
            let view = render_labeled(
                &[LabeledMesh {
                    mesh: &cube,
                    world_from_object: pose,
                    label: 1,
                }],
                &camera,
                &Isometry3::identity(),
            )
            .unwrap();
            let visible = view.label_count(1) as u64;
            BopFrame {
                image_id,
                camera: BopCamera {
                    cam_k: [[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]],
                    depth_scale: 0.1,
                    camera_from_world: None,
                },
                depth: GrayImage {
                    width: 160,
                    height: 120,
                    data: view
                        .depth_m
                        .iter()
                        .map(|&d| (d as f64 * 10_000.0).round() as u16)
                        .collect(),
                },
                instances: vec![BopInstance {
                    obj_id: 3,
                    camera_from_object: isometry_to_pose(&pose),
                    info: Some(BopGtInfo {
                        bbox_obj: [0, 0, 1, 1],
                        bbox_visib: [0, 0, 1, 1],
                        px_count_all: 2 * visible,
                        px_count_valid: visible,
                        px_count_visib: visible,
                        visib_fract: 0.5,
                    }),
                    mask_visib: Some(GrayImage {
                        width: 160,
                        height: 120,
                        data: view.label.iter().map(|&l| l * 255).collect(),
                    }),
                }],
            }
        })
        .collect();
    let split = root.join("split");
    dataset::bop::write_scene(&split.join("000001"), &frames).unwrap();
    write_bop_models(&root.join("models"), &[(3, &cube)]).unwrap();
    split
}

#[test]
fn build_dataset_reads_a_bop_split() {
    let dir = tempfile::tempdir().unwrap();
    let split = bop_root(&dir.path().join("bop"));
    let args = |out: &str| {
        let mut c = xtask();
        c.args(["build-dataset", "--bop"])
            .arg(&split)
            .args([
                "--scenes", "1", "--every", "1", "--frame", "camera", "--jobs", "1",
            ])
            .arg("--out")
            .arg(dir.path().join(out));
        c
    };
    run_ok(&mut args("default"));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("default/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["source"], "bop");
    let samples = manifest["samples"].as_array().unwrap();
    let got: Vec<(u64, &str, u64, f64)> = samples
        .iter()
        .map(|s| {
            (
                s["frame"].as_u64().unwrap(),
                s["object"].as_str().unwrap(),
                s["class_index"].as_u64().unwrap(),
                s["visible_fraction"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![(0, "obj_000003", 3, 0.5), (4, "obj_000003", 3, 0.5)]
    );

    // --bop-models names the models directory; the same models give the same bytes.
    let moved = dir.path().join("elsewhere");
    std::fs::rename(dir.path().join("bop/models"), &moved).unwrap();
    let run = args("missing").output().unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("models_info.json"));
    run_ok(args("explicit").arg("--bop-models").arg(&moved));
    assert_eq!(
        std::fs::read(dir.path().join("explicit/manifest.json")).unwrap(),
        std::fs::read(dir.path().join("default/manifest.json")).unwrap()
    );
}
