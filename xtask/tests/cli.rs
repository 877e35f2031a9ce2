//! The xtask binary as a user runs it: exit codes, error messages, JSON keys.

use std::path::Path;
use std::process::Command;

use cloud::PointCloud;
use cloud::nalgebra::Point3;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

/// Points on a 10 cm cube's surface, deterministic.
fn cube_cloud(n: usize, offset: f32) -> PointCloud {
    let pts = (0..n)
        .map(|i| {
            let t = i as f32 / n as f32;
            let u = (t * 97.0).fract() * 0.1;
            let v = (t * 57.0).fract() * 0.1;
            match i % 3 {
                0 => Point3::new(u + offset, v, 0.0),
                1 => Point3::new(u + offset, 0.1, v),
                _ => Point3::new(0.1 + offset, u, v),
            }
        })
        .collect();
    PointCloud::new(pts)
}

fn write(dir: &Path, name: &str, c: &PointCloud) -> std::path::PathBuf {
    let p = dir.join(name);
    cloud::io::write_point_cloud(&p, c).unwrap();
    p
}

#[test]
fn metrics_json_has_the_documented_keys_and_matches_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let a = cube_cloud(300, 0.0);
    let b = cube_cloud(300, 0.003);
    let pa = write(dir.path(), "a.ply", &a);
    let pb = write(dir.path(), "b.pcd", &b);
    let out = xtask()
        .args([
            "metrics",
            pa.to_str().unwrap(),
            pb.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "n",
        "chamfer_l2",
        "chamfer_l1",
        "emd",
        "emd_exact_gap_bound",
        "fscore_0.01",
    ] {
        assert!(v.get(key).is_some(), "missing key {key} in {v}");
    }
    assert_eq!(v["n"], 300);
    let cd = metrics::chamfer::chamfer_distance(a.points(), b.points()).unwrap();
    let rel = |x: f64, y: f64| (x - y).abs() <= 1e-9 + 1e-6 * y.abs();
    assert!(rel(v["chamfer_l2"].as_f64().unwrap(), cd.l2()));
    assert!(rel(v["chamfer_l1"].as_f64().unwrap(), cd.l1()));
    // A pure 3 mm shift of the same points: the identity matching costs 3 mm, so
    // the optimum is at most that, and the auction stays within its bound of it.
    let emd = v["emd"].as_f64().unwrap();
    let gap = v["emd_exact_gap_bound"].as_f64().unwrap();
    assert!(emd <= 0.003 + gap + 1e-7, "emd {emd} gap {gap}");
    assert!(gap >= 0.0);
    let f = v["fscore_0.01"].as_f64().unwrap();
    assert!((0.99..=1.0).contains(&f), "all points are within 1 cm: {f}");
}

#[test]
fn metrics_on_a_missing_file_names_it_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let pa = write(dir.path(), "a.ply", &cube_cloud(10, 0.0));
    let missing = dir.path().join("nope.pcd");
    let out = xtask()
        .args(["metrics", pa.to_str().unwrap(), missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nope.pcd"), "{err}");
}

#[test]
fn metrics_on_a_malformed_file_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let pa = write(dir.path(), "a.ply", &cube_cloud(10, 0.0));
    let bad = dir.path().join("bad.pcd");
    std::fs::write(&bad, b"# .PCD v0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA ascii\n1 2 3\n").unwrap();
    let out = xtask()
        .args(["metrics", pa.to_str().unwrap(), bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.pcd"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn metrics_refuses_unequal_sizes_unless_resampled() {
    let dir = tempfile::tempdir().unwrap();
    let pa = write(dir.path(), "a.xyz", &cube_cloud(100, 0.0));
    let pb = write(dir.path(), "b.npy", &cube_cloud(150, 0.0));
    let (sa, sb) = (pa.to_str().unwrap(), pb.to_str().unwrap());
    let out = xtask().args(["metrics", sa, sb]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resample"));
    let out = xtask()
        .args(["metrics", sa, sb, "--resample", "64", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["n"], 64);
}

#[test]
fn demo_is_deterministic_and_names_a_missing_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let run = |sub: &str| {
        let out_dir = dir.path().join(sub);
        let out = xtask()
            .args([
                "demo",
                "--quick",
                "--procedural",
                "--objects",
                "box",
                "--top",
                "2",
                "--json",
            ])
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (v, out_dir)
    };
    let (first, d1) = run("one");
    let (second, d2) = run("two");
    // Each view's partial and the completed cloud grasps are planned on, scored in metres.
    let views = first["view_scores"].as_array().unwrap();
    assert!(!views.is_empty());
    for v in views {
        for cloud in ["partial", "completed"] {
            let emd = v[cloud]["emd_m"].as_f64().unwrap();
            assert!(emd.is_finite() && emd > 0.0 && emd < 1.0, "{cloud}: {v}");
        }
    }
    for key in [
        "completion_normalised",
        "view_scores",
        "success",
        "success_per_view",
        "completion_gain",
    ] {
        assert_eq!(first[key], second[key], "{key} differs between runs");
    }
    for f in [
        "demo.mcap",
        "figures/box-clouds.png",
        "figures/box-grasps-completed.png",
    ] {
        assert_eq!(
            std::fs::read(d1.join(f)).unwrap(),
            std::fs::read(d2.join(f)).unwrap(),
            "{f} differs between runs"
        );
    }

    // Two runs of one seed are the same views: `pool-demos` refuses to count them twice,
    // naming both; one of them alone pools to its own per-gripper totals.
    let out = xtask()
        .arg("pool-demos")
        .arg(&d1)
        .arg(&d2)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("one") && err.contains("two") && err.contains("seed 1"),
        "{err}"
    );
    let png = dir.path().join("pooled.png");
    let out = xtask()
        .args(["pool-demos", "--json", "--png"])
        .arg(&png)
        .arg(&d1)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let pooled: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for row in first["success"].as_array().unwrap() {
        if row["object"] != "all" {
            continue;
        }
        let same = pooled["tallies"].as_array().unwrap().iter().find(|t| {
            t["object"].is_null() && t["gripper"] == row["gripper"] && t["source"] == row["source"]
        });
        match same {
            Some(t) => assert_eq!(
                (&t["passed"], &t["trials"]),
                (&row["passed"], &row["trials"]),
                "{row}"
            ),
            None => assert_eq!(row["trials"], 0, "{row}"),
        }
    }
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG") && bytes.len() > 500,
        "{} bytes",
        bytes.len()
    );
    let out = xtask()
        .arg("pool-demos")
        .arg(dir.path().join("nowhere"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nowhere"));

    let missing = dir.path().join("no-such-model.safetensors");
    let out = xtask()
        .args(["demo", "--quick", "--checkpoint"])
        .arg(&missing)
        .arg("--out")
        .arg(dir.path().join("three"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-model.safetensors"), "{err}");
}

#[test]
fn unknown_object_lists_the_valid_ones() {
    // By default the demo's objects are the shipped real scans; --procedural the families.
    for (flags, valid) in [
        (&["demo", "--objects", "teapot"][..], "048_hammer"),
        (&["demo", "--procedural", "--objects", "teapot"][..], "mug"),
    ] {
        let out = xtask().args(flags).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("teapot") && err.contains(valid), "{err}");
    }
    let out = xtask()
        .args(["demo", "--procedural", "--models", "somewhere"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--procedural") && err.contains("--models"),
        "{err}"
    );
}

#[test]
fn metrics_on_millimetre_scale_files_still_solves_with_a_coarser_epsilon() {
    // Users feed files in millimetres; f32 prices cannot resolve 1e-4 at a
    // 300-unit scale, so the default epsilon rises and says so in the JSON.
    let dir = tempfile::tempdir().unwrap();
    let big = |off: f32| {
        PointCloud::new(
            cube_cloud(200, 0.0)
                .points()
                .iter()
                .map(|p| Point3::new(p.x * 3000.0 + off, p.y * 3000.0, p.z * 3000.0))
                .collect(),
        )
    };
    let pa = write(dir.path(), "a.ply", &big(0.0));
    let pb = write(dir.path(), "b.ply", &big(5.0));
    let out = xtask()
        .args([
            "metrics",
            pa.to_str().unwrap(),
            pb.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let eps = v["epsilon"].as_f64().unwrap();
    assert!(eps > 1e-4, "{eps}");
    assert!(v["emd_exact_gap_bound"].as_f64().unwrap() <= eps);
    assert!(v["emd"].as_f64().unwrap() <= 5.0 + eps, "{v}");
    // An explicit epsilon below the floor is refused with the floor named.
    let out = xtask()
        .args([
            "metrics",
            pa.to_str().unwrap(),
            pb.to_str().unwrap(),
            "--epsilon",
            "1e-6",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("use epsilon >="));
}

#[test]
fn sim_grasp_json_has_the_documented_keys_repeats_and_names_a_bad_grasp_field() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "sim-grasp",
            "--procedural",
            "box",
            "--trials",
            "3",
            "--json",
        ];
        args.extend_from_slice(extra);
        xtask().args(&args).output().unwrap()
    };
    let out = run(&["--seed", "0"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let trials = v["trials"].as_u64().unwrap();
    let passed = v["passed"].as_u64().unwrap();
    assert_eq!(trials, 3);
    let records = v["records"].as_array().unwrap();
    assert_eq!(records.len(), 3);
    assert_eq!(
        records.iter().filter(|r| r["passed"] == true).count() as u64,
        passed
    );
    let rate = v["success_rate"].as_f64().unwrap();
    assert!((rate - passed as f64 / 3.0).abs() < 1e-9, "{v}");
    // Sampled for the gripper's own hand above the table: on a plain box most hold.
    assert!(passed >= 2, "{v}");
    assert_eq!(
        run(&["--seed", "0"]).stdout,
        out.stdout,
        "same seed, same bytes"
    );
    assert_eq!(
        run(&["--seed", "0", "--threads", "1"]).stdout,
        out.stdout,
        "the thread count changes nothing"
    );

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("grasps.json");
    std::fs::write(
        &bad,
        r#"{"grasps": [{"position": [0, 0, 0.05], "rotation": [1, 0, 0, 0], "width": 0.05},
                       {"position": [0, 0], "rotation": [1, 0, 0, 0], "width": 0.05}]}"#,
    )
    .unwrap();
    let out = run(&["--grasps", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("grasps.json") && err.contains("grasps[1]"),
        "{err}"
    );
}
