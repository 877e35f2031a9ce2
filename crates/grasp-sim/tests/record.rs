//! Recordings: written, read back with the `mcap` crate and decoded with
//! Foxglove's own message types; recording does not change a trial.

mod common;

use std::collections::BTreeMap;

use common::{side_grasp, test_box};
use foxglove::Decode;
use foxglove::schemas::{FrameTransforms, PointCloud, SceneUpdate};
use grasp_proposal::HandGeometry;
use grasp_sim::record::McapRecorder;
use grasp_sim::trial_record::{GRASP_TOPIC, SCENE_TOPIC, TF_TOPIC, TRIAL_TOPIC};
use grasp_sim::{
    BuiltinGripper, GripperModel, SimError, TrialConfig, TrialRecording, simulate_grasp,
    simulate_grasp_recorded, simulate_grasps, simulate_grasps_recorded,
};
use nalgebra::Point3;

fn parallel_jaw() -> GripperModel {
    GripperModel::builtin(BuiltinGripper::ParallelJaw).unwrap()
}

struct Read {
    topic: String,
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

fn read_all(path: &std::path::Path) -> Vec<Read> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            Read {
                topic: m.channel.topic.clone(),
                schema: schema.name.clone(),
                schema_encoding: schema.encoding.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            }
        })
        .collect()
}

#[test]
fn a_recorded_trial_reports_what_an_unrecorded_one_does() {
    let object = test_box(0.2);
    let hand = parallel_jaw();
    let dir = tempfile::tempdir().unwrap();
    let config = TrialConfig {
        seed: 3,
        ..TrialConfig::default()
    };
    // One that holds (every phase) and one that misses (cut short).
    for grasp in [side_grasp(0.0, 0.0), side_grasp(0.15, 0.0)] {
        let plain = simulate_grasp(&object, &grasp, &hand, &config).unwrap();
        let mut recorder = McapRecorder::create(dir.path().join("one.mcap")).unwrap();
        let recorded = simulate_grasp_recorded(
            &object,
            &grasp,
            &hand,
            &config,
            &mut recorder,
            &TrialRecording::default(),
        )
        .unwrap();
        recorder.finish().unwrap();
        assert_eq!(plain, recorded);
    }
}

#[test]
fn a_recording_reads_back_with_its_schemas_counts_times_and_poses() {
    let object = test_box(0.2);
    let hand = parallel_jaw();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trials.mcap");
    let config = TrialConfig {
        seed: 11,
        ..TrialConfig::default()
    };
    let grasps = [side_grasp(0.0, 0.0), side_grasp(0.15, 0.0)];
    let rate_hz = 60.0;
    let mut recorder = McapRecorder::create(&path).unwrap();
    let trials = simulate_grasps_recorded(
        &object,
        &grasps,
        &hand,
        &config,
        &mut recorder,
        rate_hz,
        &|| {},
    )
    .unwrap();
    // After the trials: a cloud and two grasp markers, as a demo would log them.
    let cloud: Vec<Point3<f32>> = (0..50)
        .map(|i| {
            Point3::new(
                i as f32 * 1e-3,
                -0.5 + i as f32 * 0.02,
                0.1 / (1 + i) as f32,
            )
        })
        .collect();
    let t_end = trials.last().unwrap().end_ns + 1;
    recorder
        .log_point_cloud("/demo/cloud", t_end, &cloud, "object")
        .unwrap();
    recorder
        .log_grasps(
            "/demo/grasps",
            t_end,
            &grasps,
            &HandGeometry::ROBOTIQ_2F85,
            "object",
        )
        .unwrap();
    // Nothing is at the path until finish renames the temporary file.
    assert!(!path.exists());
    assert_eq!(recorder.finish().unwrap(), path);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("trials.mcap")]);

    // The reports are simulate_grasps's.
    let plain = simulate_grasps(&object, &grasps, &hand, &config, &|| {});
    for (t, p) in trials.iter().zip(plain) {
        assert_eq!(t.report, p.unwrap());
    }
    assert!(trials[0].report.passed && !trials[1].report.passed);

    let messages = read_all(&path);
    let mut schema_of = BTreeMap::new();
    let mut count = BTreeMap::<String, usize>::new();
    for m in &messages {
        assert_eq!(m.message_encoding, "protobuf");
        assert_eq!(m.schema_encoding, "protobuf");
        assert_eq!(m.log_time, m.publish_time);
        schema_of.insert(m.topic.clone(), m.schema.clone());
        *count.entry(m.topic.clone()).or_default() += 1;
    }
    let expected: BTreeMap<String, String> = [
        (SCENE_TOPIC, "foxglove.SceneUpdate"),
        (TF_TOPIC, "foxglove.FrameTransforms"),
        (GRASP_TOPIC, "foxglove.SceneUpdate"),
        (TRIAL_TOPIC, "foxglove.SceneUpdate"),
        ("/demo/cloud", "foxglove.PointCloud"),
        ("/demo/grasps", "foxglove.SceneUpdate"),
    ]
    .into_iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    assert_eq!(schema_of, expected);

    // Poses at step 0, every `stride` steps and the last step of each trial.
    let stride = (1.0f32 / (rate_hz * config.dt_s)).round() as u32;
    assert_eq!(stride, 4);
    let step_m = config.approach_speed_m_s * config.dt_s;
    let tf_expected: usize = trials
        .iter()
        .map(|t| {
            let n = t.report.steps;
            // Settling is stepped; the approach's jump lands on step `j`.
            let settle = (config.settle_s / config.dt_s).round() as u32;
            let j = settle + (t.report.approach_jumped_m / step_m).round() as u32;
            let mut logged: std::collections::BTreeSet<u32> = [0, j, n].into();
            logged.extend(
                (1..=settle)
                    .chain(j + 1..=n)
                    .filter(|k| k.is_multiple_of(stride)),
            );
            logged.len()
        })
        .sum();
    assert_eq!(count[TF_TOPIC], tf_expected);
    for topic in [SCENE_TOPIC, GRASP_TOPIC, TRIAL_TOPIC] {
        assert_eq!(count[topic], 2, "{topic}");
    }
    assert_eq!(count["/demo/cloud"], 1);

    // Log times never go back, and pose samples strictly increase.
    assert!(messages.windows(2).all(|w| w[0].log_time <= w[1].log_time));
    let tf: Vec<&Read> = messages.iter().filter(|m| m.topic == TF_TOPIC).collect();
    assert!(tf.windows(2).all(|w| w[0].log_time < w[1].log_time));
    // Trial 1 starts where simulate_grasps_recorded said, after a gap.
    assert!(trials[1].start_ns > trials[0].end_ns);
    assert!(tf.iter().any(|m| m.log_time == trials[1].start_ns));
    assert_eq!(tf.first().unwrap().log_time, 0);
    let last_of_trial0 = tf.iter().rfind(|m| m.log_time <= trials[0].end_ns).unwrap();
    assert_eq!(last_of_trial0.log_time, trials[0].end_ns);

    // The first sample has the box standing on the table (centre 5 cm up,
    // unrotated); the last sample of the held trial has it lifted with the
    // hand by the report's lift.
    let object_z = |m: &Read| {
        let tfs = FrameTransforms::decode(m.data.as_slice()).unwrap();
        let t = tfs
            .transforms
            .iter()
            .find(|t| t.child_frame_id == "object")
            .unwrap();
        assert_eq!(t.parent_frame_id, "world");
        assert_eq!(tfs.transforms.len(), 1 + hand.bodies.len());
        t.translation.as_ref().unwrap().z
    };
    let z0 = object_z(tf[0]);
    assert!((z0 - 0.05).abs() < 1e-6, "{z0}");
    let z_end = object_z(last_of_trial0);
    let lift = z_end - z0;
    assert!(
        (lift - trials[0].report.object_lift_m as f64).abs() < 0.005,
        "{lift} vs {:?}",
        trials[0].report.object_lift_m
    );

    // The object entity's triangles span the box's collider.
    let scene = messages.iter().find(|m| m.topic == SCENE_TOPIC).unwrap();
    let update = SceneUpdate::decode(scene.data.as_slice()).unwrap();
    let ids: Vec<&str> = update.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids.len(), 2 + hand.bodies.len(), "{ids:?}");
    let entity = update.entities.iter().find(|e| e.id == "object").unwrap();
    assert!(entity.frame_locked);
    let tri = &entity.triangles[0];
    assert_eq!(tri.indices.len() % 3, 0);
    assert!(tri.indices.iter().all(|&i| (i as usize) < tri.points.len()));
    for axis in 0..3 {
        let c = |p: &foxglove::schemas::Point3| [p.x, p.y, p.z][axis];
        let lo = tri.points.iter().map(c).fold(f64::INFINITY, f64::min);
        let hi = tri.points.iter().map(c).fold(f64::NEG_INFINITY, f64::max);
        assert!((lo - object.aabb_min[axis] as f64).abs() < 1e-6);
        assert!((hi - object.aabb_max[axis] as f64).abs() < 1e-6);
    }

    // The point cloud decodes to the very same float32s.
    let m = messages.iter().find(|m| m.topic == "/demo/cloud").unwrap();
    let pc = PointCloud::decode(m.data.as_slice()).unwrap();
    assert_eq!(pc.frame_id, "object");
    assert_eq!(pc.point_stride, 12);
    let names: Vec<(&str, u32)> = pc
        .fields
        .iter()
        .map(|f| (f.name.as_str(), f.offset))
        .collect();
    assert_eq!(names, vec![("x", 0), ("y", 4), ("z", 8)]);
    let back: Vec<Point3<f32>> = pc
        .data
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            Point3::new(f(0), f(4), f(8))
        })
        .collect();
    assert_eq!(back, cloud);

    // Two grasp markers of 4 segments each, the first palm segment `width` long.
    let m = messages.iter().find(|m| m.topic == "/demo/grasps").unwrap();
    let update = SceneUpdate::decode(m.data.as_slice()).unwrap();
    let line = &update.entities[0].lines[0];
    assert_eq!(line.points.len(), 2 * 8);
    let (a, b) = (&line.points[0], &line.points[1]);
    let palm = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2) + (a.z - b.z).powi(2)).sqrt();
    assert!((palm - grasps[0].width as f64).abs() < 1e-6, "{palm}");
}

#[test]
fn a_missing_directory_is_an_error_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no/such/dir/out.mcap");
    let err = McapRecorder::create(&path).unwrap_err();
    match &err {
        SimError::Io { path: p, .. } => assert_eq!(p, &path),
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("no/such/dir/out.mcap"), "{err}");
}

#[test]
fn a_dropped_recorder_leaves_nothing_and_topics_keep_their_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    std::fs::write(&path, b"old").unwrap();
    let mut recorder = McapRecorder::create(&path).unwrap();
    recorder
        .log_point_cloud("/cloud", 0, &[Point3::origin()], "world")
        .unwrap();
    let err = recorder
        .log_grasps(
            "/cloud",
            1,
            &[side_grasp(0.0, 0.0)],
            &HandGeometry::ROBOTIQ_2F85,
            "world",
        )
        .unwrap_err();
    assert!(err.to_string().contains("/cloud"), "{err}");
    drop(recorder);
    // The old file is untouched and no temporary file is left.
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
