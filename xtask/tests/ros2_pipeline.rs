//! `cargo xtask complete` on ROS 2 MCAP bags and `cargo xtask bench-pipeline`, as a user runs
//! them, with a tiny freshly initialised checkpoint (the numbers of an untrained network are
//! meaningless, but the plumbing — topics, headers, frames, metres, JSON keys — is not).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cloud::PointCloud;
use cloud::io::ros2::{Ros2Header, Ros2Time, read_point_cloud2_mcap, write_point_cloud2_mcap};
use cloud::nalgebra::Point3;
use completion::{
    CompletionNet, EncoderKind, InferenceSettings, ModelConfig, NetConfig, SeedKind, complete_cloud,
};

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

/// `cargo xtask complete --checkpoint CKPT --input INPUT`, for more flags to be added.
fn complete_cmd(checkpoint: &Path, input: &Path) -> Command {
    let mut cmd = xtask();
    cmd.arg("complete")
        .arg("--checkpoint")
        .arg(checkpoint)
        .arg("--input")
        .arg(input);
    cmd
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn failed(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure, got success");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// configs/tiny.toml's network, initialised from a seed and saved with identity settings.
fn tiny_checkpoint(dir: &Path) -> PathBuf {
    let mut model = ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat);
    model.encoder_widths.point = vec![8, 16];
    model.encoder_widths.latent = 16;
    model.encoder_widths.heads = 2;
    model.encoder_widths.feed_forward = 16;
    model.decoder.surfaces = 2;
    model.decoder.widths = [16, 16, 8];
    model.decoder.output_points = 32;
    let net = CompletionNet::new(NetConfig::transsc(model), 7, nn::Par::Seq).unwrap();
    let path = dir.join("tiny.safetensors");
    net.save(&path, Some(InferenceSettings::identity(64).to_metadata()))
        .unwrap();
    path
}

/// A 6 × 4 cm patch of a curved surface 0.6 m in front of a camera (optical frame: z ahead).
fn camera_partial(shift: f32) -> PointCloud {
    let mut pts = Vec::new();
    for i in 0..15 {
        for j in 0..10 {
            let (x, y) = (-0.03 + i as f32 * 0.004, -0.02 + j as f32 * 0.004);
            pts.push(Point3::new(x + shift, y, 0.6 + 10.0 * x * x));
        }
    }
    PointCloud::new(pts)
}

fn header(sec: i32) -> Ros2Header {
    Ros2Header {
        stamp: Ros2Time {
            sec,
            nanosec: 250_000_000,
        },
        frame_id: "camera_depth_optical_frame".into(),
    }
}

#[test]
fn complete_reads_a_bag_message_and_writes_the_completion_with_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(dir.path());
    let bag = dir.path().join("bag.mcap");
    let (first, second) = (camera_partial(0.0), camera_partial(0.05));
    write_point_cloud2_mcap(
        &bag,
        "/camera/points",
        &[(header(100), &first), (header(101), &second)],
    )
    .unwrap();

    let out_mcap = dir.path().join("full.mcap");
    let out_ply = dir.path().join("full.ply");
    for out in [&out_mcap, &out_ply] {
        ok(&complete_cmd(&ckpt, &bag)
            .args(["--topic", "/camera/points", "--message", "1", "--output"])
            .arg(out)
            .output()
            .unwrap());
    }
    let (completed, h) = read_point_cloud2_mcap(&out_mcap, "/camera/points/completed", 0).unwrap();
    assert_eq!(h, header(101), "the input message's stamp and frame");
    assert_eq!(completed.len(), 32, "the network's output_points");
    let (input_back, h) = read_point_cloud2_mcap(&out_mcap, "/camera/points", 0).unwrap();
    assert_eq!((input_back, h), (second.clone(), header(101)));
    // Same completion as the library call on the same cloud, in the same (camera) frame.
    let (net, meta) = CompletionNet::load(&ckpt, nn::Par::Seq).unwrap();
    let settings = InferenceSettings::from_metadata(&meta, &ckpt).unwrap();
    let lib = complete_cloud(&net, &settings, &second, 0).unwrap();
    let ply = cloud::io::read_point_cloud(&out_ply).unwrap();
    for ((a, b), c) in lib
        .points()
        .iter()
        .zip(completed.points())
        .zip(ply.points())
    {
        assert!(
            (a - b).norm() <= 1e-6 && (a - c).norm() <= 1e-6,
            "{a:?} {b:?} {c:?}"
        );
    }
    // Metres near the partial: within a few object sizes of its centre, not of the origin.
    let centre = second.centroid().unwrap();
    assert!(completed.points().iter().all(|p| (p - centre).norm() < 0.5));
}

#[test]
fn complete_on_a_bag_explains_topics_and_message_indices() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(dir.path());
    let bag = dir.path().join("bag.mcap");
    write_point_cloud2_mcap(&bag, "/camera/points", &[(header(1), &camera_partial(0.0))]).unwrap();
    let run = |extra: &[&str]| {
        complete_cmd(&ckpt, &bag)
            .args(["--output", "/nonexistent/never-written.ply"])
            .args(extra)
            .output()
            .unwrap()
    };
    let err = failed(&run(&[]));
    assert!(
        err.contains("--topic") && err.contains("/camera/points (1 messages)"),
        "{err}"
    );
    let err = failed(&run(&["--topic", "/points"]));
    assert!(
        err.contains("no sensor_msgs/msg/PointCloud2 topic `/points`"),
        "{err}"
    );
    assert!(
        err.contains("/camera/points (sensor_msgs/msg/PointCloud2"),
        "{err}"
    );
    let err = failed(&run(&["--topic", "/camera/points", "--message", "3"]));
    assert!(
        err.contains("has 1 messages, so there is no message 3"),
        "{err}"
    );
    assert!(err.contains("bag.mcap"), "{err}");

    let help = ok(&xtask().args(["complete", "--help"]).output().unwrap());
    assert!(
        help.contains("--input bag.mcap --topic /camera/points"),
        "{help}"
    );
}

#[test]
fn bench_pipeline_json_has_every_stage_and_a_consistent_total() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(dir.path());
    let partial = dir.path().join("partial.ply");
    cloud::io::write_point_cloud(&partial, &camera_partial(0.0)).unwrap();
    let out = ok(&xtask()
        .args([
            "bench-pipeline",
            "--json",
            "--repeats",
            "3",
            "--warmup",
            "0",
        ])
        .arg("--checkpoint")
        .arg(&ckpt)
        .arg("--input")
        .arg(&partial)
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let stages = v["stages"].as_object().unwrap();
    let names: Vec<&str> = stages.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "completion_infer",
            "gpg_proposal",
            "load_normalise",
            "ranking",
            "scoring"
        ]
    );
    let get = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
    let mut min_sum = 0.0;
    for s in stages.values() {
        let (lo, mid, hi) = (get(s, "min_s"), get(s, "median_s"), get(s, "max_s"));
        assert!(0.0 <= lo && lo <= mid && mid <= hi, "{s}");
        min_sum += lo;
    }
    let total = &v["total"];
    assert!(get(total, "min_s") <= get(total, "median_s"));
    assert!(get(total, "median_s") <= get(total, "max_s"));
    // Each run's total is the sum of its stages, so the fastest total is at least the sum of
    // the fastest stages.
    assert!(get(total, "min_s") >= min_sum * (1.0 - 1e-9), "{v}");
    assert_eq!(v["threads"], 2);
    assert_eq!(v["repeats"], 3);
    assert_eq!(v["completed_points"], 32);
    assert_eq!(v["partial_points"], 150);
    assert!(v["grasps"].as_u64().unwrap() <= 1000);
    assert_eq!(v["checkpoint"], ckpt.display().to_string());
    assert_eq!(v["input"], partial.display().to_string());

    // The procedural default input runs too, with the same keys.
    let out = ok(&xtask()
        .args([
            "bench-pipeline",
            "--json",
            "--repeats",
            "1",
            "--warmup",
            "0",
        ])
        .args(["--object", "box", "--checkpoint"])
        .arg(&ckpt)
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["input"], "procedural box (seed 0)");
    assert!(v["partial_points"].as_u64().unwrap() > 20);
}

#[test]
fn bench_pipeline_without_a_checkpoint_names_the_shipped_one() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/transsc-cpu.safetensors");
    if shipped.exists() {
        eprintln!(
            "skipping: {} exists, so the default is valid",
            shipped.display()
        );
        return;
    }
    let err = failed(
        &xtask()
            .args(["bench-pipeline", "--repeats", "1"])
            .output()
            .unwrap(),
    );
    assert!(
        err.contains("models/transsc-cpu.safetensors") && err.contains("--checkpoint"),
        "{err}"
    );
}

/// A depth camera's whole view of a table: a 1 × 0.8 m table top (5 mm grid), a can standing
/// on it (3 mm rings from 1.5 mm up) and the top of a small box, seen from 0.8 m up and
/// 0.5 m back, in the camera's optical frame. Returns the cloud and which points are the can's
/// above the 5 mm table band (what `--segment` should keep).
fn table_scene() -> (PointCloud, Vec<bool>) {
    let mut world: Vec<(Point3<f32>, bool)> = Vec::new();
    for i in 0..200 {
        for j in 0..160 {
            let (x, y) = (-0.5 + i as f32 * 0.005, -0.4 + j as f32 * 0.005);
            if x.hypot(y) > 0.035 {
                world.push((Point3::new(x, y, 0.0), false));
            }
        }
    }
    for ring in 0..40 {
        let z = 0.0015 + ring as f32 * 0.003;
        for k in 0..72 {
            let a = k as f32 * std::f32::consts::TAU / 72.0;
            world.push((Point3::new(0.035 * a.cos(), 0.035 * a.sin(), z), z > 0.005));
        }
    }
    for i in 0..20 {
        for j in 0..20 {
            let (x, y) = (-0.35 + i as f32 * 0.003, 0.15 + j as f32 * 0.003);
            world.push((Point3::new(x, y, 0.03), false));
        }
    }
    let to_camera = table_scene_camera();
    let points = world
        .iter()
        .map(|(p, _)| to_camera.transform_point(p))
        .collect();
    (PointCloud::new(points), world.iter().map(|w| w.1).collect())
}

/// World → camera of [`table_scene`]: the camera 0.8 m up and 0.5 m back, its optical axis
/// (z) on the table's centre.
fn table_scene_camera() -> cloud::nalgebra::Isometry3<f32> {
    use cloud::nalgebra::{Isometry3, Vector3};
    let eye = Point3::new(0.0f32, -0.5, 0.8);
    Isometry3::face_towards(&eye, &Point3::origin(), &Vector3::z()).inverse()
}

#[test]
fn complete_segments_the_object_out_of_a_whole_camera_view() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(dir.path());
    let bag = dir.path().join("scene.mcap");
    let (scene, is_can) = table_scene();
    write_point_cloud2_mcap(&bag, "/camera/depth/points", &[(header(5), &scene)]).unwrap();
    // `complete` on the scene's topic with `extra` flags, into `output`.
    let complete = |extra: &[&str], output: &Path| {
        complete_cmd(&ckpt, &bag)
            .args(["--topic", "/camera/depth/points"])
            .args(extra)
            .arg("--output")
            .arg(output)
            .output()
            .unwrap()
    };
    let out_mcap = dir.path().join("full.mcap");
    let out = ok(&complete(&["--segment", "--json"], &out_mcap));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let can = is_can.iter().filter(|&&c| c).count();
    assert_eq!(v["input_points"].as_u64(), Some(scene.len() as u64));
    assert_eq!(v["object_points"].as_u64(), Some(can as u64), "{v}");
    assert_eq!(v["cut"]["cluster_sizes"][0].as_u64(), Some(can as u64));
    assert_eq!(v["cut"]["cluster_sizes"].as_array().unwrap().len(), 2);
    assert_eq!(v["frame_id"], "camera_depth_optical_frame");
    assert_eq!(v["output_points"], 32);
    assert_eq!(v["output_topic"], "/camera/depth/points/completed");
    let normal: Vec<f64> = v["cut"]["plane"]["normal"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    // The table is 0.8 m below the camera, and its normal is the world's up seen from it.
    let d = v["cut"]["plane"]["d_m"].as_f64().unwrap();
    assert!((d - 0.8).abs() < 1e-4, "d {d}");
    let up = table_scene_camera().inverse().rotation * cloud::nalgebra::Vector3::z();
    let dot: f64 = normal
        .iter()
        .zip(up.iter())
        .map(|(a, &b)| a * f64::from(b))
        .sum();
    assert!(
        dot > 1.0 - 1e-6,
        "normal {normal:?}, up in the camera frame {up:?}"
    );

    // The bag holds the scene, the object cut out of it, and the completion, one header.
    let topics: Vec<String> = cloud::io::list_point_cloud2_topics(&out_mcap)
        .unwrap()
        .into_iter()
        .map(|t| t.topic)
        .collect();
    assert_eq!(
        topics,
        [
            "/camera/depth/points",
            "/camera/depth/points/object",
            "/camera/depth/points/completed"
        ]
    );
    let (object, h) = read_point_cloud2_mcap(&out_mcap, "/camera/depth/points/object", 0).unwrap();
    assert_eq!(h, header(5));
    let key = |p: &Point3<f32>| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let mut got: Vec<[u32; 3]> = object.points().iter().map(key).collect();
    let mut want: Vec<[u32; 3]> = scene
        .points()
        .iter()
        .zip(&is_can)
        .filter(|(_, c)| **c)
        .map(|(p, _)| key(p))
        .collect();
    got.sort_unstable();
    want.sort_unstable();
    assert_eq!(
        got, want,
        "the object topic holds exactly the can above the table"
    );

    // Without --segment the whole view would be completed; a crop box that misses
    // everything is an error naming the cloud's extent.
    let never = dir.path().join("never.ply");
    let err = failed(&complete(&["--crop-box=5,5,5,6,6,6"], &never));
    assert!(err.contains("no point lies inside --crop-box"), "{err}");
    assert!(!never.exists());
    let err = failed(&complete(&["--crop-box", "-1,-1,0"], &never));
    assert!(err.contains("six numbers"), "{err}");
    // A box in the space form, negative bounds first, around the can: the crop alone keeps
    // the can and the table under it, and --segment then drops the table.
    let out = ok(&complete(
        &[
            "--json",
            "--segment",
            "--crop-box",
            "-0.3,-0.3,0.3,0.3,0.3,1.2",
        ],
        &dir.path().join("cropped.ply"),
    ));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let kept = v["cut"]["crop_box_points"].as_u64().unwrap();
    assert!(kept > can as u64 && kept < scene.len() as u64, "{v}");
    assert_eq!(v["object_points"].as_u64(), Some(can as u64), "{v}");
    // A wider table band (a noisier sensor) takes the can's lowest ring with the table:
    // rings sit every 3 mm from 1.5 mm up, so a 9 mm band removes those at 7.5 mm too.
    let out = ok(&complete(
        &["--json", "--segment", "--plane-threshold", "0.009"],
        &dir.path().join("wide.ply"),
    ));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(
        v["cut"]["plane_threshold_m"].as_f64(),
        Some(0.009f32 as f64)
    );
    assert_eq!(
        v["cut"]["cluster_tolerance_m"].as_f64(),
        Some(0.01f32 as f64)
    );
    assert_eq!(v["object_points"].as_u64(), Some(can as u64 - 72), "{v}");
}

#[test]
fn the_issue_command_line_completes_a_bag_with_the_shipped_model() {
    // `cargo xtask complete --input bag.mcap --topic /camera/points`, nothing else: the
    // shipped model, and the completion written beside where it runs.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/transsc-cpu.safetensors");
    assert!(
        shipped.is_file(),
        "{} is part of the repository",
        shipped.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let partial = camera_partial(0.0);
    write_point_cloud2_mcap(
        &dir.path().join("bag.mcap"),
        "/camera/points",
        &[(header(3), &partial)],
    )
    .unwrap();
    ok(&xtask()
        .current_dir(dir.path())
        .args([
            "complete",
            "--input",
            "bag.mcap",
            "--topic",
            "/camera/points",
        ])
        .output()
        .unwrap());
    let written = dir.path().join("bag.completed.mcap");
    let (completed, h) = read_point_cloud2_mcap(&written, "/camera/points/completed", 0).unwrap();
    assert_eq!(h, header(3));
    assert_eq!(
        completed.len(),
        512,
        "the shipped cpu model's output points"
    );
    // A trained model puts the completion around the seen patch, not anywhere in metres.
    let centre = partial.centroid().unwrap();
    let far = completed
        .points()
        .iter()
        .filter(|p| (*p - centre).norm() > 0.15)
        .count();
    assert!(far < 10, "{far} of 512 points over 15 cm from a 7 cm patch");
}

#[test]
fn complete_fuse_keeps_the_seen_points_and_adds_only_what_the_camera_could_not_see() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/transsc-cpu.safetensors");
    let dir = tempfile::tempdir().unwrap();
    let partial = camera_partial(0.0);
    let input = dir.path().join("patch.ply");
    cloud::io::write_point_cloud(&input, &partial).unwrap();
    let run = |extra: &[&str], name: &str| -> (PointCloud, serde_json::Value) {
        let output = dir.path().join(name);
        let out = complete_cmd(&shipped, &input)
            .arg("--output")
            .arg(&output)
            .args(["--json", "--fuse"])
            .args(extra)
            .output()
            .unwrap();
        let json: serde_json::Value = serde_json::from_str(&ok(&out)).unwrap();
        (cloud::io::read_point_cloud(&output).unwrap(), json)
    };
    let (fused, json) = run(&[], "fused.ply");
    let f = &json["fusion"];
    let seen = partial.len();
    assert_eq!(f["seen_points"], seen);
    assert_eq!(f["viewpoint_m"], serde_json::json!([0.0, 0.0, 0.0]));
    // The seen points come first, exactly as read.
    assert_eq!(&fused.points()[..seen], partial.points());
    let count = |k: &str| f[k].as_u64().unwrap() as usize;
    assert_eq!(
        fused.len() - seen,
        count("occluded_kept") + count("outside_kept")
    );
    assert_eq!(json["output_points"], fused.len());
    // The completion was drawn as densely as the seen points (512 per draw: one draw).
    let drawn = count("occluded_kept")
        + count("outside_kept")
        + count("free_space_dropped")
        + count("on_surface_dropped");
    assert_eq!(drawn, 512);
    assert_eq!(count("outside_dropped"), 0);
    assert!(count("free_space_dropped") + count("on_surface_dropped") > 0);
    let bad = complete_cmd(&shipped, &input)
        .arg("--whole-silhouette")
        .output()
        .unwrap();
    assert!(failed(&bad).contains("--fuse"));
    // What the camera saw through is gone: no kept point is nearer the camera than the
    // patch along a ray through the patch's middle (a 2 cm cone about the optical axis
    // through the patch, whose depth there is 0.6–0.61 m).
    for p in &fused.points()[seen..] {
        if (p.x.powi(2) + p.y.powi(2)).sqrt() < 0.01 * p.z / 0.6 {
            assert!(p.z > 0.6, "{p:?} lies in front of the seen patch");
        }
    }
    // Another viewpoint judges other rays.
    let (other, json2) = run(&["--viewpoint", "0.5,0,0"], "fused-side.ply");
    assert_eq!(
        json2["fusion"]["viewpoint_m"],
        serde_json::json!([0.5, 0.0, 0.0])
    );
    assert_ne!(other.points(), fused.points());
    // Seen from the side the patch's silhouette is a sliver, and much of the completion lies
    // outside it. As the whole silhouette: the same completion, less what lay outside.
    let f2 = &json2["fusion"];
    let count2 = |k: &str| f2[k].as_u64().unwrap() as usize;
    assert!(
        count2("outside_kept") > 0,
        "the test shows --whole-silhouette nothing"
    );
    let (whole, json_whole) = run(
        &["--viewpoint", "0.5,0,0", "--whole-silhouette"],
        "fused-side-whole.ply",
    );
    let w = &json_whole["fusion"];
    let count_whole = |k: &str| w[k].as_u64().unwrap() as usize;
    assert_eq!(count_whole("outside_kept"), 0);
    assert_eq!(count_whole("outside_dropped"), count2("outside_kept"));
    for k in ["occluded_kept", "free_space_dropped", "on_surface_dropped"] {
        assert_eq!(count_whole(k), count2(k), "{k}");
    }
    assert_eq!(whole.len(), seen + count2("occluded_kept"));
    // Every point it kept is one of the plain fusion's.
    for p in whole.points() {
        assert!(other.points().contains(p), "{p:?}");
    }
    // --viewpoint belongs to --fuse, and must be three finite numbers.
    let bad = complete_cmd(&shipped, &input)
        .args(["--viewpoint", "0,0,0"])
        .output()
        .unwrap();
    assert!(failed(&bad).contains("--fuse"));
    let bad = complete_cmd(&shipped, &input)
        .args(["--fuse", "--viewpoint", "0,nan,0"])
        .output()
        .unwrap();
    let err = failed(&bad);
    assert!(
        err.contains("--viewpoint") && err.contains("X,Y,Z"),
        "{err}"
    );
}
