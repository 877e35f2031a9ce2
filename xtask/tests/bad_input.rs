//! No silently wrong result: the regression cases of the bad-input review, as a user meets
//! them on the command line. Each bad input fails with a non-zero exit and a message naming
//! the file or flag and the value; nothing is written; good inputs still pass.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cloud::PointCloud;
use cloud::nalgebra::Point3;

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A 10 cm sphere's surface, `n` points, deterministic.
fn sphere(n: usize) -> Vec<Point3<f32>> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).sqrt();
            let phi = i as f32 * 2.399_963;
            Point3::new(0.05 * r * phi.cos(), 0.05 * r * phi.sin(), 0.05 * z + 0.05)
        })
        .collect()
}

fn write_npy(dir: &Path, name: &str, points: Vec<Point3<f32>>) -> PathBuf {
    let path = dir.join(name);
    cloud::io::write_point_cloud(&path, &PointCloud::new(points)).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn complete_refuses_an_extreme_point_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (name, value) in [("huge.npy", 3e38f32), ("far.npy", 1e30)] {
        let mut points = sphere(2000);
        points[17] = Point3::new(value, 0.0, 0.0);
        let input = write_npy(dir.path(), name, points);
        let output = dir.path().join(format!("{name}.completed.ply"));
        let run = xtask(&["complete", "--input", s(&input), "--output", s(&output)]);
        let err = stderr(&run);
        assert!(!run.status.success(), "{name}: {err}");
        assert!(
            err.contains(name)
                && err.contains("point 17")
                && err.contains("between 1 mm and 100 m"),
            "{err}"
        );
        assert!(!output.exists());
    }
}

#[test]
fn an_output_that_is_the_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_npy(dir.path(), "object.ply", sphere(500));
    let before = std::fs::read(&input).unwrap();
    // The same file spelled another way.
    let other_spelling = dir.path().join(".").join("object.ply");
    let run = xtask(&[
        "complete",
        "--input",
        s(&input),
        "--output",
        s(&other_spelling),
    ]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("would destroy the input"),
        "{}",
        stderr(&run)
    );
    let run = xtask(&["grasps", "--input", s(&input), "--png", s(&input)]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("would destroy the input"),
        "{}",
        stderr(&run)
    );
    assert_eq!(std::fs::read(&input).unwrap(), before);
}

#[test]
fn non_finite_points_are_dropped_counted_and_reported_in_json() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::new();
    for (i, p) in sphere(300).iter().enumerate() {
        text.push_str(&format!("{} {} {}\n", p.x, p.y, p.z));
        if i % 100 == 0 {
            text.push_str("nan 0.1 0.2\n");
        }
    }
    let a = dir.path().join("a.xyz");
    std::fs::write(&a, text).unwrap();
    let b = write_npy(dir.path(), "b.npy", sphere(300));
    let run = xtask(&["metrics", s(&a), s(&b), "--json"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("dropped 3 points"),
        "{}",
        stderr(&run)
    );
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["n"], 300);
    assert_eq!(v["non_finite_dropped"]["a"], 3);
    assert_eq!(v["non_finite_dropped"]["b"], 0);
    // Identical finite points: every distance is zero.
    assert_eq!(v["chamfer_l2"].as_f64(), Some(0.0));
}

#[test]
fn unbounded_sizes_are_refused_with_field_value_and_limit() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_npy(dir.path(), "a.npy", sphere(100));
    let run = xtask(&["metrics", s(&a), s(&a), "--resample", "100000000"]);
    assert!(!run.status.success());
    assert!(stderr(&run).contains("--resample 100000000: expected 1 to 1000000"));
    let run = xtask(&["grasps", "--input", s(&a), "--threads", "100000"]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("--threads 100000: expected 1 to 256"),
        "{}",
        stderr(&run)
    );
    // A hand in millimetres.
    let hand = dir.path().join("params.json");
    std::fs::write(
        &hand,
        r#"{"min_width": 0.0, "force_limit": 235.0, "max_width": 0.085, "finger_width": 0.0255,
           "hand_height": 0.030, "hand_depth": 1e9, "init_bite": 0.01, "finger_radius": 0.01}"#,
    )
    .unwrap();
    let run = xtask(&["grasps", "--input", s(&a), "--hand", s(&hand)]);
    assert!(!run.status.success());
    assert!(stderr(&run).contains("hand_depth") && stderr(&run).contains("at most 1 m"));
    // A config asking for 10⁸ input points is refused before anything is allocated.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/cpu.toml");
    let text = std::fs::read_to_string(shipped).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("input_points"))
        .unwrap();
    let config = dir.path().join("huge.toml");
    std::fs::write(&config, text.replace(line, "input_points = 100000000")).unwrap();
    let out = dir.path().join("run");
    let run = xtask(&[
        "train",
        "--config",
        s(&config),
        "--data",
        s(dir.path()),
        "--out",
        s(&out),
    ]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("`model.input_points` = 100000000: expected at most 65536"),
        "{}",
        stderr(&run)
    );
    assert!(!out.exists());
}

#[test]
fn sim_grasp_says_why_there_is_no_grasp_to_try() {
    let run = xtask(&["sim-grasp", "--procedural", "box", "--trials", "0"]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("--trials 0: expected at least 1"),
        "{}",
        stderr(&run)
    );
    let dir = tempfile::tempdir().unwrap();
    for (name, scale) in [("km.stl", 1e4f32), ("um.stl", 1e-5)] {
        let mesh = cloud::TriangleMesh::cuboid([0.1 * scale; 3]).unwrap();
        let path = dir.path().join(name);
        cloud::io::write_triangle_mesh(&path, &mesh).unwrap();
        let run = xtask(&["sim-grasp", "--mesh", s(&path), "--trials", "2"]);
        let err = stderr(&run);
        assert!(!run.status.success());
        assert!(err.contains(name) && err.contains("m across"), "{err}");
    }
}
