//! `cargo xtask grasps --output grasps.mcap` as a user runs it: the grasps as ROS 2 messages
//! (PoseArray, GraspArray) beside the cloud (PointCloud2), in the cloud's frame, equal to the
//! JSON's grasps; and nothing half-written when the output cannot be written.

use std::path::Path;
use std::process::{Command, Output};

use cloud::io::ros2::{read_point_cloud2_mcap, read_pose_array_mcap};
use cloud::procedural::{BoxParams, ObjectParams, generate_with};
use grasp_proposal::json::read_grasps_json;
use grasp_proposal::ros2::{CLOUD_TOPIC, GRASPS_TOPIC, grasp_topics, read_grasp_array_mcap};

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
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// 1500 points on a 5 × 6 × 10 cm box standing on the table z = 0.
fn box_cloud(dir: &Path) -> String {
    let size = BoxParams {
        size_x: 0.05,
        size_y: 0.06,
        size_z: 0.10,
    };
    let mesh = generate_with(&ObjectParams::Box(size)).unwrap();
    let cloud = cloud::sampling::sample_points_uniformly(&mesh, 1500, 3).unwrap();
    let path = dir.join("box.ply");
    cloud::io::write_point_cloud(&path, &cloud).unwrap();
    path.to_str().unwrap().to_owned()
}

const PLAN: [&str; 6] = ["--table", "0,0,1,0", "--top", "6", "--samples", "60"];

#[test]
fn grasps_mcap_holds_the_jsons_grasps_as_ros2_messages_in_the_clouds_frame() {
    let dir = tempfile::tempdir().unwrap();
    let input = box_cloud(dir.path());
    let json = dir.path().join("g.json");
    let mcap = dir.path().join("g.MCAP");
    let mut args = vec!["grasps", "--input", &input];
    args.extend(PLAN);
    let mut with_json = args.clone();
    with_json.extend(["--output", json.to_str().unwrap()]);
    ok(&xtask(&with_json));
    let mut with_mcap = args.clone();
    with_mcap.extend([
        "--output",
        mcap.to_str().unwrap(),
        "--frame-id",
        "table_link",
    ]);
    let stderr = ok(&xtask(&with_mcap));
    assert!(stderr.contains("/transsc/grasps/poses"), "{stderr}");

    let file = read_grasps_json(&json).unwrap();
    assert!(!file.grasps.is_empty());
    let (poses_topic, array_topic) = grasp_topics(GRASPS_TOPIC);
    let poses = read_pose_array_mcap(&mcap, &poses_topic, 0).unwrap();
    let array = read_grasp_array_mcap(&mcap, &array_topic, 0).unwrap();
    let (cloud, header) = read_point_cloud2_mcap(&mcap, CLOUD_TOPIC, 0).unwrap();
    assert_eq!(header.frame_id, "table_link");
    assert_eq!(poses.header, header);
    assert_eq!(array.header, header);
    assert_eq!(cloud.len(), 1500);
    assert_eq!(poses.poses, array.poses);
    assert_eq!(array.poses.len(), file.grasps.len());
    assert_eq!(array.widths.len(), file.grasps.len());
    assert_eq!(array.scores.len(), file.grasps.len());
    assert_eq!(array.finger_length, 0.125f32 as f64);
    for (i, (g, p)) in file.grasps.iter().zip(&array.poses).enumerate() {
        for k in 0..3 {
            assert_eq!(p.position[k], g.position[k] as f64, "grasp {i} position");
        }
        // JSON [w, x, y, z]; ROS x, y, z, w, renormalised in f64: equal to f32 precision.
        let [w, x, y, z] = g.rotation;
        for (a, b) in p.orientation.iter().zip([x, y, z, w]) {
            assert!((a - b as f64).abs() < 1e-6, "grasp {i}: {p:?} vs {g:?}");
        }
        assert!(p.orientation_norm_error() < 1e-12);
        assert_eq!(array.widths[i], g.width as f64);
        assert_eq!(array.scores[i], g.score.unwrap() as f64);
    }

    // Without --frame-id the frame is `cloud`; the same run gives the same bytes.
    let again = dir.path().join("again.mcap");
    let mut default_frame = args.clone();
    default_frame.extend(["--output", again.to_str().unwrap()]);
    ok(&xtask(&default_frame));
    let (_, header) = read_point_cloud2_mcap(&again, CLOUD_TOPIC, 0).unwrap();
    assert_eq!(header.frame_id, "cloud");
    let first = std::fs::read(&again).unwrap();
    ok(&xtask(&default_frame));
    assert_eq!(std::fs::read(&again).unwrap(), first);
}

#[test]
fn an_unwritable_mcap_output_leaves_nothing_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let input = box_cloud(dir.path());
    let missing = dir.path().join("no-such-dir").join("g.mcap");
    let mut args = vec![
        "grasps",
        "--input",
        &input,
        "--output",
        missing.to_str().unwrap(),
    ];
    args.extend(PLAN);
    let out = xtask(&args);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("g.mcap"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["box.ply"], "nothing but the input");

    // --frame-id only means something for an .mcap output.
    let json = dir.path().join("g.json");
    let out = xtask(&[
        "grasps",
        "--input",
        &input,
        "--output",
        json.to_str().unwrap(),
        "--frame-id",
        "x",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--frame-id"), "{stderr}");
    assert!(!json.exists());
}
