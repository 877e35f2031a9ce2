//! Physically settled synthetic scenes: settling against analytic rest
//! states, determinism, mesh-model catalogues from a directory (small
//! written meshes, broken files, the real YCB scans).

mod common;

use std::path::Path;

use cloud::TriangleMesh;
use dataset::synthetic::models::convex_hull_collider;
use dataset::synthetic::physics::{DropObject, PhysicsConfig, settle_on_table};
use dataset::synthetic::{ObjectCatalog, Scene, SceneConfig, generate_scene, generate_scene_from};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Axis-aligned box `[-a, a]³` shifted by `offset` (so its frame is not at
/// its centre of mass).
fn cube(a: f32, offset: Vector3<f32>) -> TriangleMesh {
    let v = (0..8)
        .map(|i| {
            Point3::new(
                if i & 1 == 0 { -a } else { a },
                if i & 2 == 0 { -a } else { a },
                if i & 4 == 0 { -a } else { a },
            ) + offset
        })
        .collect();
    let t = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    TriangleMesh::new(v, t).unwrap()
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
