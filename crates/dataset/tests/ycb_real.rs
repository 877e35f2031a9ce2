//! The two real YCB-Video frames of the shared data read correctly.

mod common;

use std::collections::BTreeSet;

use dataset::ycb::{YcbFrame, class_name};

#[test]
fn real_frames_read_with_consistent_fields() {
    let Some(dir) = common::shared_data("formats/ycb_video/data") else {
        return;
    };
    for index in [1u32, 2] {
        let frame = YcbFrame::read(&dir, index).unwrap();
        let m = &frame.meta;
        println!(
            "{index}: cls {:?} factor {} K {:?}",
            m.cls_indexes, m.factor_depth, m.intrinsic_matrix
        );
        assert_eq!((frame.depth.width, frame.depth.height), (640, 480));
        assert!((m.intrinsic_matrix[0][0] - 1066.778).abs() < 1e-3);
        assert!((m.intrinsic_matrix[1][1] - 1067.487).abs() < 1e-3);
        assert!((m.intrinsic_matrix[0][2] - 312.9869).abs() < 1e-3);
        assert!((m.intrinsic_matrix[1][2] - 241.3109).abs() < 1e-3);
        assert_eq!(m.factor_depth, 10000.0);
        assert_eq!(m.poses.len(), m.cls_indexes.len());

        // The label image shows exactly the annotated classes (plus background),
        // and the box file names the same objects.
        let labels: BTreeSet<u32> = frame
            .label
            .data
            .iter()
            .map(|&l| l as u32)
            .filter(|&l| l != 0)
            .collect();
        let classes: BTreeSet<u32> = m.cls_indexes.iter().copied().collect();
        assert_eq!(labels, classes);
        let boxes = std::fs::read_to_string(dir.join(format!("{index:06}-box.txt"))).unwrap();
        let box_names: BTreeSet<&str> = boxes
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .collect();
        let meta_names: BTreeSet<&str> = m
            .cls_indexes
            .iter()
            .map(|&c| class_name(c).unwrap())
            .collect();
        assert_eq!(box_names, meta_names);

        // Every object's mask back-projects to points whose centroid is near
        // the object's pose translation (objects are ≲ 0.3 m across).
        for (k, &cls) in m.cls_indexes.iter().enumerate() {
            let partial = frame.back_project_mask(cls);
            assert!(partial.len() > 100, "class {cls}: {} points", partial.len());
            let pose = m.camera_from_object(k).unwrap();
            let c = partial.centroid().unwrap();
            let t = pose.translation.vector;
            let dist = (c.coords - t).norm();
            assert!(
                dist < 0.15,
                "class {cls}: centroid {c} vs pose {t}: {dist} m"
            );
            assert!(partial.points().iter().all(|p| p.z > 0.2 && p.z < 3.0));
        }
    }
}
