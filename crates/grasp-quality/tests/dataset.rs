//! The dataset generator's determinism, resumption and errors (the crop and
//! resampling it uses are tested with the classifier, `pointnetgpd::crop`).

mod common;

use cloud::procedural::ProceduralObject;
use grasp_quality::dataset::{
    DatasetConfig, DatasetObject, generate_grasp_dataset, object_file_name, read_grasp_file,
    remove_grasp_dataset,
};

fn small_config() -> DatasetConfig {
    DatasetConfig {
        grasps_per_object: 12,
        object_points: 3000,
        points_per_grasp: 64,
        seed: 11,
        ..DatasetConfig::default()
    }
}

fn objects() -> Vec<DatasetObject> {
    vec![
        DatasetObject::procedural(ProceduralObject::Box, 1),
        DatasetObject::procedural(ProceduralObject::Can, 2),
        DatasetObject::procedural(ProceduralObject::Bottle, 3),
    ]
}

fn read_all(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn dataset_is_deterministic_resumable_and_labelled() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let config = small_config();
    let mut seen = Vec::new();
    let summary = generate_grasp_dataset(&objects(), a.path(), &config, &mut |p| {
        seen.push((p.objects_done, p.resumed))
    })
    .unwrap();
    assert_eq!(seen, vec![(1, false), (2, false), (3, false)]);
    assert_eq!(summary.objects_written, 3);
    assert!(summary.grasps > 0);
    assert_eq!(summary.class_counts.iter().sum::<usize>(), summary.grasps);

    // Same seed, other directory and thread count: same bytes.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| generate_grasp_dataset(&objects(), b.path(), &config, &mut |_| {}))
        .unwrap();
    assert_eq!(read_all(a.path()), read_all(b.path()));

    // A killed run: the second object's file never got written.
    let second = a.path().join(object_file_name(1, &objects()[1].name));
    std::fs::remove_file(&second).unwrap();
    let mut seen = Vec::new();
    let resumed =
        generate_grasp_dataset(&objects(), a.path(), &config, &mut |p| seen.push(p.resumed))
            .unwrap();
    assert_eq!(seen, vec![true, false, true]);
    assert_eq!((resumed.objects_resumed, resumed.objects_written), (2, 1));
    assert_eq!(resumed.grasps, summary.grasps);
    assert_eq!(read_all(a.path()), read_all(b.path()));

    // Records are consistent with their labels.
    let records = read_grasp_file(&a.path().join(object_file_name(0, &objects()[0].name))).unwrap();
    assert!(!records.is_empty());
    for r in &records {
        assert!(r.points.len() == 64 || (r.points.is_empty() && r.points_in_region == 0));
        assert_eq!(r.label_score.is_some(), r.force_closure_mu.is_some());
        if let (Some(mu), Some(s)) = (r.force_closure_mu, r.label_score) {
            assert!((s - (mu as f64 + 0.01 * r.ferrari_canny)).abs() < 1e-6);
            assert_eq!(r.class, u8::from(s < 0.6));
        } else {
            assert_eq!((r.class, r.ferrari_canny), (0, 0.0));
        }
        assert_ne!(r.collides, Some(true), "colliding grasps are dropped");
        for p in &r.points {
            assert!(p[0] >= 0.0 && p[0] <= 0.125 && p[1].abs() <= 0.5 * r.width + 1e-6);
        }
    }
    assert!(records.iter().any(|r| r.force_closure_mu.is_some()));
}

#[test]
fn a_foreign_file_and_bad_config_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config();
    let objs = objects()[..1].to_vec();
    generate_grasp_dataset(&objs, dir.path(), &config, &mut |_| {}).unwrap();
    let other = DatasetConfig {
        seed: 12,
        ..config.clone()
    };
    // The manifest names the setting and both values, before anything is written.
    let e = generate_grasp_dataset(&objs, dir.path(), &other, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("manifest.json") && e.contains("seed = 11") && e.contains("has 12"),
        "{e}"
    );
    // Without the manifest the object file's own header says the same.
    let manifest = dir.path().join("manifest.json");
    let kept = std::fs::read(&manifest).unwrap();
    std::fs::remove_file(&manifest).unwrap();
    let e = generate_grasp_dataset(&objs, dir.path(), &other, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("grasps_0000_box_1.jsonl") && e.contains("config.seed = 11"),
        "{e}"
    );
    std::fs::write(&manifest, kept).unwrap();
    // Other objects at the same index: refused, the two lists named.
    let e = generate_grasp_dataset(&objects()[1..2], dir.path(), &config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("objects") && e.contains("box_1"), "{e}");
    // One more object after the recorded ones is a resume, not a mismatch.
    let more = objects()[..2].to_vec();
    let summary = generate_grasp_dataset(&more, dir.path(), &config, &mut |_| {}).unwrap();
    assert_eq!((summary.objects_resumed, summary.objects_written), (1, 1));
    // A resumed file cut short at a line boundary after it was written is not complete.
    let second = dir.path().join(object_file_name(1, &more[1].name));
    let text = std::fs::read_to_string(&second).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() > 2, "the header and at least two grasps");
    std::fs::write(&second, lines[..lines.len() - 1].join("\n") + "\n").unwrap();
    let e = generate_grasp_dataset(&more, dir.path(), &config, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("manifest.json recorded"), "{e}");
    // --force's removal leaves only foreign files; the other seed then builds.
    let foreign = dir.path().join("notes.txt");
    std::fs::write(&foreign, "mine").unwrap();
    assert_eq!(remove_grasp_dataset(dir.path()).unwrap(), 3);
    assert!(foreign.exists());
    generate_grasp_dataset(&objs, dir.path(), &other, &mut |_| {}).unwrap();
    let path = dir.path().join(object_file_name(0, &objs[0].name));
    let mut text = std::fs::read_to_string(&path).unwrap();
    text.push_str("{not json\n");
    std::fs::write(&path, text).unwrap();
    let e = read_grasp_file(&path).unwrap_err().to_string();
    assert!(
        e.contains("grasps_0000_box_1.jsonl") && e.contains("not a grasp record"),
        "{e}"
    );

    let bad = DatasetConfig {
        points_per_grasp: 0,
        ..config
    };
    let e = generate_grasp_dataset(&objs, dir.path(), &bad, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("points_per_grasp"), "{e}");
    let empty = vec![DatasetObject {
        name: "empty".into(),
        mesh: cloud::TriangleMesh::default(),
    }];
    let fresh = tempfile::tempdir().unwrap();
    let e = generate_grasp_dataset(&empty, fresh.path(), &small_config(), &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("no triangles"), "{e}");
}
