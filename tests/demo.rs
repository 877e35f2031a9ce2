//! `cargo xtask demo --quick`, run in-process, and its outputs checked: the report and every
//! figure it links, the MCAP read back, and the numbers in demo.json within what the
//! pipeline can give (rates in [0, 1] inside their intervals, completion better than the
//! partial input it started from and no better than the Oracle).

use std::path::Path;

use serde_json::Value;

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn avg(scores: &Value, key: &str) -> f64 {
    let objects = scores.as_object().unwrap();
    objects
        .values()
        .map(|s| s[key].as_f64().unwrap())
        .sum::<f64>()
        / objects.len() as f64
}

#[test]
fn the_quick_demo_writes_a_report_figures_and_a_readable_recording() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    xtask::run_from_args([
        "xtask",
        "demo",
        "--quick",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ])
    .unwrap();

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for heading in [
        "## Completion on the held-out dataset",
        "## Held-out views",
        "## Grasp success with and without completion",
    ] {
        assert!(report.contains(heading), "report.md lacks {heading:?}");
    }
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    let objects = json["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 2, "--quick runs two objects");

    // Every figure is linked from the report, decodes, and is not blank.
    let figures = json["files"]["figures"].as_array().unwrap();
    assert!(figures.len() >= 2 + 3 * objects.len() + 2, "{figures:?}");
    for f in figures {
        let f = f.as_str().unwrap();
        assert!(report.contains(f), "report.md does not link {f}");
        let (w, h, bytes) = decode_png(&out.join(f));
        assert!(w >= 100 && h >= 100, "{f}: {w}×{h}");
        let first = &bytes[..3];
        assert!(bytes.chunks(3).any(|px| px != first), "{f} is one colour");
    }

    // The recording reads back with the clouds, grasps and trials on their topics.
    let bytes = std::fs::read(out.join("demo.mcap")).unwrap();
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *topics.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    for t in [
        "/demo/partial",
        "/demo/completed",
        "/demo/ground_truth",
        "/demo/grasps/partial/parallel",
        "/demo/grasps/ours-camera/three-finger",
        "/sim/scene",
        "/tf",
        // The same clouds and grasps as ROS 2 messages.
        "/demo/partial/points",
        "/demo/grasps/partial/parallel/poses",
        "/demo/grasps/partial/parallel/grasp_array",
    ] {
        assert!(
            topics.get(t).copied().unwrap_or(0) >= objects.len().min(1),
            "{t} missing from {topics:?}"
        );
    }
    let recording = out.join("demo.mcap");
    let poses =
        cloud::io::ros2::read_pose_array_mcap(&recording, "/demo/grasps/partial/parallel/poses", 0)
            .unwrap();
    let (_, cloud_header) =
        cloud::io::ros2::read_point_cloud2_mcap(&recording, "/demo/partial/points", 0).unwrap();
    assert_eq!(poses.header.frame_id, "world");
    assert_eq!(cloud_header.frame_id, "world");
    assert!(
        poses
            .poses
            .iter()
            .all(|p| p.orientation_norm_error() < 1e-12)
    );

    // Success: every rate inside its interval, intervals inside [0, 1]; each view is tried,
    // counted unfit or found without a grasp, and tries at most K grasps.
    let success = json["success"].as_array().unwrap();
    assert_eq!(
        success.len(),
        (objects.len() + 1) * 3 * 2,
        "objects+all × sources × grippers"
    );
    for s in success {
        let (lo, hi) = (
            s["ci95"][0].as_f64().unwrap(),
            s["ci95"][1].as_f64().unwrap(),
        );
        if let Some(rate) = s["success_rate"].as_f64() {
            assert!(
                (0.0..=1.0).contains(&rate) && lo <= rate && rate <= hi && hi <= 1.0,
                "{s}"
            );
        }
        let views = if s["object"] == "all" { 2 } else { 1 };
        let (tried, unfit) = (
            s["views"].as_u64().unwrap(),
            s["views_unfit"].as_u64().unwrap(),
        );
        assert_eq!(tried + unfit, views, "{s}");
        assert!(s["views_without_grasp"].as_u64().unwrap() <= tried, "{s}");
        assert!(s["trials"].as_u64().unwrap() <= 4 * tried, "{s}");
    }

    // The completion's gain: the pooled difference recomputed from the per-view rows, over
    // the views both sources were tried on, inside its own interval.
    let rows = json["success_per_view"].as_array().unwrap();
    let gains = json["completion_gain"].as_array().unwrap();
    assert_eq!(gains.len(), 2, "one per gripper");
    for g in gains {
        let tried = |source: &str| {
            rows.iter()
                .filter(|r| r["gripper"] == g["gripper"] && r["source"] == source)
                .filter(|r| r["views"].as_u64().unwrap() > 0)
                .map(|r| {
                    let key = (r["object"].to_string(), r["view"].as_u64().unwrap());
                    (
                        key,
                        (r["passed"].as_u64().unwrap(), r["trials"].as_u64().unwrap()),
                    )
                })
                .collect::<std::collections::BTreeMap<_, _>>()
        };
        let (partial, ours) = (tried("partial"), tried("ours-camera"));
        let both: Vec<_> = ours.keys().filter(|k| partial.contains_key(*k)).collect();
        assert_eq!(g["views"].as_u64().unwrap() as usize, both.len(), "{g}");
        let pooled = |side: &std::collections::BTreeMap<_, (u64, u64)>| {
            let (p, n) = both.iter().fold((0, 0), |(p, n), k| {
                let (a, b) = side[*k];
                (p + a, n + b)
            });
            (n > 0).then(|| p as f64 / n as f64)
        };
        match (pooled(&ours), pooled(&partial), g["difference"].as_f64()) {
            (Some(o), Some(p), Some(d)) => {
                assert!((d - (o - p)).abs() < 1e-12, "{g}");
                let (lo, hi) = (
                    g["ci95"][0].as_f64().unwrap(),
                    g["ci95"][1].as_f64().unwrap(),
                );
                assert!(
                    lo <= d + 1e-12 && d <= hi + 1e-12 && -1.0 <= lo && hi <= 1.0,
                    "{g}"
                );
            }
            (o, p, d) => assert!(d.is_none() && (o.is_none() || p.is_none()), "{g}"),
        }
    }

    // Pooled alone, the run gives back its own gain: the same views, resamples and seed.
    let run = eval::demo_pool::DemoRun::read(&out).unwrap();
    let pooled = eval::demo_pool::pool_demo_runs(
        std::slice::from_ref(&run),
        eval::demo_report::GAIN_RESAMPLES,
        run.seed,
    )
    .unwrap();
    for (g, p) in gains.iter().zip(&pooled.gains) {
        assert_eq!(g["gripper"], p.gripper.as_str());
        assert_eq!(g["views"].as_u64().unwrap() as usize, p.views, "{g}");
        match p.gain {
            Some((d, (lo, hi))) => assert_eq!(
                [&g["difference"], &g["ci95"][0], &g["ci95"][1]].map(Value::as_f64),
                [Some(d), Some(lo), Some(hi)],
                "{g}"
            ),
            None => assert!(g["difference"].is_null(), "{g}"),
        }
    }

    // Completion: better than its input, not better than a resampling of the truth.
    let c = &json["completion_normalised"];
    let (partial, ours, oracle) = (
        &c["Partial (input)"],
        &c["Ours"],
        &c["Oracle (resampled GT)"],
    );
    for key in ["emd", "cd"] {
        let (p, o, g) = (avg(partial, key), avg(ours, key), avg(oracle, key));
        assert!(g.is_finite() && g > 0.0, "oracle {key} {g}");
        assert!(
            g < o && o < p,
            "{key}: oracle {g} < ours {o} < partial {p} fails"
        );
    }
    for v in json["view_scores"].as_array().unwrap() {
        for side in ["partial", "completed"] {
            let emd = v[side]["emd_m"].as_f64().unwrap();
            assert!(emd > 0.0 && emd < 0.2, "{v}");
        }
    }
}
