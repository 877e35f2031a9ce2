//! The view augmentation keeps a partial the surface a camera sees: rendering the transformed
//! object must give the transformed partial back (an independent reference, the renderer),
//! while a transform that is not about the camera centre must not.

use cloud::TriangleMesh;
use cloud::camera::PinholeCamera;
use cloud::procedural::ProceduralObject;
use dataset::augment::{ViewAugmentation, ViewTransform, transform_flat};
use dataset::manifest::SampleRecord;
use dataset::synthetic::render::{LabeledMesh, render_labeled};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The labelled pixels back-projected (camera frame, metres).
fn visible_points(mesh: &TriangleMesh, camera: &PinholeCamera) -> Vec<Point3<f32>> {
    let meshes = [LabeledMesh {
        mesh,
        world_from_object: Isometry3::identity(),
        label: 1,
    }];
    let view = render_labeled(&meshes, camera, &Isometry3::identity()).unwrap();
    let mut points = Vec::new();
    for v in 0..view.height {
        for u in 0..view.width {
            let k = (v * view.width + u) as usize;
            if view.label[k] == 1 {
                points.push(camera.back_project(u as f32, v as f32, view.depth_m[k]));
            }
        }
    }
    points
}

/// Share of `a` farther than `tol` from every point of `b` (brute force).
fn share_unmatched(a: &[Point3<f32>], b: &[Point3<f32>], tol: f32) -> f64 {
    let far = a
        .iter()
        .filter(|p| b.iter().all(|q| (*p - q).norm() > tol))
        .count();
    far as f64 / a.len() as f64
}

/// A mug (handle and cavity: self-occlusion) placed in front of the camera, tilted.
fn scene_mesh() -> TriangleMesh {
    let mug = ProceduralObject::Mug.generate(3);
    let pose = Isometry3::from_parts(
        Translation3::new(0.08, -0.03, 0.55),
        UnitQuaternion::from_euler_angles(-1.9, 0.4, 0.7),
    );
    mapped(&mug, |p| pose * p)
}

fn mapped(mesh: &TriangleMesh, f: impl Fn(&Point3<f32>) -> Point3<f32>) -> TriangleMesh {
    TriangleMesh::new(
        mesh.vertices().iter().map(f).collect(),
        mesh.triangles().to_vec(),
    )
    .unwrap()
}

fn centroid(points: &[Point3<f32>]) -> Vector3<f64> {
    points
        .iter()
        .map(|p| p.coords.cast::<f64>())
        .sum::<Vector3<f64>>()
        / points.len() as f64
}

/// A small camera keeps the brute-force comparison quick.
fn camera() -> PinholeCamera {
    PinholeCamera {
        width: 160,
        height: 120,
        fx: 160.0,
        fy: 160.0,
        cx: 80.0,
        cy: 60.0,
    }
}

fn check_view_is_preserved(t: ViewTransform) -> f64 {
    let mesh = scene_mesh();
    let camera = camera();
    let seen = visible_points(&mesh, &camera);
    assert!(seen.len() > 500, "the mug covers {} pixels", seen.len());
    let linear = t
        .camera_linear(&centroid(mesh.vertices()))
        .unwrap()
        .cast::<f32>();
    let moved: Vec<Point3<f32>> = seen
        .iter()
        .map(|p| Point3::from(linear * p.coords))
        .collect();
    let seen_after = visible_points(&mapped(&mesh, |p| Point3::from(linear * p.coords)), &camera);
    // Pixels are ~3.5 mm apart at 0.55 m: 6 mm covers a pixel's spread and rasterisation.
    share_unmatched(&moved, &seen_after, 0.006).max(share_unmatched(&seen_after, &moved, 0.006))
}

#[test]
fn scale_mirror_and_roll_keep_the_view_of_the_transformed_object() {
    let t = ViewTransform {
        axis_scale: Vector3::new(1.2, 0.85, 1.1),
        mirror: true,
        roll_rad: 0.3,
    };
    let unmatched = check_view_is_preserved(t);
    assert!(
        unmatched < 0.02,
        "{:.1} % of points unmatched",
        100.0 * unmatched
    );
}

#[test]
fn a_rotation_about_the_object_is_caught_by_the_same_check() {
    // Rotating about the object's own vertical axis shows the camera another side: the
    // transformed partial is not what the camera sees, and the check must say so.
    let mesh = scene_mesh();
    let camera = camera();
    let seen = visible_points(&mesh, &camera);
    let c = centroid(mesh.vertices()).cast::<f32>();
    let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1.6);
    let spin = |p: &Point3<f32>| Point3::from(r * (p.coords - c) + c);
    let moved: Vec<Point3<f32>> = seen.iter().map(spin).collect();
    let seen_after = visible_points(&mapped(&mesh, spin), &camera);
    let unmatched = share_unmatched(&moved, &seen_after, 0.006);
    assert!(unmatched > 0.2, "only {:.1} % unmatched", 100.0 * unmatched);
}

fn record(frame_variant: &str, camera_from_object: [[f64; 4]; 3]) -> SampleRecord {
    let json = serde_json::json!({
        "object": "mug", "class_index": 1, "split": "train", "scene": "0000", "frame": 1,
        "frame_variant": frame_variant, "shard": "0000", "index": 0,
        "center": [0.05, -0.02, 0.6], "scale": 0.07,
        "camera_from_object": camera_from_object, "visible_fraction": null,
        "mask_pixels": 0, "depth_points": 0, "kept_points": 0, "seed": 0, "schema_version": 1,
    });
    serde_json::from_value(json).unwrap()
}

#[test]
fn the_stored_map_is_the_camera_map_in_normalised_units() {
    // A canonical sample: object frame rotated and shifted from the camera's.
    let pose = Isometry3::from_parts(
        Translation3::new(0.1, 0.02, 0.7),
        UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
    );
    let h = pose.to_homogeneous().cast::<f64>();
    let rows = std::array::from_fn(|r| std::array::from_fn(|c| h[(r, c)]));
    let t = ViewTransform {
        axis_scale: Vector3::new(0.8, 1.25, 1.1),
        mirror: true,
        roll_rad: -0.4,
    };
    for rec in [record("camera", rows), record("canonical", rows)] {
        let pose64 = if rec.frame_variant == "camera" {
            nalgebra::Matrix4::identity()
        } else {
            h
        };
        let to_camera = |p: &[f32]| {
            let m = Vector3::new(p[0], p[1], p[2]).cast::<f64>() * f64::from(rec.scale)
                + Vector3::from(rec.center).cast::<f64>();
            pose64.transform_point(&Point3::from(m)).coords
        };
        let center_camera = to_camera(&[0.0, 0.0, 0.0]);
        let linear: Matrix3<f64> = t.camera_linear(&center_camera).unwrap();
        let points = [0.3f32, -0.7, 0.2, -0.9, 0.1, 0.5, 0.0, 0.0, 0.0];
        let mut stored = points;
        transform_flat(&t.stored_affine(&rec).unwrap(), &mut stored);
        for (before, after) in points.chunks(3).zip(stored.chunks(3)) {
            let expected = linear * to_camera(before);
            let got = to_camera(after);
            assert!((expected - got).norm() < 1e-6, "{expected} vs {got}");
        }
        // The identity leaves the stored points alone.
        let mut same = points;
        transform_flat(
            &ViewTransform::identity().stored_affine(&rec).unwrap(),
            &mut same,
        );
        for (a, b) in points.iter().zip(&same) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}

#[test]
fn draws_stay_in_range_follow_the_seed_and_bad_ranges_are_named() {
    let aug = ViewAugmentation {
        axis_scale: 1.3,
        mirror_probability: 0.5,
        roll_rad: 0.2,
    };
    aug.validate().unwrap();
    let draws = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..200).map(|_| aug.draw(&mut rng)).collect::<Vec<_>>()
    };
    let a = draws(7);
    assert_eq!(a, draws(7));
    assert_ne!(a, draws(8));
    for t in &a {
        assert!(t.axis_scale.iter().all(|&s| (1.0 / 1.3..=1.3).contains(&s)));
        assert!(t.roll_rad.abs() <= 0.2);
    }
    let mirrored = a.iter().filter(|t| t.mirror).count();
    assert!((70..130).contains(&mirrored), "{mirrored} of 200 mirrored");
    let none = ViewAugmentation::none();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    assert_eq!(none.draw(&mut rng), ViewTransform::identity());
    for (bad, field) in [
        (
            ViewAugmentation {
                axis_scale: 0.5,
                ..aug
            },
            "axis_scale",
        ),
        (
            ViewAugmentation {
                mirror_probability: 1.5,
                ..aug
            },
            "mirror_probability",
        ),
        (
            ViewAugmentation {
                roll_rad: f32::NAN,
                ..aug
            },
            "roll_rad",
        ),
    ] {
        let message = bad.validate().unwrap_err().to_string();
        assert!(message.contains(field), "{message}");
    }
}
