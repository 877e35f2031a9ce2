//! GPG on sampled procedural objects, checked against independent references:
//! the objects' known widths, a brute-force box test of the hand against a
//! dense resample of the true surface, and hand-counted rejections.

use cloud::PointCloud;
use cloud::nalgebra::{Point3, Vector3};
use cloud::procedural::{BoxParams, CanParams, ObjectParams, generate_with};
use cloud::sampling::sample_points_uniformly;
use grasp_proposal::{Filter, GpgConfig, Grasp, GraspProposals, HandGeometry, propose_gpg};

/// A 6 × 4 × 10 cm box: x ∈ [−3, 3] cm, y ∈ [−2, 2] cm, z ∈ [0, 10] cm.
fn box_mesh() -> cloud::TriangleMesh {
    generate_with(&ObjectParams::Box(BoxParams {
        size_x: 0.06,
        size_y: 0.04,
        size_z: 0.10,
    }))
    .unwrap()
}

/// A closed cylinder of radius 3 cm about z, 10 cm tall.
fn can_mesh() -> cloud::TriangleMesh {
    generate_with(&ObjectParams::Can(CanParams {
        radius: 0.03,
        height: 0.10,
    }))
    .unwrap()
}

/// The hand's boxes written out from hand.rs's documentation, independently
/// of the crate's `HandBoxes`: is the hand-frame point inside a finger or the palm?
fn in_hand_solid(hand: &HandGeometry, width: f32, p: &Vector3<f32>) -> bool {
    let (x, y, z) = (p.x, p.y.abs(), p.z.abs());
    let hw = width / 2.0;
    if z > hand.hand_height / 2.0 {
        return false;
    }
    let finger = (0.0..=hand.hand_depth).contains(&x) && y >= hw && y <= hw + hand.finger_width;
    let palm = (-hand.finger_width..=0.0).contains(&x) && y <= hw + hand.finger_width;
    finger || palm
}

fn in_closing_region(hand: &HandGeometry, width: f32, p: &Vector3<f32>) -> bool {
    (0.0..=hand.hand_depth).contains(&p.x)
        && p.y.abs() <= width / 2.0
        && p.z.abs() <= hand.hand_height / 2.0
}

fn local(g: &Grasp, p: &Point3<f32>) -> Vector3<f32> {
    g.pose.inverse_transform_point(p).coords
}

/// Span along the closing direction of the points between the fingers.
fn closing_span(g: &Grasp, hand: &HandGeometry, points: &[Point3<f32>]) -> (usize, f32) {
    let ys: Vec<f32> = points
        .iter()
        .map(|p| local(g, p))
        .filter(|q| in_closing_region(hand, g.width, q))
        .map(|q| q.y)
        .collect();
    let lo = ys.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = ys.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    (ys.len(), hi - lo)
}

fn check_common(
    out: &GraspProposals,
    hand: &HandGeometry,
    config: &GpgConfig,
    cloud_points: &[Point3<f32>],
    dense: &[Point3<f32>],
) {
    let rejected: usize = out.rejected.values().sum();
    assert_eq!(
        out.candidates,
        out.grasps.len() + rejected,
        "{:?}",
        out.rejected
    );
    assert_eq!(out.candidates, config.num_samples * config.num_orientations);
    assert_eq!(out.origins.len(), out.grasps.len());
    for (g, o) in out.grasps.iter().zip(&out.origins) {
        assert!(
            g.width > 0.0 && g.width <= hand.max_width + 1e-6,
            "{}",
            g.width
        );
        for p in dense {
            let q = local(g, p);
            assert!(
                !in_hand_solid(hand, g.width, &q),
                "grasp at {:?} (width {}) has surface point {p:?} inside its hand at {q:?}",
                g.bottom(),
                g.width
            );
        }
        let (n, _) = closing_span(g, hand, cloud_points);
        assert!(
            n >= 1,
            "closing region of {:?} holds no cloud point",
            g.bottom()
        );
        assert!(o.points_between_fingers >= config.min_points_between_fingers);
    }
}

fn sampled(mesh: &cloud::TriangleMesh, n: usize, seed: u64) -> PointCloud {
    let c = sample_points_uniformly(mesh, n, seed).unwrap();
    PointCloud::new(c.points().to_vec())
}

#[test]
fn box_grasps_span_its_two_narrow_widths_and_clear_the_surface() {
    let mesh = box_mesh();
    let cloud = sampled(&mesh, 5000, 1);
    let dense = sampled(&mesh, 30_000, 2);
    let hand = HandGeometry::default();
    let config = GpgConfig::default();
    let out = propose_gpg(&cloud, &hand, &config).unwrap();
    eprintln!(
        "box: {} grasps, rejected {:?}",
        out.grasps.len(),
        out.rejected
    );
    check_common(&out, &hand, &config, cloud.points(), dense.points());

    // Spans measured on the dense surface sample, an independent reference
    // for the object's extent between the fingers.
    let spans: Vec<(f32, Vector3<f32>)> = out
        .grasps
        .iter()
        .map(|g| (closing_span(g, &hand, dense.points()).1, g.closing()))
        .collect();
    let across_y: Vec<&(f32, Vector3<f32>)> =
        spans.iter().filter(|(_, c)| c.y.abs() > 0.99).collect();
    let across_x: Vec<&(f32, Vector3<f32>)> =
        spans.iter().filter(|(_, c)| c.x.abs() > 0.99).collect();
    assert!(
        across_y.iter().any(|(s, _)| (s - 0.04).abs() < 0.003),
        "no grasp spans the 4 cm faces"
    );
    assert!(
        across_x.iter().any(|(s, _)| (s - 0.06).abs() < 0.003),
        "no grasp spans the 6 cm faces"
    );
    // No span can exceed the box's extent along the closing direction
    // (the support width Σ |cᵢ| sizeᵢ), whatever the tilt.
    for (s, c) in &spans {
        let extent = 0.06 * c.x.abs() + 0.04 * c.y.abs() + 0.10 * c.z.abs();
        assert!(
            *s <= extent + 0.001,
            "span {s} along {c:?} exceeds the box's {extent}"
        );
    }
    // The width is the points' span plus the clearance, unless it hit max_width.
    for (g, o) in out.grasps.iter().zip(&out.origins) {
        let (_, span) = closing_span(g, &hand, cloud.points());
        if g.width < hand.max_width {
            assert!(
                (g.width - span - config.width_clearance).abs() < 0.0035,
                "width {} vs span {span} (+{}) at {:?}",
                g.width,
                config.width_clearance,
                o.sample
            );
        }
    }
}

#[test]
fn cylinder_grasps_span_its_diameter() {
    let mesh = can_mesh();
    let cloud = sampled(&mesh, 5000, 3);
    let dense = sampled(&mesh, 30_000, 4);
    let hand = HandGeometry::default();
    let config = GpgConfig {
        seed: 7,
        ..GpgConfig::default()
    };
    let out = propose_gpg(&cloud, &hand, &config).unwrap();
    eprintln!(
        "can: {} grasps, rejected {:?}",
        out.grasps.len(),
        out.rejected
    );
    check_common(&out, &hand, &config, cloud.points(), dense.points());
    let mut across_diameter = 0;
    for g in &out.grasps {
        let c = g.closing();
        let span = closing_span(g, &hand, dense.points()).1;
        // Support width of the cylinder along c.
        let extent = 0.06 * (c.x * c.x + c.y * c.y).sqrt() + 0.10 * c.z.abs();
        assert!(
            span <= extent + 0.001,
            "span {span} along {c:?} exceeds {extent}"
        );
        if c.z.abs() < 0.05 && (span - 0.06).abs() < 0.003 {
            across_diameter += 1;
        }
    }
    assert!(
        across_diameter >= 5,
        "only {across_diameter} grasps span the 6 cm diameter"
    );
}

#[test]
fn same_seed_same_grasps_for_any_thread_count_and_other_seeds_differ() {
    let cloud = sampled(&box_mesh(), 3000, 5);
    let hand = HandGeometry::default();
    let config = GpgConfig {
        num_samples: 30,
        seed: 11,
        ..GpgConfig::default()
    };
    let a = propose_gpg(&cloud, &hand, &config).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| propose_gpg(&cloud, &hand, &config).unwrap());
    assert!(!a.grasps.is_empty());
    assert_eq!(a, b);
    let other = GpgConfig {
        seed: 12,
        ..config.clone()
    };
    let c = propose_gpg(&cloud, &hand, &other).unwrap();
    assert_ne!(a.grasps, c.grasps);
}

#[test]
fn too_small_and_too_sparse_clouds_give_zero_grasps_with_the_reason() {
    let hand = HandGeometry::default();
    let config = GpgConfig::default();
    let planned = config.num_samples * config.num_orientations;

    // Empty, one point, and a handful of points in one 3 mm voxel.
    let few: Vec<Point3<f32>> = (0..50)
        .map(|i| Point3::new(0.0001 * (i % 7) as f32, 0.0, 0.0001 * (i % 5) as f32))
        .collect();
    for cloud in [
        PointCloud::default(),
        PointCloud::new(vec![Point3::new(0.1, 0.2, 0.3)]),
        PointCloud::new(few),
    ] {
        let out = propose_gpg(&cloud, &hand, &config).unwrap();
        assert!(out.grasps.is_empty());
        assert_eq!(
            out.rejected_by(Filter::TooFewPointsInCloud),
            planned,
            "{:?}",
            out.rejected
        );
        assert_eq!(out.candidates, planned);
    }

    // All points on a line.
    let line = PointCloud::new(
        (0..200)
            .map(|i| Point3::new(0.001 * i as f32, 0.002 * i as f32, 0.0))
            .collect(),
    );
    let out = propose_gpg(&line, &hand, &config).unwrap();
    assert!(out.grasps.is_empty());
    assert_eq!(out.rejected_by(Filter::DegenerateCloud), planned);

    // 300 points 5 cm apart on a plane: no point has a neighbour within the
    // 3 cm normal radius, hence no normals, hence no frames.
    let sparse = PointCloud::new(
        (0..300)
            .map(|i| Point3::new(0.05 * (i % 20) as f32, 0.05 * (i / 20) as f32, 0.0))
            .collect(),
    );
    let out = propose_gpg(&sparse, &hand, &config).unwrap();
    assert!(out.grasps.is_empty());
    assert_eq!(
        out.rejected_by(Filter::NoNormal),
        planned,
        "{:?}",
        out.rejected
    );
}

#[test]
fn too_few_points_between_fingers_is_counted() {
    // No closing region of a 5000-point box can hold 100 000 points.
    let cloud = sampled(&box_mesh(), 5000, 9);
    let hand = HandGeometry::default();
    let config = GpgConfig {
        num_samples: 20,
        min_points_between_fingers: 100_000,
        ..GpgConfig::default()
    };
    let out = propose_gpg(&cloud, &hand, &config).unwrap();
    assert!(out.grasps.is_empty());
    assert!(
        out.rejected_by(Filter::TooFewPointsBetweenFingers) > 0,
        "{:?}",
        out.rejected
    );
    assert_eq!(out.candidates, 20 * config.num_orientations);
}

#[test]
fn objects_narrower_than_the_smallest_opening_are_too_narrow() {
    // A hand that cannot close below 5 cm: the box's 4 cm side is too narrow,
    // its 6 cm side is not.
    let cloud = sampled(&box_mesh(), 5000, 1);
    let hand = HandGeometry {
        min_width: 0.05,
        ..HandGeometry::default()
    };
    let config = GpgConfig::default();
    let out = propose_gpg(&cloud, &hand, &config).unwrap();
    assert!(out.rejected_by(Filter::TooNarrow) > 0, "{:?}", out.rejected);
    for g in &out.grasps {
        let (_, span) = closing_span(g, &hand, cloud.points());
        assert!(span >= 0.05, "kept a grasp spanning only {span}");
    }
}

#[test]
fn bad_input_is_a_typed_error_naming_what_is_wrong() {
    let hand = HandGeometry::default();
    let config = GpgConfig::default();
    let mut pts: Vec<Point3<f32>> = sampled(&box_mesh(), 500, 1).points().to_vec();
    pts[17].y = f32::NAN;
    let e = propose_gpg(&PointCloud::new(pts), &hand, &config)
        .unwrap_err()
        .to_string();
    assert!(e.contains("17"), "{e}");
    let cloud = sampled(&box_mesh(), 500, 1);
    for bad in [
        HandGeometry {
            max_width: 0.0,
            ..hand
        },
        HandGeometry {
            max_width: -0.05,
            ..hand
        },
        HandGeometry {
            finger_width: f32::INFINITY,
            ..hand
        },
        HandGeometry {
            min_width: 0.09,
            ..hand
        },
    ] {
        let e = propose_gpg(&cloud, &bad, &config).unwrap_err().to_string();
        assert!(e.contains("width"), "{e}");
    }
    let e = propose_gpg(
        &cloud,
        &hand,
        &GpgConfig {
            normal_radius: -1.0,
            ..config.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("normal_radius"), "{e}");
}

/// The box standing on the table z = 0, sampled on every face (the bottom
/// face too, as a completed or true cloud has it).
fn standing_box_cloud() -> PointCloud {
    sampled(&box_mesh(), 4000, 3)
}

#[test]
fn with_the_table_no_grasp_comes_from_below_or_reaches_into_it() {
    let cloud = standing_box_cloud();
    let hand = HandGeometry::default();
    let table = grasp_proposal::SupportPlane::from_coefficients([0.0, 0.0, 1.0, 0.0]).unwrap();
    let base = GpgConfig {
        num_samples: 150,
        normal_rotations: 4,
        seed: 4,
        ..GpgConfig::default()
    };
    let free = propose_gpg(&cloud, &hand, &base).unwrap();
    // Without the table GPG plans from below the box: the example of the issue.
    assert!(free.grasps.iter().any(|g| g.approach().z > 0.3));
    let config = GpgConfig {
        support: Some(table),
        ..base
    };
    let out = propose_gpg(&cloud, &hand, &config).unwrap();
    let rejected: usize = out.rejected.values().sum();
    assert_eq!(out.candidates, out.grasps.len() + rejected);
    assert!(out.rejected_by(Filter::Table) > 0, "{:?}", out.rejected);
    assert!(!out.grasps.is_empty(), "{:?}", out.rejected);
    // An independent check of every hand: the corners of the three boxes written out from
    // hand.rs's documentation stay above z = margin, at the grasp and 20 cm back.
    for g in &out.grasps {
        assert!(g.approach().z <= 1e-4, "from below: {:?}", g.approach());
        let w = g.width;
        let (d, f, h) = (hand.hand_depth, hand.finger_width, hand.hand_height / 2.0);
        for x in [-f, d] {
            for y in [-(w / 2.0 + f), w / 2.0 + f] {
                for z in [-h, h] {
                    let p = g.pose * Point3::new(x, y, z);
                    let back = p - g.approach() * 0.2;
                    assert!(
                        p.z >= 0.002 - 1e-5 && back.z >= 0.002 - 1e-5,
                        "hand corner {p:?} of {g:?} reaches the table"
                    );
                }
            }
        }
    }
    // Top-down grasps survive: the table stops the deepening, it does not forbid them.
    assert!(out.grasps.iter().any(|g| g.approach().z < -0.9));
}

#[test]
fn a_table_above_the_object_or_through_its_cloud_gives_no_grasp_and_says_why() {
    let cloud = standing_box_cloud();
    let hand = HandGeometry::default();
    let config = |plane: [f32; 4]| GpgConfig {
        num_samples: 50,
        support: Some(grasp_proposal::SupportPlane::from_coefficients(plane).unwrap()),
        ..GpgConfig::default()
    };
    // The plane z = 0.5 leaves the whole box below it.
    let above = propose_gpg(&cloud, &hand, &config([0.0, 0.0, 1.0, -0.5])).unwrap();
    assert!(above.grasps.is_empty());
    assert_eq!(above.rejected_by(Filter::Table), above.candidates);
    // A cloud that is all table: a flat patch in the plane z = 0.
    let patch: Vec<Point3<f32>> = (0..900)
        .map(|i| Point3::new((i % 30) as f32 * 0.003, (i / 30) as f32 * 0.003, 0.0))
        .collect();
    let flat = propose_gpg(
        &PointCloud::new(patch),
        &hand,
        &config([0.0, 0.0, 1.0, 0.0]),
    )
    .unwrap();
    assert!(flat.grasps.is_empty(), "{:?}", flat.rejected);
    let rejected: usize = flat.rejected.values().sum();
    assert_eq!(flat.candidates, rejected);
    // A zero-width approach cone is refused by name.
    let mut narrow = config([0.0, 0.0, 1.0, 0.0]);
    if let Some(t) = narrow.support.as_mut() {
        t.approach_cone_rad = 0.0;
    }
    let e = propose_gpg(&cloud, &hand, &narrow).unwrap_err().to_string();
    assert!(e.contains("approach_cone_rad"), "{e}");
}

#[test]
fn a_closing_height_beyond_the_hand_leaves_only_too_short_candidates() {
    let cloud = sampled(&box_mesh(), 4000, 5);
    let hand = HandGeometry::default();
    let base = GpgConfig {
        num_samples: 60,
        ..GpgConfig::default()
    };
    let free = propose_gpg(&cloud, &hand, &base).unwrap();
    assert!(!free.grasps.is_empty());
    // The closing region spans only ±hand_height/2 = ±1.5 cm along hand z: no cloud can
    // reach ±2.5 cm there, so every candidate that had its points is now too short.
    let tall = GpgConfig {
        min_closing_height: 0.05,
        ..base.clone()
    };
    let out = propose_gpg(&cloud, &hand, &tall).unwrap();
    assert!(out.grasps.is_empty());
    assert!(out.rejected_by(Filter::TooShort) >= free.grasps.len());
    // Within the hand's height the box, 4–10 cm across, reaches it wherever GPG held it.
    let fits = GpgConfig {
        min_closing_height: 0.02,
        ..base
    };
    let some = propose_gpg(&cloud, &hand, &fits).unwrap();
    assert!(!some.grasps.is_empty() && some.grasps.len() <= free.grasps.len());
    let bad = GpgConfig {
        min_closing_height: -1.0,
        ..GpgConfig::default()
    };
    let e = propose_gpg(&cloud, &hand, &bad).unwrap_err().to_string();
    assert!(e.contains("min_closing_height"), "{e}");
}

/// A 6 × 6 cm plate's top face 5 cm above the table, as a camera above sees it (nothing of
/// what holds it up). Planned on as seen, GPG pinches it with a finger in the space under
/// it, which the camera never saw; on the cloud filled down to the table
/// (`SupportPlane::fill_below`) no hand reaches under it. Checked against a grid filling
/// the space under the plate with the box test written out from hand.rs's documentation.
#[test]
fn filled_below_the_table_no_finger_reaches_under_what_the_camera_saw() {
    let n = 25;
    let plate: Vec<Point3<f32>> = (0..n * n)
        .map(|i| {
            let (u, v) = (
                (i % n) as f32 / (n - 1) as f32,
                (i / n) as f32 / (n - 1) as f32,
            );
            Point3::new(-0.03 + 0.06 * u, -0.03 + 0.06 * v, 0.05)
        })
        .collect();
    let under: Vec<Point3<f32>> = (0..12 * 12 * 10)
        .map(|i| {
            let (a, b, c) = (i % 12, (i / 12) % 12, i / 144);
            Point3::new(
                -0.0275 + 0.005 * a as f32,
                -0.0275 + 0.005 * b as f32,
                0.004 + 0.0045 * c as f32,
            )
        })
        .collect();
    let hand = HandGeometry::default();
    let table = grasp_proposal::SupportPlane::from_coefficients([0.0, 0.0, 1.0, 0.0]).unwrap();
    let config = GpgConfig {
        num_samples: 150,
        normal_rotations: 4,
        seed: 2,
        support: Some(table),
        ..GpgConfig::default()
    };
    let reaches_under = |g: &Grasp| {
        under
            .iter()
            .any(|p| in_hand_solid(&hand, g.width, &local(g, p)))
    };
    let seen = propose_gpg(&PointCloud::new(plate.clone()), &hand, &config).unwrap();
    assert!(
        seen.grasps.iter().any(reaches_under),
        "as seen, some grasp should reach under the plate"
    );
    let filled = table.fill_below(&plate, 0.004).unwrap();
    let out = propose_gpg(&PointCloud::new(filled), &hand, &config).unwrap();
    assert!(!out.grasps.is_empty(), "{:?}", out.rejected);
    for g in &out.grasps {
        assert!(!reaches_under(g), "{g:?} reaches under the plate");
    }
}
