//! Contacts, force closure, Ferrari–Canny and labels against analytic cases
//! and brute force.

mod common;

use common::{box_mesh, brute_force_epsilon, hand, top_down_grasp};
use grasp_proposal::Grasp;
use grasp_quality::closure::{antipodal_force_closure, force_closure_by_wrench_hull};
use grasp_quality::ferrari_canny::{WrenchSpace, epsilon_of_wrenches, ferrari_canny_epsilon};
use grasp_quality::wrench::{ContactModel, contact_wrenches};
use grasp_quality::{
    ContactConfig, Finger, GraspContacts, ObjectForQuality, QualityConfig, QualityError,
    evaluate_grasp, find_contacts,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HX: f32 = 0.025;

fn test_box() -> ObjectForQuality {
    ObjectForQuality::new(&box_mesh(2.0 * HX, 0.08, 0.2)).unwrap()
}

fn single_ray() -> QualityConfig {
    QualityConfig {
        contacts: ContactConfig {
            rays_along_depth: 1,
            rays_along_height: 1,
            tie_tolerance: 1e-4,
        },
        reject_colliding: false,
        ..QualityConfig::default()
    }
}

#[test]
fn contacts_on_a_box_land_on_the_faces() {
    let object = test_box();
    // Pads span heights 0.275 - x for x in the pad cells of depth 0.125 / 5:
    // only the two lowest cells (heights 0.1875 and 0.1625) reach the box
    // (top at 0.2), so the contact patch centre is at height 0.175.
    let depth = hand().hand_depth;
    let grasp = top_down_grasp(0.275 - 0.5 * depth, Vector3::x(), 0.07);
    let c = find_contacts(&object, &grasp, &hand(), &ContactConfig::default()).unwrap();
    let [l, r] = *c.pair().expect("two contacts");
    assert_eq!((l.finger, r.finger), (Finger::Left, Finger::Right));
    assert!(
        (l.point - Point3::new(-0.025, 0.0, 0.175)).norm() < 1e-5,
        "{l:?}"
    );
    assert!(
        (r.point - Point3::new(0.025, 0.0, 0.175)).norm() < 1e-5,
        "{r:?}"
    );
    assert!((l.normal + Vector3::x()).norm() < 1e-9);
    assert!((r.normal - Vector3::x()).norm() < 1e-9);
    assert!((l.travel - 0.01).abs() < 1e-5 && (r.travel - 0.01).abs() < 1e-5);

    let q = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap();
    assert_eq!(q.collides, Some(false));
    assert_eq!(
        q.force_closure_mu,
        Some(0.4),
        "antipodal holds at every step"
    );
    assert!(q.ferrari_canny > 0.0);
    assert_eq!(q.class, 1);
}

#[test]
fn a_grasp_beside_the_object_has_no_contact_and_no_quality() {
    let object = test_box();
    let mut grasp = top_down_grasp(0.1, Vector3::x(), 0.07);
    grasp.pose = Translation3::new(0.5, 0.0, 0.0) * grasp.pose;
    let q = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap();
    assert_eq!(q.contacts, GraspContacts::NoContact);
    assert_eq!(q.force_closure_mu, None);
    assert_eq!((q.ferrari_canny, q.label_score, q.class), (0.0, None, 0));
}

#[test]
fn a_hand_through_the_object_is_flagged_as_colliding() {
    let object = test_box();
    // Opening narrower than the box: the fingers start inside its walls.
    let grasp = top_down_grasp(0.1, Vector3::x(), 0.03);
    let q = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap();
    assert_eq!(q.collides, Some(true));
    assert_eq!((q.class, q.label_score), (0, None));
}

/// The closing line tilted by θ about the vertical makes angle θ with both
/// face normals: force closure iff μ ≥ tan θ.
#[test]
fn force_closure_switches_at_the_friction_angle() {
    let object = test_box();
    for theta in [0.2f32, 0.5, 0.65] {
        let closing = Vector3::new(theta.cos(), theta.sin(), 0.0);
        let grasp = top_down_grasp(0.1, closing, 0.08);
        let config = single_ray();
        let c = find_contacts(&object, &grasp, &hand(), &config.contacts).unwrap();
        let pair = *c.pair().unwrap();
        let t = (theta as f64).tan();
        // Allow for the f32 pose: the angle itself is exact to ~1e-6.
        assert!(antipodal_force_closure(&pair, t * 1.001).unwrap());
        assert!(!antipodal_force_closure(&pair, t * 0.999).unwrap());
        // The label is the lowest PointNetGPD step ≥ tan θ.
        let expected = grasp_quality::FRICTION_STEPS
            .iter()
            .copied()
            .filter(|&mu| mu >= t)
            .fold(f64::INFINITY, f64::min);
        let q = evaluate_grasp(&object, &grasp, &hand(), &config).unwrap();
        assert_eq!(q.force_closure_mu, Some(expected as f32), "θ = {theta}");

        // The wrench-hull test agrees away from the linearisation band
        // μ cos(π/8) ≤ tan θ ≤ μ.
        let com = object.center_of_mass();
        let r = object.max_radius();
        let reference = grasp.approach().cast::<f64>();
        let soft = ContactModel::SoftFinger { patch_radius: 0.01 };
        let hull_closure = |mu: f64| {
            let w = contact_wrenches(&pair, &com, &reference, mu, 8, soft, 1.0 / r).unwrap();
            force_closure_by_wrench_hull(&w, 1e-6).unwrap()
        };
        assert!(
            hull_closure(t / 0.9),
            "θ = {theta}: inside the polygon cone"
        );
        assert!(
            !hull_closure(t / 1.02),
            "θ = {theta}: outside the exact cone"
        );
        // Point contacts never resist torsion about the contact line.
        let w = contact_wrenches(
            &pair,
            &com,
            &reference,
            t / 0.5,
            8,
            ContactModel::PointWithFriction,
            1.0 / r,
        )
        .unwrap();
        assert_eq!(epsilon_of_wrenches(&w).unwrap(), 0.0);
    }
}

#[test]
fn force_only_epsilon_of_an_antipodal_pair_is_the_octagon_apothem() {
    // Forces: two octagons of radius μ at ±1 along the closing line, so the
    // hull is an octagonal prism: ε = min(1, μ cos(π/8)).
    let object = test_box();
    let grasp = top_down_grasp(0.1, Vector3::x(), 0.07);
    let c = find_contacts(&object, &grasp, &hand(), &single_ray().contacts).unwrap();
    let pair = *c.pair().unwrap();
    let reference = grasp.approach().cast::<f64>();
    for mu in [0.4, 0.8, 1.6] {
        let eps = ferrari_canny_epsilon(
            &pair,
            &object.center_of_mass(),
            &reference,
            mu,
            8,
            ContactModel::PointWithFriction,
            1.0,
            WrenchSpace::ForceOnly,
        )
        .unwrap();
        let expected = (mu * (std::f64::consts::PI / 8.0).cos()).min(1.0);
        assert!(
            (eps - expected).abs() < 1e-5,
            "μ = {mu}: {eps} vs {expected}"
        );
    }
}

#[test]
fn six_d_epsilon_matches_brute_force_facet_enumeration() {
    let object = test_box();
    let grasp = top_down_grasp(0.12, Vector3::new(1.0, 0.15, 0.0), 0.08);
    let c = find_contacts(&object, &grasp, &hand(), &single_ray().contacts).unwrap();
    let pair = *c.pair().unwrap();
    let reference = grasp.approach().cast::<f64>();
    let soft = ContactModel::SoftFinger { patch_radius: 0.01 };
    let w = contact_wrenches(
        &pair,
        &object.center_of_mass(),
        &reference,
        0.8,
        6,
        soft,
        1.0 / object.max_radius(),
    )
    .unwrap();
    let eps = epsilon_of_wrenches(&w).unwrap();
    let points: Vec<Vec<f64>> = w.iter().map(|p| p.to_vec()).collect();
    let reference_eps = brute_force_epsilon(&points);
    assert!(eps > 0.0);
    assert!(
        (eps - reference_eps).abs() < 1e-5,
        "{eps} vs {reference_eps}"
    );

    // Random full-dimensional sets, origin inside or not.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for trial in 0..6 {
        let shift = if trial % 2 == 0 { 0.0 } else { 0.9 };
        let pts: Vec<[f64; 6]> = (0..13)
            .map(|_| {
                std::array::from_fn(|k| {
                    rng.random_range(-1.0..1.0) + if k == 0 { shift } else { 0.0 }
                })
            })
            .collect();
        let eps = epsilon_of_wrenches(&pts).unwrap();
        let reference_eps =
            brute_force_epsilon(&pts.iter().map(|p| p.to_vec()).collect::<Vec<_>>());
        assert!(
            (eps - reference_eps).abs() < 1e-5,
            "trial {trial}: {eps} vs {reference_eps}"
        );
    }
}

#[test]
fn epsilon_is_invariant_under_rigid_motions_and_grows_with_cone_edges() {
    use cloud::procedural::{CanParams, ObjectParams, generate_with};
    let mesh = generate_with(&ObjectParams::Can(CanParams {
        radius: 0.035,
        height: 0.12,
    }))
    .unwrap();
    let object = ObjectForQuality::new(&mesh).unwrap();
    // Off the axis and tilted, so contacts are not symmetric.
    let mut grasp = top_down_grasp(0.06, Vector3::new(0.3, 1.0, 0.0), 0.085);
    grasp.pose = Translation3::new(0.008, 0.0, 0.0) * grasp.pose;
    let config = QualityConfig {
        reject_colliding: false,
        ..QualityConfig::default()
    };
    let q = evaluate_grasp(&object, &grasp, &hand(), &config).unwrap();
    assert!(q.ferrari_canny > 0.0, "{q:?}");

    let motion = Isometry3::from_parts(
        Translation3::new(0.3, -1.2, 0.7),
        UnitQuaternion::from_euler_angles(0.4, -1.1, 2.0),
    );
    let moved = ObjectForQuality::new(&mesh.transformed(&motion)).unwrap();
    let moved_grasp = Grasp {
        pose: motion * grasp.pose,
        width: grasp.width,
    };
    let qm = evaluate_grasp(&moved, &moved_grasp, &hand(), &config).unwrap();
    assert_eq!(q.force_closure_mu, qm.force_closure_mu);
    assert!(
        (q.ferrari_canny - qm.ferrari_canny).abs() < 1e-4,
        "{q:?} vs {qm:?}"
    );

    // Cones with 16 edges contain those with 8 (same tangent frame), so ε
    // cannot shrink; likewise 32 ⊇ 16.
    let mut last = 0.0;
    for edges in [4, 8, 16, 32] {
        let cfg = QualityConfig {
            friction_cone_edges: edges,
            ..config.clone()
        };
        let e = evaluate_grasp(&object, &grasp, &hand(), &cfg)
            .unwrap()
            .ferrari_canny;
        assert!(e >= last - 1e-6, "{edges} edges: {e} < {last}");
        last = e;
    }
}

#[test]
fn evaluation_is_deterministic() {
    let object = test_box();
    let grasp = top_down_grasp(0.1, Vector3::new(1.0, 0.3, 0.0), 0.07);
    let a = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap();
    let b = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let e = ObjectForQuality::new(&cloud::TriangleMesh::default()).unwrap_err();
    assert!(e.to_string().contains("no triangles"), "{e}");
    let object = test_box();
    let mut grasp = top_down_grasp(0.1, Vector3::x(), 0.07);
    for w in [0.0, -0.01, f32::NAN] {
        grasp.width = w;
        let e = evaluate_grasp(&object, &grasp, &hand(), &QualityConfig::default()).unwrap_err();
        assert!(e.to_string().contains("grasp.width"), "{e}");
    }
    grasp.width = 0.07;
    for mu in [0.0, -0.5, f64::NAN] {
        let config = QualityConfig {
            friction_steps: vec![1.0, mu],
            ..QualityConfig::default()
        };
        let e = evaluate_grasp(&object, &grasp, &hand(), &config).unwrap_err();
        assert!(e.to_string().contains("friction_steps"), "{e}");
    }
    let c = find_contacts(&object, &grasp, &hand(), &ContactConfig::default()).unwrap();
    assert!(matches!(
        antipodal_force_closure(c.pair().unwrap(), 0.0),
        Err(QualityError::InvalidParameter {
            field: "friction coefficient",
            ..
        })
    ));
    let config = QualityConfig {
        friction_cone_edges: 2,
        ..QualityConfig::default()
    };
    assert!(matches!(
        evaluate_grasp(&object, &grasp, &hand(), &config),
        Err(QualityError::InvalidParameter {
            field: "friction_cone_edges",
            ..
        })
    ));
}

/// The oriented-box culling must not change parry's exact answer.
#[test]
fn hand_collision_agrees_with_parry_intersection_test() {
    use cloud::parry_interop::vector_to_parry;
    use grasp_quality::contacts::hand_collides;
    use parry3d::math::{Pose, Rot3, Vector as PV};
    use parry3d::shape::Cuboid;
    let mesh = cloud::procedural::ProceduralObject::Mug.generate(5);
    let object = ObjectForQuality::new(&mesh).unwrap();
    let hand = hand();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let v = |rng: &mut ChaCha8Rng, s: f32| {
        Vector3::new(
            rng.random_range(-s..s),
            rng.random_range(-s..s),
            rng.random_range(-s..s),
        )
    };
    let (mut hits, mut misses) = (0, 0);
    for _ in 0..300 {
        let bottom = Point3::from(v(&mut rng, 0.15) + Vector3::new(0.0, 0.0, 0.05));
        let Ok(g) = Grasp::from_axes(bottom, v(&mut rng, 1.0), v(&mut rng, 1.0), 0.06) else {
            continue;
        };
        let (w, fw, h) = (g.width, hand.finger_width, hand.hand_height);
        let boxes = [
            (
                Vector3::new(0.5 * hand.hand_depth, -(0.5 * w + 0.5 * fw), 0.0),
                Vector3::new(0.5 * hand.hand_depth, 0.5 * fw, 0.5 * h),
            ),
            (
                Vector3::new(0.5 * hand.hand_depth, 0.5 * w + 0.5 * fw, 0.0),
                Vector3::new(0.5 * hand.hand_depth, 0.5 * fw, 0.5 * h),
            ),
            (
                Vector3::new(-0.5 * fw, 0.0, 0.0),
                Vector3::new(0.5 * fw, 0.5 * w + fw, 0.5 * h),
            ),
        ];
        let reference = boxes.iter().any(|(c, half)| {
            let pose = g.pose * Translation3::from(*c);
            let q = pose.rotation.quaternion();
            let p = Pose::from_parts(
                vector_to_parry(&pose.translation.vector),
                Rot3::from_xyzw(q.i, q.j, q.k, q.w),
            );
            parry3d::query::intersection_test(
                &p,
                &Cuboid::new(PV::new(half.x, half.y, half.z)),
                &Pose::IDENTITY,
                object.trimesh(),
            )
            .unwrap()
            .intersecting
        });
        assert_eq!(hand_collides(&object, &g, &hand), reference, "{g:?}");
        if reference { hits += 1 } else { misses += 1 }
    }
    assert!(hits > 20 && misses > 20, "{hits} colliding, {misses} free");
}

/// A mesh wound inside out encloses negative volume: its winding is not
/// trusted, and contact normals still face the fingers (out of the object).
#[test]
fn inside_out_meshes_still_give_outward_contact_normals() {
    let (vertices, triangles) = box_mesh(2.0 * HX, 0.08, 0.2).into_parts();
    let flipped: Vec<[u32; 3]> = triangles.iter().map(|&[a, b, c]| [a, c, b]).collect();
    let object =
        ObjectForQuality::new(&cloud::TriangleMesh::new(vertices, flipped).unwrap()).unwrap();
    assert!(!object.outward_normals_trusted());
    let grasp = top_down_grasp(0.1, Vector3::x(), 0.07);
    let c = find_contacts(&object, &grasp, &hand(), &ContactConfig::default()).unwrap();
    let [l, r] = *c.pair().unwrap();
    assert!((l.normal + Vector3::x()).norm() < 1e-9 && (r.normal - Vector3::x()).norm() < 1e-9);
}
