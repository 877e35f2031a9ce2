//! The BOP reader and writer: a rendered two-frame scene reads back as
//! written, millimetres become metres (checked on hand-written files), pairs
//! come out per instance (several of one object allowed), and bad files give
//! errors naming the file and field.

mod bop_fixture;

use std::path::Path;

use bop_fixture::{H, W, camera, fixture, meshes};
use dataset::DatasetError;
use dataset::bop::models::read_bop_model;
use dataset::bop::{
    BopFrame, BopScene, extract_bop_pairs, read_models_info, write_bop_models, write_scene,
};
use dataset::pairs::{ModelLibrary, PairConfig, PairFrame};
use dataset::ycb::{GrayImage, pose_to_isometry};
use nalgebra::Point3;

/// Translations go through m → mm → m; everything else must be bit-exact.
fn assert_same_frame(read: &BopFrame, written: &BopFrame) {
    let mut read = read.clone();
    let close = |a: &[[f64; 4]; 3], b: &[[f64; 4]; 3]| {
        for (ra, rb) in a.iter().zip(b) {
            assert_eq!(ra[..3], rb[..3], "rotation must be exact");
            assert!((ra[3] - rb[3]).abs() <= 1e-15 * rb[3].abs().max(1.0));
        }
    };
    for (ri, wi) in read.instances.iter_mut().zip(&written.instances) {
        close(&ri.camera_from_object, &wi.camera_from_object);
        ri.camera_from_object = wi.camera_from_object;
    }
    if let (Some(r), Some(w)) = (
        &mut read.camera.camera_from_world,
        &written.camera.camera_from_world,
    ) {
        close(r, w);
        *r = *w;
    }
    assert_eq!(&read, written);
}

#[test]
fn rendered_scene_reads_back_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let (cube, slab) = meshes();
    let frames = fixture(&cube, &slab);
    for f in &frames {
        for inst in &f.instances {
            let visible = inst
                .mask_visib
                .as_ref()
                .unwrap()
                .data
                .iter()
                .filter(|&&m| m != 0)
                .count();
            assert!(visible > 200, "fixture instance barely visible: {visible}");
        }
    }
    write_scene(dir.path(), &frames).unwrap();
    let scene = BopScene::open(dir.path()).unwrap();
    assert_eq!(scene.image_ids(), vec![0, 7]);
    for f in &frames {
        assert_same_frame(&scene.read_frame(f.image_id).unwrap(), f);
    }
    // A scene without masks or infos reads back without them.
    let bare_dir = tempfile::tempdir().unwrap();
    let mut bare = frames.clone();
    for f in &mut bare {
        for i in &mut f.instances {
            i.mask_visib = None;
            i.info = None;
        }
    }
    write_scene(bare_dir.path(), &bare).unwrap();
    assert!(!bare_dir.path().join("mask_visib").exists());
    let scene = BopScene::open(bare_dir.path()).unwrap();
    assert!(scene.gt_info.is_none());
    assert_same_frame(&scene.read_frame(7).unwrap(), &bare[1]);
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

fn write_u16(path: &Path, w: u32, h: u32, value: u16) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    dataset::ycb::write_u16_png(
        path,
        &GrayImage {
            width: w,
            height: h,
            data: vec![value; (w * h) as usize],
        },
    )
    .unwrap();
}

/// Hand-written files (not through our writer): a plane 750 mm away stored
/// as 7500 units of 0.1 mm, a pose 100 mm right, 50 mm up, 750 mm forward.
fn hand_written_scene(dir: &Path) {
    write(
        &dir.join("scene_camera.json"),
        r#"{"3": {"cam_K": [200.0, 0.0, 79.5, 0.0, 200.0, 59.5, 0.0, 0.0, 1.0], "depth_scale": 0.1}}"#,
    );
    write(
        &dir.join("scene_gt.json"),
        r#"{"3": [{"cam_R_m2c": [1, 0, 0, 0, 0, -1, 0, 1, 0], "cam_t_m2c": [100.0, -50.0, 750.0], "obj_id": 5}]}"#,
    );
    write_u16(&dir.join("depth/000003.png"), W, H, 7500);
    std::fs::create_dir_all(dir.join("mask_visib")).unwrap();
    dataset::ycb::write_u8_png(
        &dir.join("mask_visib/000003_000000.png"),
        &GrayImage {
            width: W,
            height: H,
            data: (0..W * H)
                .map(|i| if i % W < 40 { 255 } else { 0 })
                .collect(),
        },
    )
    .unwrap();
}

#[test]
fn millimetres_become_metres() {
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    let frame = BopScene::open(dir.path()).unwrap().read_frame(3).unwrap();
    assert_eq!(frame.camera.factor_depth(), 10_000.0);
    assert_eq!(frame.depth_m(10, 20), Some(0.75));
    let m = frame.instances[0].camera_from_object;
    assert_eq!([m[0][3], m[1][3], m[2][3]], [0.1, -0.05, 0.75]);
    assert_eq!(m[1][..3], [0.0, 0.0, -1.0]);
    assert_eq!(frame.instances[0].obj_id, 5);
    assert_eq!(frame.camera(), camera());
    // Back-projection through the YCB-Video form: the plane z = 0.75 m, and
    // x = (u − cx)·z/fx over the 40 masked columns.
    let labelled = frame.to_ycb_frame().unwrap();
    assert_eq!(labelled.overlap_pixels, 0);
    let cloud = labelled.frame.back_project_mask(1);
    assert_eq!(cloud.len(), (40 * H) as usize);
    for (i, p) in cloud.points().iter().enumerate() {
        let (u, v) = ((i % 40) as f32, (i / 40) as f32);
        assert!((p.z - 0.75).abs() < 1e-6);
        assert!((p.x - (u - 79.5) * 0.75 / 200.0).abs() < 1e-6);
        assert!((p.y - (v - 59.5) * 0.75 / 200.0).abs() < 1e-6);
    }
}

#[test]
fn pairs_come_per_instance_with_obj_ids() {
    let dir = tempfile::tempdir().unwrap();
    let (cube, slab) = meshes();
    let frames = fixture(&cube, &slab);
    write_scene(&dir.path().join("000001"), &frames).unwrap();
    let models_dir = dir.path().join("models");
    write_bop_models(&models_dir, &[(1, &cube), (2, &slab)]).unwrap();
    let (library, info) = dataset::bop::load_bop_models(&models_dir, 512, 9).unwrap();
    assert_eq!(library.len(), 2);
    assert_eq!(info.len(), 2);
    let scene = BopScene::open(&dir.path().join("000001")).unwrap();
    let frame = scene.read_frame(0).unwrap();
    let config = PairConfig {
        points: 512,
        ..PairConfig::default()
    };
    let ex =
        extract_bop_pairs(&frame, &library, &config, &[PairFrame::Camera], "000001", 3).unwrap();
    assert!(ex.skipped.is_empty(), "{:?}", ex.skipped);
    assert_eq!(ex.overlap_pixels, 0);
    let ids: Vec<(usize, u32)> = ex
        .samples
        .iter()
        .map(|s| (s.gt_index, s.sample.class_index))
        .collect();
    assert_eq!(ids, vec![(0, 1), (1, 2), (2, 1)]);
    assert_ne!(ex.samples[0].sample.seed, ex.samples[2].sample.seed);
    for s in &ex.samples {
        let inst = &frame.instances[s.gt_index];
        let mask = inst.mask_visib.as_ref().unwrap();
        assert_eq!(
            s.sample.mask_pixels,
            mask.data.iter().filter(|&&m| m != 0).count()
        );
        assert_eq!(s.visib_fract, inst.info.as_ref().map(|i| i.visib_fract));
        // The complete cloud is the model's ground truth placed by this
        // instance's pose, normalised.
        let (_, gt) = library.get(inst.obj_id).unwrap();
        let cam_from_obj = pose_to_isometry(&inst.camera_from_object).unwrap();
        let n = s.sample.normalization;
        for (c, g) in s.sample.complete.iter().zip(gt) {
            let expected = n.apply_point(&(cam_from_obj * g));
            assert!((c - expected).norm() < 1e-4);
        }
        // The partial lies on the instance's box surface (depth quantised
        // to 0.1 mm; back-projection error well below 1 mm).
        let obj_from_cam = cam_from_obj.inverse();
        let half = if inst.obj_id == 1 {
            [0.05f32, 0.05, 0.05]
        } else {
            [0.08, 0.04, 0.02]
        };
        for p in &s.sample.partial {
            let q = obj_from_cam * Point3::from(p.coords * n.scale + n.center.coords);
            let outside = (0..3)
                .map(|a| q[a].abs() - half[a])
                .fold(f32::MIN, f32::max);
            assert!(
                outside.abs() < 2e-3,
                "partial point {q} is {outside} m off the box"
            );
        }
    }
}

#[test]
fn models_are_read_in_metres() {
    let dir = tempfile::tempdir().unwrap();
    let (cube, slab) = meshes();
    write_bop_models(dir.path(), &[(1, &cube), (12, &slab)]).unwrap();
    let text = std::fs::read_to_string(dir.path().join("models_info.json")).unwrap();
    let raw: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        (raw["12"]["size_x"].as_f64().unwrap() - 160.0).abs() < 1e-3,
        "mm in the file"
    );
    let info = read_models_info(dir.path()).unwrap();
    let cube_info = &info[&1];
    assert!((cube_info.diameter_m - 0.1 * 3f64.sqrt()).abs() < 1e-6);
    assert!((cube_info.min_m[2] + 0.05).abs() < 1e-6);
    assert!((info[&12].size_m[1] - 0.08).abs() < 1e-6);
    let read = read_bop_model(dir.path(), 12).unwrap();
    assert_eq!(read.triangles(), slab.triangles());
    for (a, b) in read.vertices().iter().zip(slab.vertices()) {
        assert!((a - b).norm() < 1e-6);
    }
}

fn error_of(dir: &Path) -> DatasetError {
    BopScene::open(dir)
        .and_then(|s| s.read_frame(3))
        .unwrap_err()
}

#[test]
fn bad_scenes_give_errors_naming_file_and_field() {
    // Missing scene_gt.json.
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    std::fs::remove_file(dir.path().join("scene_gt.json")).unwrap();
    match error_of(dir.path()) {
        DatasetError::Io { path, .. } => assert!(path.ends_with("scene_gt.json")),
        e => panic!("{e}"),
    }

    // An annotated image without a camera.
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    write(
        &dir.path().join("scene_camera.json"),
        r#"{"4": {"cam_K": [200.0, 0.0, 79.5, 0.0, 200.0, 59.5, 0.0, 0.0, 1.0], "depth_scale": 0.1}}"#,
    );
    match error_of(dir.path()) {
        DatasetError::MissingField { path, field } => {
            assert!(path.ends_with("scene_camera.json"));
            assert!(field.starts_with("\"3\""), "{field}");
        }
        e => panic!("{e}"),
    }

    // A mask of the wrong size.
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    let mask = dir.path().join("mask_visib/000003_000000.png");
    dataset::ycb::write_u8_png(
        &mask,
        &GrayImage {
            width: W - 1,
            height: H,
            data: vec![255; ((W - 1) * H) as usize],
        },
    )
    .unwrap();
    match error_of(dir.path()) {
        DatasetError::BadField { path, field, .. } => {
            assert_eq!(path, mask);
            assert_eq!(field, "image size");
        }
        e => panic!("{e}"),
    }

    // A missing mask, when the scene has masks.
    std::fs::remove_file(&mask).unwrap();
    match error_of(dir.path()) {
        DatasetError::Io { path, .. } => assert_eq!(path, mask),
        e => panic!("{e}"),
    }

    // scene_gt_info.json listing another number of instances than scene_gt.json.
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    write(&dir.path().join("scene_gt_info.json"), r#"{"3": []}"#);
    match error_of(dir.path()) {
        DatasetError::BadField { path, field, .. } => {
            assert!(path.ends_with("scene_gt_info.json"));
            assert_eq!(field, "\"3\"");
        }
        e => panic!("{e}"),
    }

    // Malformed JSON: the syntax error's line and column.
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    write(
        &dir.path().join("scene_gt.json"),
        "{\"3\": [\n  {\"obj_id\": 5,\n   \"cam_R_m2c\": [1, 0, 0,, 0]}]}",
    );
    match error_of(dir.path()) {
        DatasetError::BadField {
            path, field, found, ..
        } => {
            assert!(path.ends_with("scene_gt.json"));
            assert_eq!(field, "JSON syntax");
            assert!(found.contains("line 3, column"), "{found}");
        }
        e => panic!("{e}"),
    }

    // Well-formed JSON with a wrong field: the key path is named.
    let cases = [
        (
            "scene_camera.json",
            r#"{"3": {"cam_K": [200.0, 0.0, 79.5, 0.0, 200.0, 59.5, 0.0, 1.0], "depth_scale": 0.1}}"#,
            "\"3\".cam_K",
        ),
        (
            "scene_gt.json",
            r#"{"3": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [1, 2, 3]}]}"#,
            "\"3\"[0].obj_id",
        ),
        (
            "scene_gt.json",
            r#"{"3": [{"cam_R_m2c": [2, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [1, 2, 3], "obj_id": 1}]}"#,
            "\"3\"[0].cam_R_m2c",
        ),
        (
            "scene_camera.json",
            r#"{"3": {"cam_K": [200.0, 0.0, 79.5, 0.0, 200.0, 59.5, 0.0, 0.0, 1.0], "depth_scale": -1}}"#,
            "\"3\".depth_scale",
        ),
    ];
    for (file, text, expected_field) in cases {
        let dir = tempfile::tempdir().unwrap();
        hand_written_scene(dir.path());
        write(&dir.path().join(file), text);
        let e = error_of(dir.path());
        let (path, field) = match &e {
            DatasetError::BadField { path, field, .. } => (path, field),
            DatasetError::MissingField { path, field } => (path, field),
            e => panic!("{e}"),
        };
        assert!(path.ends_with(file), "{e}");
        assert_eq!(field, expected_field, "{e}");
    }
}

#[test]
fn overlapping_masks_go_to_the_first_instance() {
    let dir = tempfile::tempdir().unwrap();
    hand_written_scene(dir.path());
    let mut frame = BopScene::open(dir.path()).unwrap().read_frame(3).unwrap();
    let mut second = frame.instances[0].clone();
    // Columns 30..60: 10 columns overlap the first instance's 0..40.
    second.mask_visib = Some(GrayImage {
        width: W,
        height: H,
        data: (0..W * H)
            .map(|i| if (30..60).contains(&(i % W)) { 1 } else { 0 })
            .collect(),
    });
    frame.instances.push(second);
    let labelled = frame.to_ycb_frame().unwrap();
    assert_eq!(labelled.overlap_pixels, (10 * H) as usize);
    assert_eq!(labelled.frame.mask_pixel_count(1), (40 * H) as usize);
    assert_eq!(labelled.frame.mask_pixel_count(2), (20 * H) as usize);
    assert_eq!(labelled.frame.meta.cls_indexes, vec![1, 2]);
    // No library entry for the object: both instances are skipped, named.
    let ex = extract_bop_pairs(
        &frame,
        &ModelLibrary::new(),
        &PairConfig::default(),
        &[PairFrame::Canonical],
        "s",
        0,
    )
    .unwrap();
    assert!(ex.samples.is_empty());
    assert_eq!(
        ex.skipped
            .iter()
            .map(|s| (s.gt_index, s.obj_id))
            .collect::<Vec<_>>(),
        vec![(0, 5), (1, 5)]
    );
}

#[test]
fn split_directories_list_their_scenes_in_order() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["000048", "000002"] {
        hand_written_scene(&dir.path().join(name));
    }
    std::fs::create_dir_all(dir.path().join("not_a_scene")).unwrap();
    std::fs::write(dir.path().join("README"), "x").unwrap();
    let scenes = dataset::bop::list_scenes(dir.path()).unwrap();
    let names: Vec<_> = scenes
        .iter()
        .map(|p| p.file_name().unwrap().to_owned())
        .collect();
    assert_eq!(names, ["000002", "000048"]);
    assert!(matches!(
        dataset::bop::list_scenes(&dir.path().join("missing")),
        Err(DatasetError::Io { .. })
    ));
}
