//! Pair extraction on the two real YCB-Video frames: the canonical partial
//! lands on the model surface (so poses are applied in the right direction),
//! and the two frame variants are the same data under the pose.

mod common;

use dataset::pairs::{ModelLibrary, PairConfig, PairFrame, SkipReason, extract_pairs};
use dataset::ycb::{YcbFrame, pose_to_isometry};
use nalgebra::Point3;

fn nearest(p: &Point3<f32>, cloud: &[Point3<f32>]) -> f32 {
    cloud
        .iter()
        .map(|q| (p - q).norm())
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn real_frames_give_aligned_pairs_in_both_frames() {
    let (Some(data), Some(models)) = (
        common::shared_data("formats/ycb_video/data"),
        common::shared_data("formats/ycb_video/models"),
    ) else {
        return;
    };
    let config = PairConfig::default();
    let library = ModelLibrary::load_ycb_video(&models, config.points).unwrap();
    assert_eq!(library.len(), 7);
    let mut pairs = 0;
    for index in [1u32, 2] {
        let frame = YcbFrame::read(&data, index).unwrap();
        let variants = [PairFrame::Canonical, PairFrame::Camera];
        let ex = extract_pairs(&frame, &library, &config, &variants, "0000", index, 7).unwrap();
        // Every annotated class with a shared model yields both variants.
        for &(cls, ref reason) in &ex.skipped {
            assert_eq!(reason, &SkipReason::NoModel, "class {cls}");
            assert!(library.get(cls).is_none());
        }
        for pair in ex.samples.chunks(2) {
            let [canonical, camera] = pair else {
                panic!("variants come in pairs")
            };
            assert_eq!(canonical.frame, PairFrame::Canonical);
            assert_eq!(camera.frame, PairFrame::Camera);
            assert_eq!(canonical.partial.len(), 2048);
            assert_eq!(canonical.complete.len(), 2048);
            assert!(canonical.kept_points <= canonical.depth_points);
            assert!(canonical.depth_points <= canonical.mask_pixels);
            // The ground truth fills the unit ball.
            let max = canonical
                .complete
                .iter()
                .map(|p| p.coords.norm())
                .fold(0.0, f32::max);
            assert!((max - 1.0).abs() < 1e-5, "{max}");

            let (_, gt) = library.get(canonical.class_index).unwrap();
            let metres =
                |s: &dataset::pairs::PairSample, p: &Point3<f32>| s.normalization.undo_point(p);
            // Canonical partial in metres lies on the model: median distance
            // to the nearest model point well under a centimetre.
            let mut d: Vec<f32> = canonical
                .partial
                .iter()
                .map(|p| nearest(&metres(canonical, p), gt))
                .collect();
            d.sort_by(f32::total_cmp);
            let median = d[d.len() / 2];
            assert!(median < 0.006, "{}: median {median} m", canonical.object);

            // canonical ↔ camera: the same points under the pose.
            let pose = pose_to_isometry(&camera.camera_from_object).unwrap();
            for (pc, pk) in camera.partial.iter().zip(&canonical.partial) {
                let a = metres(camera, pc);
                let b = pose * metres(canonical, pk);
                assert!((a - b).norm() < 1e-5, "{a} vs {b}");
            }
            for (gc, g) in camera.complete.iter().zip(gt) {
                assert!((metres(camera, gc) - pose * g).norm() < 1e-5);
            }
            pairs += 1;
        }
    }
    assert!(pairs >= 5, "{pairs} objects");
}

#[test]
fn too_few_points_are_skipped_with_the_reason() {
    let (Some(data), Some(models)) = (
        common::shared_data("formats/ycb_video/data"),
        common::shared_data("formats/ycb_video/models"),
    ) else {
        return;
    };
    let config = PairConfig {
        min_visible_points: 1_000_000,
        ..PairConfig::default()
    };
    let library = ModelLibrary::load_ycb_video(&models, config.points).unwrap();
    let frame = YcbFrame::read(&data, 1).unwrap();
    let ex = extract_pairs(
        &frame,
        &library,
        &config,
        &[PairFrame::Camera],
        "0000",
        1,
        7,
    )
    .unwrap();
    assert!(ex.samples.is_empty());
    assert!(ex.skipped.iter().any(|(_, r)| matches!(
        r,
        SkipReason::TooFewPoints {
            required: 1_000_000,
            ..
        }
    )));
}

/// Label pixels of `class` on the image's four edges, found by testing every pixel of the
/// image for lying on one: the reference for `YcbFrame::mask_border_pixels`, which walks
/// the edges.
fn border_pixels_by_scan(frame: &YcbFrame, class: u32) -> usize {
    let (w, h) = (frame.label.width as usize, frame.label.height as usize);
    frame
        .label
        .data
        .iter()
        .enumerate()
        .filter(|&(i, &l)| {
            let (u, v) = (i % w, i / w);
            l as u32 == class && (u == 0 || v == 0 || u + 1 == w || v + 1 == h)
        })
        .count()
}

#[test]
fn objects_running_off_the_image_are_skipped_only_when_asked() {
    let (Some(data), Some(models)) = (
        common::shared_data("formats/ycb_video/data"),
        common::shared_data("formats/ycb_video/models"),
    ) else {
        return;
    };
    let keep = PairConfig::default();
    assert!(
        !keep.skip_off_image,
        "off by default: old builds rebuild byte for byte"
    );
    let skip = PairConfig {
        skip_off_image: true,
        ..PairConfig::default()
    };
    let library = ModelLibrary::load_ycb_video(&models, keep.points).unwrap();
    let mut frame = YcbFrame::read(&data, 1).unwrap();
    let cut = |frame: &YcbFrame, config: &PairConfig| {
        extract_pairs(frame, &library, config, &[PairFrame::Camera], "0000", 1, 7).unwrap()
    };
    let before = cut(&frame, &keep);
    // Put one object's label on the image's last row, as if it ran off the bottom edge.
    let target = before.samples[0].class_index;
    let (w, h) = (frame.label.width as usize, frame.label.height as usize);
    for u in 100..140 {
        frame.label.data[(h - 1) * w + u] = target as u8;
    }
    for &cls in &frame.meta.cls_indexes {
        assert_eq!(
            frame.mask_border_pixels(cls),
            border_pixels_by_scan(&frame, cls),
            "class {cls}"
        );
    }
    let expected = border_pixels_by_scan(&frame, target);
    assert!(expected >= 40);

    // Without the rule the object still gives a pair; with it, it is skipped, by name.
    let kept = cut(&frame, &keep);
    assert!(kept.samples.iter().any(|s| s.class_index == target));
    let skipped = cut(&frame, &skip);
    assert!(!skipped.samples.iter().any(|s| s.class_index == target));
    assert!(skipped.skipped.contains(&(
        target,
        SkipReason::OffImage {
            border_pixels: expected
        }
    )));
    // Every other object is skipped exactly when its own label touches an edge, and the
    // pairs kept are those cut without the rule.
    for s in &kept.samples {
        let off = border_pixels_by_scan(&frame, s.class_index) > 0;
        let same = skipped
            .samples
            .iter()
            .find(|t| t.class_index == s.class_index);
        assert_eq!(same.is_none(), off, "class {}", s.class_index);
        if let Some(t) = same {
            assert_eq!(t.partial, s.partial);
            assert_eq!(t.complete, s.complete);
        }
    }
}
