//! `grasp-dataset`, `train-grasp` and `grasps` as a user runs them: the JSON interface, the
//! explained empty result, resumption, and errors.

use std::path::Path;
use std::process::{Command, Output};

use cloud::PointCloud;
use cloud::nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A 5 × 7 × 12 cm box's surface, 1 mm-ish grid, resting on z = 0.
fn box_cloud() -> PointCloud {
    let (sx, sy, sz) = (0.05f32, 0.07f32, 0.12f32);
    let mut pts = Vec::new();
    let steps = |len: f32| (len / 0.003).round() as i32;
    for i in 0..=steps(sx) {
        for j in 0..=steps(sy) {
            let (x, y) = (-sx / 2.0 + i as f32 * 0.003, -sy / 2.0 + j as f32 * 0.003);
            pts.push(Point3::new(x, y, 0.0));
            pts.push(Point3::new(x, y, sz));
        }
    }
    for k in 0..=steps(sz) {
        let z = k as f32 * 0.003;
        for i in 0..=steps(sx) {
            let x = -sx / 2.0 + i as f32 * 0.003;
            pts.push(Point3::new(x, -sy / 2.0, z));
            pts.push(Point3::new(x, sy / 2.0, z));
        }
        for j in 0..=steps(sy) {
            let y = -sy / 2.0 + j as f32 * 0.003;
            pts.push(Point3::new(-sx / 2.0, y, z));
            pts.push(Point3::new(sx / 2.0, y, z));
        }
    }
    PointCloud::new(pts)
}

fn write_cloud(dir: &Path, name: &str, c: &PointCloud) -> String {
    let p = dir.join(name);
    cloud::io::write_point_cloud(&p, c).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn grasps_json_ranks_collision_free_grasps_that_span_the_box() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_cloud(dir.path(), "box.ply", &box_cloud());
    let png = dir.path().join("g.png");
    let file = dir.path().join("g.json");
    let out = ok(&xtask(&[
        "grasps",
        "--input",
        &input,
        "--top",
        "8",
        "--json",
        "--png",
        png.to_str().unwrap(),
        "--output",
        file.to_str().unwrap(),
    ]));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert!(
        !grasps.is_empty() && grasps.len() <= 8,
        "{} grasps",
        grasps.len()
    );
    assert!(v["rejected"].is_object());
    let mut last = f64::INFINITY;
    for g in grasps {
        let score = g["score"].as_f64().unwrap();
        assert!(
            (0.0..=1.0).contains(&score) && score <= last,
            "scores sorted, in [0, 1]"
        );
        last = score;
        let width = g["width"].as_f64().unwrap();
        assert!(width > 0.045 && width <= 0.085 + 1e-6, "width {width}");
        let p: Vec<f32> = (0..3)
            .map(|i| g["position"][i].as_f64().unwrap() as f32)
            .collect();
        let q: Vec<f32> = (0..4)
            .map(|i| g["rotation"][i].as_f64().unwrap() as f32)
            .collect();
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
        // The closing region's centre (half a finger depth along the approach) is inside the
        // box's bounds, grown by a finger's reach: the hand holds the box, not the air.
        let centre = Point3::new(p[0], p[1], p[2]) + rot * Vector3::x() * 0.0625;
        assert!(centre.x.abs() < 0.07 && centre.y.abs() < 0.08, "{centre:?}");
        assert!((-0.01..0.13).contains(&centre.z), "{centre:?}");
    }
    // The file written is the JSON printed, and the PNG exists.
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(written, v);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
}

#[test]
fn a_cloud_too_small_gives_zero_grasps_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = PointCloud::new(
        (0..5)
            .map(|i| Point3::new(i as f32 * 0.01, 0.0, 0.0))
            .collect(),
    );
    let input = write_cloud(dir.path(), "tiny.xyz", &tiny);
    let out = xtask(&["grasps", "--input", &input, "--json", "--scorer", "none"]);
    let v: serde_json::Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(v["grasps"].as_array().unwrap().len(), 0);
    let rejected = v["rejected"].as_object().unwrap();
    assert!(
        rejected.values().any(|n| n.as_u64().unwrap() > 0),
        "{rejected:?}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no grasp"));
}

#[test]
fn bad_grasp_input_is_refused_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_cloud(dir.path(), "box.ply", &box_cloud());
    let out = xtask(&["grasps", "--input", &input, "--scorer", "pointnetgpd"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--checkpoint"));
    let hand = dir.path().join("hand.json");
    std::fs::write(&hand, r#"{"max_width": 0.08}"#).unwrap();
    let out = xtask(&[
        "grasps",
        "--input",
        &input,
        "--hand",
        hand.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("hand.json") && e.contains("finger_width"), "{e}");
    let out = xtask(&["grasps", "--input", "/nonexistent/cloud.ply"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cloud.ply"));
}

/// `--fill-below` plans on the cloud filled down to the table: the same grasps as planning
/// on a file filled by the library first; it needs `--table` and a positive spacing.
#[test]
fn fill_below_plans_as_on_a_cloud_filled_first() {
    let dir = tempfile::tempdir().unwrap();
    let plate: Vec<Point3<f32>> = (0..400)
        .map(|i| {
            let (u, v) = ((i % 20) as f32 / 19.0, (i / 20) as f32 / 19.0);
            Point3::new(-0.03 + 0.06 * u, -0.03 + 0.06 * v, 0.05)
        })
        .collect();
    let table = grasp_proposal::SupportPlane::table(0.0, 0.2);
    let filled = PointCloud::new(table.fill_below(&plate, 0.004).unwrap());
    let input = write_cloud(dir.path(), "plate.ply", &PointCloud::new(plate));
    let by_hand = write_cloud(dir.path(), "filled.ply", &filled);
    let plan = [
        "--table",
        "0,0,1,0",
        "--top",
        "5",
        "--samples",
        "60",
        "--json",
    ];
    let got = ok(&xtask(
        &[
            &["grasps", "--input", &input, "--fill-below", "0.004"][..],
            &plan[..],
        ]
        .concat(),
    ));
    let want = ok(&xtask(
        &[&["grasps", "--input", &by_hand][..], &plan[..]].concat(),
    ));
    let grasps = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap()["grasps"].clone();
    assert_eq!(grasps(&got), grasps(&want));
    assert!(!grasps(&got).as_array().unwrap().is_empty());
    let unfilled = ok(&xtask(
        &[&["grasps", "--input", &input][..], &plan[..]].concat(),
    ));
    assert_ne!(grasps(&got), grasps(&unfilled));

    let out = xtask(&["grasps", "--input", &input, "--fill-below", "0.004"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--table"));
    let out = xtask(
        &[
            &["grasps", "--input", &input, "--fill-below", "0"][..],
            &plan[..],
        ]
        .concat(),
    );
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("step_m"), "{e}");
}

/// A box of `size` metres standing on z = 0, its surface sampled every 3 mm.
fn standing_box(size: [f32; 3]) -> PointCloud {
    let c = box_cloud();
    let base = [0.05f32, 0.07, 0.12];
    PointCloud::new(
        c.points()
            .iter()
            .map(|p| {
                Point3::new(
                    p.x * size[0] / base[0],
                    p.y * size[1] / base[1],
                    p.z * size[2] / base[2],
                )
            })
            .collect(),
    )
}

/// `--gripper` plans with a shipped gripper's own box model and height rule: the 3-finger
/// pair presses at z = ±3 cm, so a 3 cm cube is too short for it (every finger must meet the
/// object, 4.5 cm), while the parallel jaw and the Barrett hand grasp it; on a 12 cm box the
/// 3-finger grasps open no wider than its fingers do. It is refused with `--hand` or `--mesh`.
#[test]
fn gripper_plans_with_that_grippers_fingers() {
    let dir = tempfile::tempdir().unwrap();
    let cube = write_cloud(dir.path(), "cube.ply", &standing_box([0.03, 0.03, 0.03]));
    let tall = write_cloud(dir.path(), "box.ply", &box_cloud());
    let plan = |input: &str, gripper: &str| -> serde_json::Value {
        let out = ok(&xtask(&[
            "grasps",
            "--input",
            input,
            "--table",
            "0,0,1,0",
            "--fill-below",
            "0.004",
            "--gripper",
            gripper,
            "--json",
        ]));
        serde_json::from_str(&out).unwrap()
    };
    let three = plan(&cube, "three-finger");
    assert!(three["grasps"].as_array().unwrap().is_empty(), "{three}");
    assert!(
        three["rejected"]["too_short"].as_u64().unwrap() > 0,
        "{three}"
    );
    for gripper in ["parallel", "barrett"] {
        let v = plan(&cube, gripper);
        assert!(
            !v["grasps"].as_array().unwrap().is_empty(),
            "{gripper}: {v}"
        );
    }

    let model = grasp_sim::GripperModel::builtin(grasp_sim::BuiltinGripper::ThreeFinger).unwrap();
    let hand = model.planning_hand().unwrap();
    let v = plan(&tall, "three-finger");
    let grasps = v["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty(), "{v}");
    for g in grasps {
        let width = g["width"].as_f64().unwrap() as f32;
        assert!(
            width <= hand.max_width + 1e-6,
            "width {width} > {}",
            hand.max_width
        );
        assert!(g["score"].as_f64().is_some(), "scored: {g}");
    }
    // The parallel jaw's model is the default hand's, but its score is per finger and its
    // height rule is none: on the tall box it plans what the default plans.
    let parallel = plan(&tall, "parallel");
    let default = ok(&xtask(&[
        "grasps",
        "--input",
        &tall,
        "--table",
        "0,0,1,0",
        "--fill-below",
        "0.004",
        "--json",
    ]));
    let default: serde_json::Value = serde_json::from_str(&default).unwrap();
    assert_eq!(parallel["grasps"], default["grasps"]);

    for (flag, value) in [("--hand", "hand.json"), ("--mesh", "box.obj")] {
        let out = xtask(&[
            "grasps",
            "--input",
            &tall,
            "--gripper",
            "three-finger",
            flag,
            value,
        ]);
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains("--gripper") && e.contains(flag), "{flag}: {e}");
    }
    let out = xtask(&["grasps", "--input", &tall, "--gripper", "four-finger"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("three-finger"));
}

#[test]
fn grasp_dataset_resumes_and_trains_a_classifier_that_scores_grasps() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("gd");
    let data_s = data.to_str().unwrap();
    let args = [
        "grasp-dataset",
        "--out",
        data_s,
        "--procedural",
        "--per-family",
        "1",
        "--grasps-per-object",
        "12",
        "--points",
        "64",
        "--json",
    ];
    let first: serde_json::Value = serde_json::from_str(&ok(&xtask(&args))).unwrap();
    assert_eq!(first["objects_written"], 8);
    let grasps = first["grasps"].as_u64().unwrap();
    assert!(grasps > 10, "{first}");
    // A killed run lost one object's file: the rerun writes only that one, same bytes.
    let victim = data.join("grasps_0003_mug_0.jsonl");
    let before = std::fs::read(&victim).unwrap();
    std::fs::remove_file(&victim).unwrap();
    let second: serde_json::Value = serde_json::from_str(&ok(&xtask(&args))).unwrap();
    assert_eq!(
        (
            second["objects_written"].as_u64(),
            second["objects_resumed"].as_u64()
        ),
        (Some(1), Some(7))
    );
    assert_eq!(std::fs::read(&victim).unwrap(), before);

    let run = dir.path().join("run");
    let report = ok(&xtask(&[
        "train-grasp",
        "--data",
        data_s,
        "--out",
        run.to_str().unwrap(),
        "--epochs",
        "2",
        "--batch",
        "8",
    ]));
    assert!(report.contains("| epoch"), "{report}");
    assert_eq!(
        std::fs::read_to_string(run.join("log.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );
    let ckpt = run.join("pointnetgpd.safetensors");
    let input = write_cloud(dir.path(), "box.ply", &box_cloud());
    let out = ok(&xtask(&[
        "grasps",
        "--input",
        &input,
        "--scorer",
        "pointnetgpd",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--top",
        "3",
        "--samples",
        "20",
        "--json",
    ]));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for g in v["grasps"].as_array().unwrap() {
        let s = g["score"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&s), "{s}");
    }
    // An empty data folder is refused with the command to make one.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = xtask(&[
        "train-grasp",
        "--data",
        empty.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("grasp-dataset"));
}
