//! `eval-grasp` as a user runs it, on the smallest setting (one object, one view, a few
//! grasps, no checkpoint): the files it promises exist and agree with each other, the
//! numbers are in range, and bad flags are refused.

use std::process::{Command, Output};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn smallest_run_writes_consistent_tables_json_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("eval");
    let out = xtask(&[
        "eval-grasp",
        "--objects",
        "can",
        "--views",
        "1",
        "--grasps",
        "4",
        "--top",
        "2",
        "--grippers",
        "parallel",
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    assert_eq!(written["objects"], serde_json::json!(["can"]));

    // Without a checkpoint: partial, mirror and ground truth only.
    let methods = written["graspit"]["methods"].as_object().unwrap();
    let names: Vec<&str> = methods.keys().map(String::as_str).collect();
    assert_eq!(names, ["ground-truth", "mirror", "partial"]);
    for (name, m) in methods {
        let all = &m["all"];
        let grasps = all["grasps"].as_u64().unwrap();
        assert!(grasps <= 4, "{name}: {grasps} grasps for --grasps 4");
        if grasps > 0 {
            let joint = all["joint_error_deg"].as_f64().unwrap();
            // The default GraspIt! gripper (Barrett) drives revolute joints only: no mm error.
            assert!(
                all["joint_error_mm"].is_null(),
                "{name}: {}",
                all["joint_error_mm"]
            );
            let pose = all["pose_error_mm"].as_f64().unwrap();
            assert!((0.0..=180.0).contains(&joint), "{name}: {joint}");
            // The hand starts 200 mm back: it cannot stop further away than that.
            assert!((0.0..=200.0).contains(&pose), "{name}: {pose}");
        }
    }
    // The planner samples again until it has the grasps it was asked for, and a
    // standing can has plenty.
    assert_eq!(methods["ground-truth"]["all"]["grasps"].as_u64(), Some(4));
    assert_eq!(
        methods["partial"]["paper"]["joint_error_deg"].as_f64(),
        Some(6.27)
    );

    let sources = written["success"]["sources"].as_object().unwrap();
    assert!(sources.contains_key("partial") && sources.contains_key("ground-truth"));
    for (name, s) in sources {
        let all = &s["parallel"]["all"];
        let (trials, passed) = (
            all["trials"].as_u64().unwrap(),
            all["passed"].as_u64().unwrap(),
        );
        // One view: tried with at most --top 2 grasps, or counted unfit.
        let (views, unfit) = (
            all["views"].as_u64().unwrap(),
            all["views_unfit"].as_u64().unwrap(),
        );
        assert_eq!(views + unfit, 1, "{name}");
        assert!(trials <= 2 * views, "{name}: --top 2 on one view");
        assert!(passed <= trials);
        let ci = all["ci95"].as_array().unwrap();
        let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
        let rate = if trials > 0 {
            passed as f64 / trials as f64
        } else {
            0.0
        };
        assert!(lo <= rate && rate <= hi && lo >= 0.0 && hi <= 1.0, "{name}");
    }

    // The CSV has one row per (source, gripper, object) and the markdown names them.
    let csv = std::fs::read_to_string(out_dir.join("success.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + sources.len());
    let report = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(report.contains("GraspIt!-style") && report.contains("ground-truth"));
    for png in ["success.png", "graspit_errors.png"] {
        let bytes = std::fs::read(out_dir.join(png)).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let info = decoder.read_info().unwrap();
        assert!(info.info().width > 100 && info.info().height > 100, "{png}");
    }
}

#[test]
fn bad_flags_are_refused_with_the_flag_named() {
    let out = xtask(&["eval-grasp", "--objects", "teapot", "--views", "1"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("teapot"), "{err}");
    let out = xtask(&["eval-grasp", "--views", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--views"));
    let out = xtask(&["eval-grasp", "--experiments", "sideways"]);
    assert!(!out.status.success());
}

/// An axis-aligned box of `size` metres, base on z = 0, as an OBJ (outward faces).
fn write_box_obj(path: &std::path::Path, size: [f32; 3]) {
    let [x, y, z] = size.map(|s| s / 2.0);
    let mut text = String::new();
    for (i, j, k) in [
        (-1., -1., 0.),
        (1., -1., 0.),
        (1., 1., 0.),
        (-1., 1., 0.),
        (-1., -1., 2.),
        (1., -1., 2.),
        (1., 1., 2.),
        (-1., 1., 2.),
    ] {
        text += &format!("v {} {} {}\n", i * x, j * y, k * z);
    }
    for f in [
        [1, 3, 2],
        [1, 4, 3],
        [5, 6, 7],
        [5, 7, 8],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 4, 8],
        [3, 8, 7],
        [4, 1, 5],
        [4, 5, 8],
    ] {
        text += &format!("f {} {} {}\n", f[0], f[1], f[2]);
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// A board too large for the camera to see whole (60 × 40 cm on a 90 × 60 cm table) is left
/// out with its reason, and the run goes on with the others; with nothing left it fails.
#[test]
fn an_object_never_seen_whole_is_left_out_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    write_box_obj(&models.join("board/board.obj"), [0.6, 0.4, 0.03]);
    write_box_obj(&models.join("small/small.obj"), [0.05, 0.05, 0.08]);
    let out_dir = dir.path().join("eval");
    let out = xtask(&[
        "eval-grasp",
        "--models",
        models.to_str().unwrap(),
        "--views",
        "1",
        "--top",
        "1",
        "--grippers",
        "parallel",
        "--experiments",
        "success",
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("left out: board: only 0 of 1 views"), "{err}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["objects"], serde_json::json!(["small"]));
    let skipped = json["skipped_objects"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert_eq!(skipped[0]["object"], "board");
    let reason = skipped[0]["reason"].as_str().unwrap();
    assert!(reason.contains("inside the image"), "{reason}");
    let report = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(report.contains(reason), "{report}");
    let table = &json["success"]["sources"]["ground-truth"]["parallel"]["objects"];
    assert!(
        table.get("small").is_some() && table.get("board").is_none(),
        "{table}"
    );

    let out = xtask(&[
        "eval-grasp",
        "--models",
        models.to_str().unwrap(),
        "--objects",
        "board",
        "--views",
        "1",
        "--experiments",
        "success",
        "--out",
        dir.path().join("none").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no object gave its views") && err.contains("board"),
        "{err}"
    );
}
