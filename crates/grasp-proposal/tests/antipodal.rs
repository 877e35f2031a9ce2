//! The antipodal sampler on a box, against the box's known geometry: contacts
//! on opposite faces, widths equal to the face distances, no hand/box overlap.

use cloud::TriangleMesh;
use cloud::nalgebra::{Point3, Vector3};
use cloud::procedural::{BoxParams, ObjectParams, generate_with};
use cloud::sampling::sample_points_uniformly;
use grasp_proposal::{AntipodalConfig, Filter, GraspError, HandGeometry, propose_antipodal};

const HALF: [f32; 3] = [0.03, 0.02, 0.05];

/// 6 × 4 × 10 cm box centred at (0, 0, 5 cm).
fn box_mesh() -> TriangleMesh {
    generate_with(&ObjectParams::Box(BoxParams {
        size_x: 0.06,
        size_y: 0.04,
        size_z: 0.10,
    }))
    .unwrap()
}

/// Which face (axis, sign) a point on the box surface lies on, if exactly one.
fn face_of(p: &Point3<f32>) -> Option<(usize, f32)> {
    let c = [p.x, p.y, p.z - 0.05];
    let on: Vec<(usize, f32)> = (0..3)
        .filter(|&i| (c[i].abs() - HALF[i]).abs() < 1e-4)
        .map(|i| (i, c[i].signum()))
        .collect();
    (on.len() == 1).then(|| on[0])
}

#[test]
fn box_contacts_are_on_opposite_faces_at_the_box_widths() {
    let mesh = box_mesh();
    let hand = HandGeometry::default();
    let config = AntipodalConfig {
        num_samples: 150,
        num_cone_samples: 2,
        seed: 5,
        ..AntipodalConfig::default()
    };
    let out = propose_antipodal(&mesh, &hand, &config).unwrap();
    eprintln!("{} grasps, rejected {:?}", out.grasps.len(), out.rejected);
    let rejected: usize = out.rejected.values().sum();
    assert_eq!(out.candidates, out.grasps.len() + rejected);
    assert_eq!(out.candidates, 150 * 2 * config.num_approaches);
    // The z faces are 10 cm apart, beyond the 8.5 cm hand.
    assert!(out.rejected_by(Filter::TooWide) > 0);
    assert!(!out.grasps.is_empty());

    let dense = sample_points_uniformly(&mesh, 60_000, 8).unwrap();
    let mut widths_seen = [false; 2];
    for (g, o) in out.grasps.iter().zip(&out.origins) {
        let [p, q] = o.contacts.unwrap();
        let (fp, fq) = (face_of(&p).unwrap(), face_of(&q).unwrap());
        assert_eq!(fp.0, fq.0, "contacts {p:?} {q:?} not on parallel faces");
        assert_eq!(fp.1, -fq.1, "contacts {p:?} {q:?} on the same face");
        let distance = (q - p).norm();
        // Within the friction cone about a face normal the contact line may
        // tilt, so the distance is at least the face distance.
        let face_distance = 2.0 * HALF[fp.0];
        assert!(fp.0 != 2, "z faces are too far apart for the hand");
        assert!(distance >= face_distance - 1e-4);
        assert!((g.width - (distance + config.width_clearance).min(hand.max_width)).abs() < 1e-5);
        if (distance - face_distance).abs() < 1e-4 {
            widths_seen[fp.0] = true;
        }
        // The closing axis joins the contacts; the approach is perpendicular.
        assert!(g.closing().dot(&(q - p).normalize()) > 1.0 - 1e-4);
        assert!(g.approach().dot(&g.closing()).abs() < 1e-5);
        // The contacts lie between the fingers.
        for c in [p, q] {
            let l = g.pose.inverse_transform_point(&c).coords;
            assert!(l.x >= 0.0 && l.x <= hand.hand_depth && l.y.abs() <= g.width / 2.0 + 1e-5);
        }
        // No surface point inside a finger or the palm (boxes from hand.rs's doc).
        for s in dense.points() {
            let l: Vector3<f32> = g.pose.inverse_transform_point(s).coords;
            let (x, y, z) = (l.x, l.y.abs(), l.z.abs());
            let hw = g.width / 2.0;
            let inside = z <= hand.hand_height / 2.0
                && ((0.0..=hand.hand_depth).contains(&x) && y >= hw && y <= hw + hand.finger_width
                    || (-hand.finger_width..=0.0).contains(&x) && y <= hw + hand.finger_width);
            assert!(
                !inside,
                "surface point {s:?} inside the hand of grasp at {:?}",
                g.bottom()
            );
        }
    }
    assert_eq!(
        widths_seen,
        [true, true],
        "both the 6 cm and the 4 cm widths should appear"
    );
}

#[test]
fn zero_friction_keeps_only_normal_aligned_pairs_and_open_meshes_have_no_opposite() {
    let mesh = box_mesh();
    let hand = HandGeometry::default();
    // μ = 0: only the exact inward normal fits the cone, and on a box it meets
    // the opposite face head-on, so every pair passes the cone test.
    let config = AntipodalConfig {
        num_samples: 40,
        friction_coef: 0.0,
        ..AntipodalConfig::default()
    };
    let out = propose_antipodal(&mesh, &hand, &config).unwrap();
    assert_eq!(out.rejected_by(Filter::OutsideFrictionCone), 0);
    for o in &out.origins {
        let [p, q] = o.contacts.unwrap();
        let d = (q - p).norm();
        assert!((d - 0.04).abs() < 1e-4 || (d - 0.06).abs() < 1e-4, "{d}");
    }

    // A single triangle: the ray through it never meets another surface.
    let tri = TriangleMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.05, 0.0, 0.0),
            Point3::new(0.0, 0.05, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let out = propose_antipodal(&tri, &hand, &config).unwrap();
    assert!(out.grasps.is_empty());
    assert_eq!(
        out.rejected_by(Filter::NoOppositeContact),
        40 * config.num_approaches
    );

    // A thin wedge: the opposite face is tilted 45°, outside a μ = 0.5 cone.
    let wedge = TriangleMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.04, 0.0, 0.0),
            Point3::new(0.0, 0.04, 0.0),
            Point3::new(0.0, 0.0, 0.04),
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
    .unwrap();
    let out = propose_antipodal(&wedge, &hand, &AntipodalConfig::default()).unwrap();
    assert!(
        out.rejected_by(Filter::OutsideFrictionCone) > 0,
        "{:?}",
        out.rejected
    );
}

#[test]
fn same_seed_same_grasps_and_bad_input_errors() {
    let mesh = box_mesh();
    let hand = HandGeometry::default();
    let config = AntipodalConfig {
        num_samples: 30,
        num_cone_samples: 3,
        ..AntipodalConfig::default()
    };
    let a = propose_antipodal(&mesh, &hand, &config).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| propose_antipodal(&mesh, &hand, &config).unwrap());
    assert_eq!(a, b);

    let e = propose_antipodal(&TriangleMesh::default(), &hand, &config)
        .unwrap_err()
        .to_string();
    assert!(e.contains("mesh"), "{e}");
    let bad = HandGeometry {
        max_width: 0.0,
        ..hand
    };
    assert!(
        propose_antipodal(&mesh, &bad, &config)
            .unwrap_err()
            .to_string()
            .contains("max_width")
    );
    // Zero-area mesh: every triangle degenerate.
    let flat = TriangleMesh::new(vec![Point3::origin(); 3], vec![[0, 1, 2]]).unwrap();
    let e = propose_antipodal(&flat, &hand, &config);
    assert!(
        matches!(
            e,
            Err(GraspError::Cloud(_) | GraspError::InvalidInput { .. })
        ),
        "{e:?}"
    );
}

#[test]
fn a_support_plane_keeps_every_hand_above_the_table_and_plans_more_than_filtering_after() {
    // A squat 6 × 4 × 10 cm box lying on its side (4 cm tall): most approaches from the side
    // put a finger through the table, so filtering them afterwards leaves few grasps.
    let mesh = box_mesh().transformed(&cloud::nalgebra::Isometry3::rotation(
        Vector3::x() * std::f32::consts::FRAC_PI_2,
    ));
    let (lo, _) = mesh.aabb().unwrap();
    let hand = HandGeometry::default();
    let plane = grasp_proposal::SupportPlane::new(Point3::new(0.0, 0.0, lo.z), Vector3::z() * 2.0);
    let base = AntipodalConfig {
        num_samples: 150,
        seed: 2,
        ..AntipodalConfig::default()
    };
    let clears = |g: &grasp_proposal::Grasp| {
        grasp_proposal::collision::hand_clears_plane(
            g,
            &hand,
            &Point3::new(0.0, 0.0, lo.z),
            &Vector3::z(),
            0.2,
            0.002,
        )
    };
    let free = propose_antipodal(&mesh, &hand, &base).unwrap();
    let filtered_after = free.grasps.iter().filter(|g| clears(g)).count();
    let supported = propose_antipodal(
        &mesh,
        &hand,
        &AntipodalConfig {
            support: Some(plane),
            ..base.clone()
        },
    )
    .unwrap();
    assert!(supported.grasps.iter().all(clears));
    // Nothing approaches from below, and the plane's removals are counted as `table`.
    assert!(supported.grasps.iter().all(|g| g.approach().z <= 1e-4));
    assert!(supported.rejected_by(grasp_proposal::Filter::Table) > 0);
    assert!(
        supported.grasps.len() > filtered_after,
        "{} with the plane, {filtered_after} filtered afterwards",
        supported.grasps.len()
    );
    let rejected: usize = supported.rejected.values().sum();
    assert_eq!(supported.candidates, supported.grasps.len() + rejected);
    let bad = AntipodalConfig {
        support: Some(grasp_proposal::SupportPlane {
            up: [0.0; 3],
            ..plane
        }),
        ..base
    };
    let e = propose_antipodal(&mesh, &hand, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("support"), "{e}");
}

#[test]
fn a_hollow_mug_gets_grasps_around_its_body_not_only_across_its_wall() {
    use cloud::procedural::ProceduralObject;
    // The first seed whose mug fits the 8.5 cm hand with room to spare.
    let params = (0..)
        .map(|s| ProceduralObject::Mug.sample_params(s))
        .find(|p| matches!(p, cloud::procedural::ObjectParams::Mug(m) if m.outer_radius < 0.039))
        .unwrap();
    let cloud::procedural::ObjectParams::Mug(mug) = &params else {
        unreachable!()
    };
    let mesh = generate_with(&params).unwrap();
    let hand = HandGeometry::default();
    let config = AntipodalConfig {
        num_samples: 300,
        seed: 9,
        ..AntipodalConfig::default()
    };
    let out = propose_antipodal(&mesh, &hand, &config).unwrap();
    let rejected: usize = out.rejected.values().sum();
    assert_eq!(out.candidates, out.grasps.len() + rejected);
    // Around the body: both contacts on the outer wall (radius from the axis), above the
    // bottom, on opposite sides of the axis, as far apart as the diameter allows.
    let radial = |p: &Point3<f32>| (p.x * p.x + p.y * p.y).sqrt();
    let around = out
        .origins
        .iter()
        .filter(|o| {
            let [p, q] = o.contacts.unwrap();
            let outer = |p: &Point3<f32>| (radial(p) - mug.outer_radius).abs() < 2e-3;
            let mid_height = |p: &Point3<f32>| p.z > mug.bottom_thickness + 0.005;
            outer(&p)
                && outer(&q)
                && mid_height(&p)
                && mid_height(&q)
                && (q - p).norm() > 1.6 * mug.outer_radius
        })
        .count();
    assert!(around > 0, "no grasp around the body: {:?}", out.rejected);
}
