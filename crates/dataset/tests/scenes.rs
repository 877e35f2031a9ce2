//! Physically settled synthetic scenes: settling against analytic rest
//! states, determinism, mesh-model catalogues from a directory (small
//! written meshes, broken files, the real YCB scans).

mod common;

use std::path::Path;

use cloud::{FaceDiagonal, TriangleMesh};
use dataset::synthetic::models::convex_hull_collider;
use dataset::synthetic::physics::{DropObject, PhysicsConfig, settle_on_table};
use dataset::synthetic::{
    ObjectCatalog, ObjectSource, Scene, SceneConfig, SensorModel, generate_scene,
    generate_scene_from,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Axis-aligned box `[-a, a]³` shifted by `offset` (so its frame is not at
/// its centre of mass), split along the mixed diagonals: with the other split the
/// 6 mm cube renders differently and no longer warns `no_pairs`.
fn cube(a: f32, offset: Vector3<f32>) -> TriangleMesh {
    let a = Vector3::repeat(a);
    TriangleMesh::axis_aligned_box(
        Point3::from(-a + offset),
        Point3::from(a + offset),
        FaceDiagonal::Mixed,
    )
    .unwrap()
}

fn lowest_z(mesh: &TriangleMesh, pose: &Isometry3<f32>) -> f32 {
    mesh.vertices()
        .iter()
        .map(|p| (pose * p).z)
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn a_tilted_cube_settles_on_a_face_on_the_table() {
    let offset = Vector3::new(0.3, -0.2, 0.1);
    let mesh = cube(0.04, offset);
    let collider = convex_hull_collider(&mesh, Path::new("cube")).unwrap();
    let tilt = UnitQuaternion::from_euler_angles(0.5, 0.3, 0.2);
    let drop = |x: f32| DropObject {
        collider: collider.clone(),
        world_from_object: Isometry3::from_parts(
            Translation3::from(Vector3::new(x, 0.0, 0.15) - tilt * offset),
            tilt,
        ),
    };
    let config = PhysicsConfig::default();
    let settled = settle_on_table((0.6, 0.4), &[drop(0.0), drop(2.0)], &config).unwrap();
    assert!(settled.at_rest, "{settled:?}");
    // Released beyond the table edge: fell off and is dropped.
    assert!(settled.poses[1].is_none());
    let pose = settled.poses[0].unwrap();
    // Resting on a face: bottom at z = 0, centre at the half edge, one box
    // axis vertical.
    assert!(
        lowest_z(&mesh, &pose).abs() < 2e-3,
        "{}",
        lowest_z(&mesh, &pose)
    );
    let centre = pose * Point3::from(offset);
    assert!((centre.z - 0.04).abs() < 2e-3, "centre z {}", centre.z);
    let up = (0..3)
        .map(|k| (pose.rotation * Vector3::ith(k, 1.0)).z.abs())
        .fold(0.0f32, f32::max);
    assert!(up > 1.0 - 1e-3, "no box axis vertical: {up}");
}

/// Every object rests on the table (lowest point at z ≈ 0) or on another
/// object (touching it), and never sinks into the table.
fn assert_supported(scene: &Scene, tol: f32) {
    for (i, o) in scene.objects.iter().enumerate() {
        let low = lowest_z(&o.mesh, &o.world_from_object);
        assert!(low > -tol, "{} sinks {low} m into the table", o.name);
        if low > tol {
            let touching = scene.objects.iter().enumerate().any(|(j, b)| {
                j != i
                    && parry3d::query::distance(
                        &dataset::synthetic::physics::pose_to_rapier(&o.world_from_object),
                        o.collider.as_ref(),
                        &dataset::synthetic::physics::pose_to_rapier(&b.world_from_object),
                        b.collider.as_ref(),
                    )
                    .unwrap()
                    .distance
                        < tol
            });
            assert!(touching, "{} floats {low} m above the table", o.name);
        }
    }
}

/// Simulating again from the settled poses moves nothing: they are a rest state.
fn assert_at_rest(scene: &Scene, config: &PhysicsConfig, tol_m: f32) {
    let drops: Vec<DropObject> = scene
        .objects
        .iter()
        .map(|o| DropObject {
            collider: o.collider.clone(),
            world_from_object: o.world_from_object,
        })
        .collect();
    let again = settle_on_table((0.9, 0.6), &drops, config).unwrap();
    for (o, p) in scene.objects.iter().zip(&again.poses) {
        let p = p.unwrap();
        for v in o.mesh.vertices().iter().step_by(7) {
            let d = (p * v - o.world_from_object * v).norm();
            assert!(d < tol_m, "{} moved {d} m after settling", o.name);
        }
    }
}

#[test]
fn procedural_scenes_settle_supported_and_at_rest() {
    let config = SceneConfig {
        frames: 1,
        ..SceneConfig::default()
    };
    let mut lying = 0;
    for seed in 0..3 {
        let t = std::time::Instant::now();
        let scene = generate_scene(&config, seed).unwrap();
        eprintln!(
            "seed {seed}: {} objects, {} steps, at rest {}, {:?}",
            scene.objects.len(),
            scene.settle_steps,
            scene.at_rest,
            t.elapsed()
        );
        assert!(scene.at_rest);
        assert!(!scene.objects.is_empty() && scene.objects.len() <= 6);
        assert_supported(&scene, 3e-3);
        // Rapier leaves bodies on large polygonal faces jittering by about a
        // degree (see the physics module doc): 1.5 cm at a rim vertex
        // still tells a settled pose from a falling or toppling one.
        assert_at_rest(&scene, &config.physics, 0.015);
        // Not all upright: some object's frame z axis is tilted by > 10°.
        lying += scene
            .objects
            .iter()
            .filter(|o| (o.world_from_object.rotation * Vector3::z()).z < 10f32.to_radians().cos())
            .count();
    }
    assert!(lying > 0, "every object stands upright: no physics?");
}

fn pose_bits(scene: &Scene) -> Vec<u32> {
    scene
        .objects
        .iter()
        .flat_map(|o| {
            o.world_from_object
                .to_homogeneous()
                .iter()
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_scene_bit_for_bit() {
    let config = SceneConfig {
        frames: 1,
        ..SceneConfig::default()
    };
    let a = generate_scene(&config, 7).unwrap();
    let b = generate_scene(&config, 7).unwrap();
    assert_eq!(pose_bits(&a), pose_bits(&b));
    let sensor = SensorModel::default();
    assert_eq!(
        a.frame(0, &sensor, 1).unwrap(),
        b.frame(0, &sensor, 1).unwrap()
    );
    let c = generate_scene(&config, 8).unwrap();
    assert_ne!(pose_bits(&a), pose_bits(&c));
}

/// A models directory: a cube OBJ (not named textured.obj), a slab PLY and
/// an ignored text file; optionally a broken OBJ.
fn models_dir(broken: bool) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::create_dir(root.join("a_cube")).unwrap();
    cloud::io::write_triangle_mesh(
        &root.join("a_cube/cube.obj"),
        &cube(0.04, Vector3::new(0.0, 0.0, 0.04)),
    )
    .unwrap();
    std::fs::write(root.join("a_cube/notes.txt"), "not a mesh").unwrap();
    std::fs::create_dir(root.join("b_slab")).unwrap();
    let mut slab = cube(0.05, Vector3::zeros());
    let (v, t) = slab.clone().into_parts();
    slab = TriangleMesh::new(
        v.iter()
            .map(|p| Point3::new(p.x * 1.2, p.y * 0.6, p.z * 0.3))
            .collect(),
        t,
    )
    .unwrap();
    cloud::io::write_triangle_mesh(&root.join("b_slab/slab.ply"), &slab).unwrap();
    if broken {
        std::fs::create_dir(root.join("c_broken")).unwrap();
        std::fs::write(root.join("c_broken/textured.obj"), "v 1 2\nf 1 2 9\n").unwrap();
    }
    dir
}

#[test]
fn a_broken_mesh_is_an_error_naming_its_file() {
    let dir = models_dir(true);
    let err = ObjectCatalog::load_dir(dir.path()).unwrap_err().to_string();
    assert!(err.contains("c_broken/textured.obj"), "{err}");
    let (catalog, failures) = ObjectCatalog::load_dir_skipping_failures(dir.path()).unwrap();
    assert_eq!(catalog.len(), 2);
    assert_eq!(failures.len(), 1);
    assert!(failures[0].to_string().contains("c_broken/textured.obj"));
    // A directory without any mesh.
    let empty = tempfile::tempdir().unwrap();
    std::fs::create_dir(empty.path().join("x")).unwrap();
    let err = ObjectCatalog::load_dir(empty.path())
        .unwrap_err()
        .to_string();
    assert!(err.contains("x"), "{err}");
}

#[test]
fn a_model_in_millimetres_or_far_too_small_is_refused_naming_file_and_extent() {
    let dir = models_dir(false);
    let root = dir.path();
    // The 4 cm cube written in millimetres, and one of 1 mm.
    for (name, side) in [("c_in_mm", 40.0), ("d_tiny", 0.001)] {
        std::fs::create_dir(root.join(name)).unwrap();
        cloud::io::write_triangle_mesh(
            &root.join(format!("{name}/textured.obj")),
            &cube(side, Vector3::zeros()),
        )
        .unwrap();
    }
    let (catalog, failures) = ObjectCatalog::load_dir_skipping_failures(root).unwrap();
    let names: Vec<&str> = catalog.entries().iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["a_cube", "b_slab"]);
    assert_eq!(failures.len(), 2);
    let mm = failures[0].to_string();
    assert!(
        mm.contains("c_in_mm/textured.obj") && mm.contains("`extent`") && mm.contains("80 m"),
        "{mm}"
    );
    assert!(mm.contains("80 mm"), "{mm}");
    let tiny = failures[1].to_string();
    assert!(
        tiny.contains("d_tiny/textured.obj") && tiny.contains("`extent`"),
        "{tiny}"
    );
}

#[test]
fn a_models_directory_gives_labelled_settled_scenes_and_ground_truth() {
    let dir = models_dir(false);
    let catalog = ObjectCatalog::load_dir(dir.path()).unwrap();
    let names: Vec<(&str, u32)> = catalog
        .entries()
        .iter()
        .map(|e| (e.name.as_str(), e.class_index))
        .collect();
    assert_eq!(names, [("a_cube", 1), ("b_slab", 2)]);
    let ObjectSource::Mesh(m) = &catalog.entries()[0].source else {
        panic!("mesh entry expected")
    };
    assert!(m.mesh_path.ends_with("a_cube/cube.obj"));
    let config = SceneConfig {
        objects: (2, 2),
        frames: 1,
        ..SceneConfig::default()
    };
    let scene = generate_scene_from(&catalog, &config, 3).unwrap();
    assert_eq!(scene.objects.len(), 2);
    assert!(scene.at_rest);
    assert_supported(&scene, 3e-3);
    let again = generate_scene_from(&catalog, &config, 3).unwrap();
    assert_eq!(pose_bits(&scene), pose_bits(&again));
    let view = scene.render(0).unwrap();
    for o in &scene.objects {
        assert!(
            view.label_count(o.class_index as u8) > 100,
            "{} not seen",
            o.name
        );
    }
    // Ground truth from the same mesh: every point on the cube's surface.
    let library = catalog.model_library(2048, 5).unwrap();
    let (name, gt) = library.get(1).unwrap();
    assert_eq!((name, gt.len()), ("a_cube", 2048));
    for p in gt {
        let q = p - Vector3::new(0.0, 0.0, 0.04);
        let linf = q.x.abs().max(q.y.abs()).max(q.z.abs());
        assert!((linf - 0.04).abs() < 1e-5, "{p:?} is off the cube surface");
    }
    // Selection by name.
    let only = catalog.select(&["b_slab".to_string()]).unwrap();
    assert_eq!(only.entries()[0].class_index, 2);
    assert!(matches!(
        catalog.select(&["nope".to_string()]),
        Err(dataset::DatasetError::InvalidParameter {
            name: "objects",
            ..
        })
    ));
}

#[test]
fn ycb_scans_load_settle_and_render_with_labels() {
    let Some(ycb) = common::shared_data("ycb") else {
        return;
    };
    let names: Vec<String> = ["004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle"]
        .map(String::from)
        .to_vec();
    // Load only the three directories (the others' indices are unaffected:
    // indices come from the sorted directory listing).
    let all = ObjectCatalog::load_dir(&ycb).unwrap();
    let catalog = all.select(&names).unwrap();
    assert_eq!(catalog.len(), 3);
    let config = SceneConfig {
        objects: (3, 3),
        frames: 1,
        ..SceneConfig::default()
    };
    let scene = generate_scene_from(&catalog, &config, 1).unwrap();
    eprintln!(
        "{} objects kept, {} steps",
        scene.objects.len(),
        scene.settle_steps
    );
    assert_eq!(scene.objects.len(), 3);
    for o in &scene.objects {
        let low = lowest_z(&o.mesh, &o.world_from_object);
        assert!(low > -5e-3, "{} sinks {low} m into the table", o.name);
    }
    let view = scene.render(0).unwrap();
    for o in &scene.objects {
        assert!(
            view.label_count(o.class_index as u8) > 100,
            "{} not seen",
            o.name
        );
    }
}

/// Two one-frame scenes of `objects` objects each from the meshes in `models`, seed 4.
fn two_scene_models_build(
    models: &Path,
    out: &Path,
    objects: usize,
    frame: dataset::pairs::PairFrame,
) -> dataset::build::BuildConfig {
    dataset::build::BuildConfig {
        out: out.to_path_buf(),
        source: dataset::build::Source::Models {
            dir: models.to_path_buf(),
        },
        scenes: 2,
        every: 1,
        variants: vec![frame],
        seed: 4,
        pair: dataset::pairs::PairConfig::default(),
        scene: SceneConfig {
            objects: (objects, objects),
            frames: 1,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        objects: Vec::new(),
        jobs: 1,
    }
}

#[test]
fn a_dataset_builds_from_a_models_directory() {
    use dataset::build::build_dataset;
    use dataset::pairs::PairFrame;
    let models = models_dir(false);
    let out = tempfile::tempdir().unwrap();
    let config = two_scene_models_build(models.path(), out.path(), 2, PairFrame::Canonical);
    let report = build_dataset(&config, &|| {}).unwrap();
    assert!(report.samples >= 2, "{report:?}");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["source"], "models");
    for s in manifest["samples"].as_array().unwrap() {
        let (name, class) = (
            s["object"].as_str().unwrap(),
            s["class_index"].as_u64().unwrap(),
        );
        assert!(
            (name, class) == ("a_cube", 1) || (name, class) == ("b_slab", 2),
            "{name} {class}"
        );
    }
}

#[test]
fn a_convex_decomposition_keeps_one_hull_per_written_piece() {
    // The shipped hammer's collision.stl has 54 pieces (tools/simplify_scans.py counts them as
    // written); they touch, so grouping by connectivity fused them into one hull.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/ycb-val/048_hammer");
    let model = dataset::synthetic::models::MeshModel::load(&dir).unwrap();
    assert!(
        model.mesh_path.ends_with("mesh.ply"),
        "{}",
        model.mesh_path.display()
    );
    let compound = model.collider.as_compound().expect("a compound of pieces");
    assert_eq!(compound.shapes().len(), 54);
    if let Some(ycb) = common::shared_data("ycb") {
        // V-HACD's own file for a training object: 64 pieces, written one after another.
        let clamp = dataset::synthetic::models::MeshModel::load(&ycb.join("051_large_clamp"));
        let compound = clamp.unwrap().collider;
        assert_eq!(compound.as_compound().unwrap().shapes().len(), 64);
    }
}

#[test]
fn an_open_scan_and_an_object_too_small_to_see_are_warned_about_by_name() {
    use dataset::build::build_dataset;
    use dataset::pairs::PairFrame;
    let models = tempfile::tempdir().unwrap();
    let root = models.path();
    let write = |name: &str, mesh: &TriangleMesh| {
        std::fs::create_dir(root.join(name)).unwrap();
        cloud::io::write_triangle_mesh(&root.join(name).join("mesh.obj"), mesh).unwrap();
    };
    write("a_cube", &cube(0.04, Vector3::new(0.0, 0.0, 0.04)));
    // The cube without its top: the rim of the hole is four edges of one triangle each.
    let (v, mut t) = cube(0.04, Vector3::new(0.0, 0.0, 0.04)).into_parts();
    t.retain(|tri| !matches!(tri, [4, 5, 6] | [5, 7, 6]));
    write("b_open", &TriangleMesh::new(v, t).unwrap());
    // 6 mm across (in metres, so not refused): some 30 pixels at 0.6 m, below 100 points.
    write("c_tiny", &cube(0.003, Vector3::new(0.0, 0.0, 0.003)));
    let out = tempfile::tempdir().unwrap();
    let config = two_scene_models_build(root, out.path(), 3, PairFrame::Camera);
    let report = build_dataset(&config, &|| {}).unwrap();
    let kinds: Vec<(&str, &str)> = report
        .warnings
        .iter()
        .map(|w| (w.object.as_str(), w.kind.as_str()))
        .collect();
    assert!(kinds.contains(&("b_open", "open_surface")), "{kinds:?}");
    assert!(kinds.contains(&("c_tiny", "no_pairs")), "{kinds:?}");
    assert!(!kinds.contains(&("a_cube", "open_surface")), "{kinds:?}");
    let open = report
        .warnings
        .iter()
        .find(|w| w.object == "b_open")
        .unwrap();
    assert!(open.message.contains("4 boundary edges"), "{open}");
    assert!(open.to_string().contains("mesh.obj"), "{open}");
    let manifest = dataset::manifest::Manifest::read(&out.path().join("manifest.json")).unwrap();
    assert_eq!(manifest.warnings, report.warnings);
    assert!(manifest.samples.iter().all(|s| s.object != "c_tiny"));
}
