//! Synthetic scenes: the renderer against analytic depth, the sensor model's
//! statistics, the YCB-Video round trip, and pairs that land on the models.

use cloud::TriangleMesh;
use cloud::camera::{PinholeCamera, look_at};
use dataset::pairs::{ModelLibrary, PairConfig, PairFrame, extract_pairs};
use dataset::synthetic::{LabeledMesh, SceneConfig, SensorModel, generate_scene, render_labeled};
use dataset::ycb::YcbFrame;
use nalgebra::{Isometry3, Point3, Vector3};

fn quad(half: f32) -> TriangleMesh {
    let v = vec![
        Point3::new(-half, -half, 0.0),
        Point3::new(half, -half, 0.0),
        Point3::new(half, half, 0.0),
        Point3::new(-half, half, 0.0),
    ];
    TriangleMesh::new(v, vec![[0, 1, 2], [0, 2, 3]]).unwrap()
}

#[test]
fn rendered_plane_matches_ray_plane_intersection() {
    let cam = PinholeCamera::ycb_video();
    let plane = quad(0.25);
    let eye = Point3::new(0.3, -0.5, 0.6);
    let pose = look_at(&eye, &Point3::new(0.05, 0.0, 0.0), &Vector3::z()).unwrap();
    let meshes = [LabeledMesh {
        mesh: &plane,
        world_from_object: Isometry3::identity(),
        label: 9,
    }];
    let view = render_labeled(&meshes, &cam, &pose).unwrap();
    let (mut hits, mut misses) = (0, 0);
    for v in 0..cam.height {
        for u in 0..cam.width {
            let i = (v * cam.width + u) as usize;
            // Camera ray with camera-z 1, so the plane hit's parameter is its depth.
            let d_cam = Vector3::new(
                (u as f32 - cam.cx) / cam.fx,
                (v as f32 - cam.cy) / cam.fy,
                1.0,
            );
            let d = pose.rotation * d_cam;
            let t = -eye.z / d.z;
            let hit = eye + d * t;
            let inside = t > 0.0 && hit.x.abs() < 0.25 && hit.y.abs() < 0.25;
            let margin =
                t > 0.0 && (hit.x.abs() - 0.25).abs() > 0.005 && (hit.y.abs() - 0.25).abs() > 0.005;
            if !margin {
                continue;
            }
            if inside {
                assert_eq!(view.label[i], 9);
                assert!(
                    (view.depth_m[i] - t).abs() < 1e-4 * t,
                    "({u},{v}): {} vs {t}",
                    view.depth_m[i]
                );
                // |cos| between the plane normal (z) and the viewing ray.
                let cos = d.normalize().z.abs();
                assert!((view.cos_incidence[i] - cos).abs() < 1e-4);
                hits += 1;
            } else {
                assert_eq!(view.depth_m[i], 0.0);
                assert_eq!(view.label[i], 0);
                misses += 1;
            }
        }
    }
    assert!(
        hits > 10_000 && misses > 1000,
        "{hits} hits, {misses} misses"
    );
}

#[test]
fn nearer_mesh_wins_the_pixel() {
    let cam = PinholeCamera::ycb_video();
    let (far, near) = (quad(1.0), quad(0.05));
    let pose = look_at(
        &Point3::new(0.0, 0.0, 1.0),
        &Point3::origin(),
        &Vector3::y(),
    )
    .unwrap();
    let lift = Isometry3::translation(0.0, 0.0, 0.3);
    let meshes = [
        LabeledMesh {
            mesh: &near,
            world_from_object: lift,
            label: 2,
        },
        LabeledMesh {
            mesh: &far,
            world_from_object: Isometry3::identity(),
            label: 1,
        },
    ];
    let view = render_labeled(&meshes, &cam, &pose).unwrap();
    let centre = (241 * cam.width + 313) as usize;
    assert_eq!(view.label[centre], 2);
    assert!((view.depth_m[centre] - 0.7).abs() < 1e-5);
    assert_eq!(view.label[0], 1);
    assert!(view.label_count(2) > 1000 && view.label_count(1) > 100_000);
}

/// A wall facing the camera at `z` metres, rendered with `sensor`.
fn wall(z: f32, sensor: &SensorModel, seed: u64) -> Vec<u16> {
    let cam = PinholeCamera::ycb_video();
    let plane = quad(5.0);
    let pose = look_at(&Point3::new(0.0, 0.0, z), &Point3::origin(), &Vector3::y()).unwrap();
    let meshes = [LabeledMesh {
        mesh: &plane,
        world_from_object: Isometry3::identity(),
        label: 1,
    }];
    let view = render_labeled(&meshes, &cam, &pose).unwrap();
    sensor.apply(&view, cam.fx, seed).unwrap().data
}

#[test]
fn sensor_noise_grows_with_depth_squared_and_quantises() {
    // Ideal sensor: only quantisation, within half a step.
    let ideal = wall(1.23456, &SensorModel::ideal(), 1);
    assert!(ideal.iter().all(|&d| d == 12346), "{:?}", &ideal[..4]);

    let sensor = SensorModel::default();
    for z in [0.6f32, 1.5, 2.5] {
        let data = wall(z, &sensor, 3);
        let errs: Vec<f64> = data.iter().map(|&d| d as f64 / 1e4 - z as f64).collect();
        let n = errs.len() as f64;
        let mean = errs.iter().sum::<f64>() / n;
        let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let expected = (0.0012 + 0.0019 * (z - 0.4) * (z - 0.4)) as f64;
        // 307200 draws: the sample std is within 1 % of σ; quantisation adds
        // step²/12 to the variance.
        let expected = (expected * expected + 1e-8 / 12.0).sqrt();
        assert!(
            (std / expected - 1.0).abs() < 0.02,
            "z {z}: std {std} vs {expected}"
        );
        assert!(mean.abs() < 1e-4, "z {z}: mean {mean}");
    }
    // Same seed, same image; another seed, another image.
    assert_eq!(wall(1.5, &sensor, 3), wall(1.5, &sensor, 3));
    assert_ne!(wall(1.5, &sensor, 3), wall(1.5, &sensor, 4));
}

#[test]
fn grazing_surfaces_drop_out() {
    let cam = PinholeCamera::ycb_video();
    let plane = quad(3.0);
    // Camera 2 cm above a plane looking along it: incidence near 90°.
    let pose = look_at(
        &Point3::new(0.0, -2.9, 0.02),
        &Point3::new(0.0, 3.0, 0.0),
        &Vector3::z(),
    )
    .unwrap();
    let meshes = [LabeledMesh {
        mesh: &plane,
        world_from_object: Isometry3::identity(),
        label: 1,
    }];
    let view = render_labeled(&meshes, &cam, &pose).unwrap();
    let out = SensorModel::default().apply(&view, cam.fx, 0).unwrap();
    let limit = (5f32).to_radians().sin();
    for (i, &d) in out.data.iter().enumerate() {
        if view.depth_m[i] > 0.0 && view.cos_incidence[i] < limit {
            assert_eq!(d, 0, "pixel {i} at cos {}", view.cos_incidence[i]);
        }
    }
    assert!(
        view.cos_incidence
            .iter()
            .filter(|&&c| c > 0.0 && c < limit)
            .count()
            > 1000
    );
}

#[test]
fn scene_frames_round_trip_and_give_aligned_pairs() {
    let config = SceneConfig {
        frames: 3,
        ..SceneConfig::default()
    };
    let scene = generate_scene(&config, 11).unwrap();
    assert!((3..=6).contains(&scene.objects.len()));
    // Objects do not overlap: bounding circles apart.
    for (i, a) in scene.objects.iter().enumerate() {
        for b in &scene.objects[i + 1..] {
            assert_ne!(a.class_index, b.class_index);
            let d = (a.world_from_object.translation.vector
                - b.world_from_object.translation.vector)
                .norm();
            assert!(d > 0.02);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let sensor = SensorModel::default();
    scene.write(dir.path(), &sensor, 5).unwrap();
    let mut library = ModelLibrary::new();
    for o in &scene.objects {
        library
            .insert_mesh(o.class_index, &o.name, &o.mesh, 2048, 1)
            .unwrap();
    }
    let mut pairs = 0;
    for i in 0..3 {
        let expected = scene
            .frame(i, &sensor, dataset::synthetic::scene::frame_seed(5, i))
            .unwrap();
        let back = YcbFrame::read(dir.path(), i as u32 + 1).unwrap();
        assert_eq!(back, expected);
        let ex = extract_pairs(
            &back,
            &library,
            &PairConfig::default(),
            &[PairFrame::Canonical],
            "s",
            i as u32,
            0,
        )
        .unwrap();
        for s in &ex.samples {
            let (_, gt) = library.get(s.class_index).unwrap();
            let mut d: Vec<f32> = s
                .partial
                .iter()
                .map(|p| {
                    let m = s.normalization.undo_point(p);
                    gt.iter()
                        .map(|q| (m - q).norm())
                        .fold(f32::INFINITY, f32::min)
                })
                .collect();
            d.sort_by(f32::total_cmp);
            assert!(
                d[d.len() / 2] < 0.01,
                "{}: median {} m",
                s.object,
                d[d.len() / 2]
            );
            pairs += 1;
        }
    }
    assert!(pairs >= 3, "{pairs}");
}

/// A 10 cm square 0.5 m from the camera in front of a wall at 1 m.
fn step_scene() -> dataset::synthetic::RenderedView {
    let cam = PinholeCamera::ycb_video();
    let (wall, square) = (quad(5.0), quad(0.05));
    let pose = look_at(
        &Point3::new(0.0, 0.0, 1.0),
        &Point3::origin(),
        &Vector3::y(),
    )
    .unwrap();
    let meshes = [
        LabeledMesh {
            mesh: &wall,
            world_from_object: Isometry3::identity(),
            label: 0,
        },
        LabeledMesh {
            mesh: &square,
            world_from_object: Isometry3::translation(0.0, 0.0, 0.5),
            label: 4,
        },
    ];
    render_labeled(&meshes, &cam, &pose).unwrap()
}

#[test]
fn projector_shadow_has_the_disparity_width() {
    let cam = PinholeCamera::ycb_video();
    let view = step_scene();
    let sensor = SensorModel {
        baseline_m: 0.075,
        ..SensorModel::ideal()
    };
    let out = sensor.apply(&view, cam.fx, 0).unwrap();
    let row = 241 * cam.width as usize;
    let last_near = (0..cam.width as usize)
        .filter(|&u| view.label[row + u] == 4)
        .max()
        .unwrap();
    // Disparity between 0.5 m and 1 m: 0.075 · fx · (1/0.5 − 1/1) ≈ 40 px.
    let width = (0.075 * cam.fx * (1.0 / 0.5 - 1.0 / 1.0)).ceil() as usize;
    for u in last_near + 1..=last_near + width {
        assert_eq!(out.data[row + u], 0, "u {u} should be in shadow");
    }
    assert_eq!(out.data[row + last_near + width + 1], 10000);
    assert_eq!(out.data[row + last_near], 5000);
    // The side away from the projector casts no shadow.
    let first_near = (0..cam.width as usize)
        .find(|&u| view.label[row + u] == 4)
        .unwrap();
    assert_eq!(out.data[row + first_near - 1], 10000);
}

#[test]
fn flying_pixels_lie_between_the_surfaces_on_the_near_edge() {
    let cam = PinholeCamera::ycb_video();
    let view = step_scene();
    let sensor = SensorModel {
        flying_pixel_probability: 1.0,
        ..SensorModel::ideal()
    };
    let out = sensor.apply(&view, cam.fx, 0).unwrap();
    let w = cam.width as usize;
    let (mut edge, mut between) = (0, 0);
    for i in 0..out.data.len() {
        let z = out.data[i];
        let (u, v) = (i % w, i / w);
        let near = view.label[i] == 4;
        let on_edge = near
            && [
                (u > 0).then(|| i - 1),
                (u + 1 < w).then(|| i + 1),
                (v > 0).then(|| i - w),
                Some(i + w),
            ]
            .iter()
            .flatten()
            .any(|&j| view.label.get(j) == Some(&0));
        if on_edge {
            edge += 1;
            assert!((5000..=10000).contains(&z), "{z}");
            between += usize::from(z > 5100);
        } else {
            // Everything else is untouched (only quantised).
            assert!(z == 5000 || z == 10000, "pixel {i}: {z}");
        }
    }
    assert!(edge > 100 && between * 10 > edge * 8, "{between} of {edge}");
}
