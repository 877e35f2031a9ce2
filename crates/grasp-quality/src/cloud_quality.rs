//! Analytic quality on a point cloud, when no mesh exists (a completed or partial view).
//!
//! A finger closing along the hand's y axis first meets the point of the closing region
//! nearest to it: the left finger (at −y, moving +y) the points of smallest y, the right
//! finger those of largest y. Each contact is the centroid of the points within
//! `contact_band` of that extreme, and its outward normal is the PCA normal of the cloud
//! within `normal_radius` of the contact, turned to face the finger (the surface a finger
//! meets first faces it). A contact whose neighbourhood is a line or a single spot has no
//! normal and is not a contact. From the contacts on, the quality is the mesh path's
//! ([`quality_from_contacts`]): PointNetGPD's friction steps, Ferrari–Canny ε, label and
//! class; the centre of mass is the cloud's centroid and the torque scale 1/(largest
//! distance from it), the cloud's stand-ins for the mesh's.
//!
//! The collision test is GPG's: any cloud point inside a finger or the palm, grown by
//! `collision_margin`. Metres throughout.

use cloud::kdtree::KdTree;
use grasp_proposal::collision::{grasp_collides_with_points, to_hand_frame};
use grasp_proposal::{FingerSpans, Grasp, HandGeometry};
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

use crate::contacts::{Contact, Finger, GraspContacts};
use crate::error::{QualityError, Result, check_positive};
use crate::quality::{GraspQuality, QualityConfig, quality_from_contacts};
use crate::wrench::TorqueScale;

/// How contacts are read off a cloud (metres).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CloudContactConfig {
    /// Points within this distance of a finger's first point form its contact. Default 0.002.
    pub contact_band: f32,
    /// Radius of the PCA neighbourhood of a contact normal. Default 0.01.
    pub normal_radius: f32,
    /// Cloud points are balls of this radius in the collision test. Default 0.002.
    pub collision_margin: f32,
}

impl Default for CloudContactConfig {
    fn default() -> Self {
        CloudContactConfig {
            contact_band: 0.002,
            normal_radius: 0.01,
            collision_margin: 0.002,
        }
    }
}

/// A cloud prepared once for scoring many grasps: kd-tree, centroid, radius.
pub struct CloudForQuality {
    points: Vec<Point3<f32>>,
    tree: KdTree,
    centroid: Point3<f64>,
    max_radius: f64,
}

impl CloudForQuality {
    /// Errors when the cloud has fewer than 3 points or a non-finite one.
    pub fn new(points: &[Point3<f32>]) -> Result<CloudForQuality> {
        if points.len() < 3 {
            return Err(QualityError::InvalidInput {
                what: "cloud".into(),
                message: format!("{} points; analytic scoring needs at least 3", points.len()),
            });
        }
        if let Some(i) = points
            .iter()
            .position(|p| p.coords.iter().any(|c| !c.is_finite()))
        {
            return Err(QualityError::InvalidInput {
                what: "cloud".into(),
                message: format!("point {i} is not finite: {:?}", points[i]),
            });
        }
        let n = points.len() as f64;
        let centroid = Point3::from(
            points
                .iter()
                .fold(Vector3::<f64>::zeros(), |s, p| s + p.coords.cast::<f64>())
                / n,
        );
        let max_radius = points
            .iter()
            .map(|p| (p.coords.cast::<f64>() - centroid.coords).norm())
            .fold(0.0, f64::max);
        Ok(CloudForQuality {
            points: points.to_vec(),
            tree: KdTree::build(points),
            centroid,
            max_radius,
        })
    }

    /// The cloud's points, as given.
    pub fn points(&self) -> &[Point3<f32>] {
        &self.points
    }

    /// The centroid, standing in for the centre of mass (metres).
    pub fn centroid(&self) -> Point3<f64> {
        self.centroid
    }

    /// Largest distance from the centroid to a point (metres).
    pub fn max_radius(&self) -> f64 {
        self.max_radius
    }

    /// The unit PCA normal of the points within `radius` of `at`, or `None` when they are
    /// fewer than 3 or lie on a line.
    fn normal_at(&self, at: &Point3<f32>, radius: f32) -> Option<Vector3<f64>> {
        let near = self.tree.within_radius_unsorted(at, radius);
        if near.len() < 3 {
            return None;
        }
        let mean = near.iter().fold(Vector3::<f64>::zeros(), |s, &(i, _)| {
            s + self.points[i].coords.cast()
        }) / near.len() as f64;
        let mut cov = Matrix3::<f64>::zeros();
        for &(i, _) in &near {
            let d = self.points[i].coords.cast::<f64>() - mean;
            cov += d * d.transpose();
        }
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        // A line (two vanishing eigenvalues) has no plane.
        let scale = eig.eigenvalues[order[2]].max(1e-30);
        if eig.eigenvalues[order[1]] / scale < 1e-6 {
            return None;
        }
        Some(eig.eigenvectors.column(order[0]).into_owned().normalize())
    }
}

/// The contacts of `grasp` on the cloud, one finger per side spanning the hand's height
/// ([`FingerSpans::whole`]); see the module documentation.
pub fn find_contacts_in_cloud(
    cloud: &CloudForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    config: &CloudContactConfig,
) -> GraspContacts {
    find_finger_contacts_in_cloud(cloud, grasp, hand, &FingerSpans::whole(hand), config)
}

/// The contacts of `grasp` on the cloud with each finger where `fingers` says it is: a
/// finger meets the first points of the closing region within its own z span, and a side
/// with several fingers presses only if every one of them meets a point. Such a side's
/// contact is its fingers' as one: their mean point and the unit mean of their normals (two
/// equal parallel forces act as their sum at the midpoint), `None` when the normals cancel.
/// With [`FingerSpans::whole`] this is [`find_contacts_in_cloud`].
pub fn find_finger_contacts_in_cloud(
    cloud: &CloudForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    fingers: &FingerSpans,
    config: &CloudContactConfig,
) -> GraspContacts {
    let (half_w, half_h) = (0.5 * grasp.width, 0.5 * hand.hand_height);
    let inside: Vec<(usize, Vector3<f32>)> = cloud
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| (i, to_hand_frame(grasp, p)))
        .filter(|(_, q)| {
            q.x >= 0.0 && q.x <= hand.hand_depth && q.y.abs() <= half_w && q.z.abs() <= half_h
        })
        .collect();
    let closing = grasp.closing().cast::<f64>();
    // One finger: the points of its span nearest to it, their centroid and PCA normal.
    let finger_contact = |finger: Finger, [lo, hi]: [f32; 2]| -> Option<Contact> {
        let span: Vec<&(usize, Vector3<f32>)> = inside
            .iter()
            .filter(|(_, q)| q.z >= lo && q.z <= hi)
            .collect();
        let ys = span.iter().map(|(_, q)| q.y);
        let extreme = match finger {
            Finger::Left => ys.fold(f32::INFINITY, f32::min),
            Finger::Right => ys.fold(f32::NEG_INFINITY, f32::max),
        };
        if !extreme.is_finite() {
            return None;
        }
        let band: Vec<usize> = span
            .iter()
            .filter(|(_, q)| (q.y - extreme).abs() <= config.contact_band)
            .map(|(i, _)| *i)
            .collect();
        let centre = band.iter().fold(Vector3::<f64>::zeros(), |s, &i| {
            s + cloud.points[i].coords.cast()
        }) / band.len() as f64;
        let point = Point3::from(centre);
        let mut normal = cloud.normal_at(&point.cast::<f32>(), config.normal_radius)?;
        // Outward faces the finger: −closing for the left finger, +closing for the right.
        let towards_finger = match finger {
            Finger::Left => -closing,
            Finger::Right => closing,
        };
        if normal.dot(&towards_finger) < 0.0 {
            normal = -normal;
        }
        let travel = match finger {
            Finger::Left => (extreme + half_w) as f64,
            Finger::Right => (half_w - extreme) as f64,
        };
        Some(Contact {
            finger,
            point,
            normal,
            travel,
        })
    };
    let side_contact = |finger: Finger, spans: &[[f32; 2]]| -> Option<Contact> {
        let each: Vec<Contact> = spans
            .iter()
            .map(|&span| finger_contact(finger, span))
            .collect::<Option<_>>()?;
        // A side without fingers presses nothing (and a mean over none would be NaN).
        match each.as_slice() {
            [] => return None,
            [one] => return Some(*one),
            _ => {}
        }
        let n = each.len() as f64;
        let mean = |f: &dyn Fn(&Contact) -> Vector3<f64>| {
            each.iter().fold(Vector3::zeros(), |s, c| s + f(c)) / n
        };
        Some(Contact {
            finger,
            point: Point3::from(mean(&|c| c.point.coords)),
            normal: mean(&|c| c.normal).try_normalize(1e-9)?,
            travel: each.iter().map(|c| c.travel).sum::<f64>() / n,
        })
    };
    if inside.is_empty() {
        return GraspContacts::NoContact;
    }
    match (
        side_contact(Finger::Left, &fingers.left),
        side_contact(Finger::Right, &fingers.right),
    ) {
        (Some(l), Some(r)) => GraspContacts::TwoContacts([l, r]),
        (Some(c), None) | (None, Some(c)) => GraspContacts::OneContact(c),
        (None, None) => GraspContacts::NoContact,
    }
}

/// [`crate::evaluate_grasp`] on a cloud: contacts by [`find_contacts_in_cloud`], collision
/// by the cloud points (when `quality.reject_colliding`), then the same friction steps, ε,
/// label and class.
pub fn evaluate_grasp_on_cloud(
    cloud: &CloudForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    contacts: &CloudContactConfig,
    quality: &QualityConfig,
) -> Result<GraspQuality> {
    let fingers = FingerSpans::whole(hand);
    evaluate_finger_grasp_on_cloud(cloud, grasp, hand, &fingers, contacts, quality)
}

/// [`evaluate_grasp_on_cloud`] with each finger's contact read within its own span
/// ([`find_finger_contacts_in_cloud`]). Errors also when `fingers` is invalid.
pub fn evaluate_finger_grasp_on_cloud(
    cloud: &CloudForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    fingers: &FingerSpans,
    contacts: &CloudContactConfig,
    quality: &QualityConfig,
) -> Result<GraspQuality> {
    quality.validate()?;
    hand.validate()?;
    fingers.validate()?;
    check_positive("contact_band", contacts.contact_band as f64)?;
    check_positive("normal_radius", contacts.normal_radius as f64)?;
    if !(grasp.width.is_finite() && grasp.width > 0.0) {
        return Err(QualityError::InvalidParameter {
            field: "width",
            expected: "a finite grasp width > 0 m",
            found: grasp.width.to_string(),
        });
    }
    let found = find_finger_contacts_in_cloud(cloud, grasp, hand, fingers, contacts);
    let collides = quality
        .reject_colliding
        .then(|| grasp_collides_with_points(grasp, hand, &cloud.points, contacts.collision_margin));
    let torque_scale = match quality.torque_scale {
        TorqueScale::InverseObjectRadius => 1.0 / cloud.max_radius.max(1e-9),
        TorqueScale::PerMetre(s) => s,
    };
    quality_from_contacts(
        found,
        collides,
        &cloud.centroid,
        torque_scale,
        grasp,
        quality,
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use cloud::procedural::{BoxParams, ObjectParams, generate_with};
    use cloud::sampling::sample_points_uniformly;

    fn box_mesh() -> cloud::TriangleMesh {
        generate_with(&ObjectParams::Box(BoxParams {
            size_x: 0.05,
            size_y: 0.08,
            size_z: 0.1,
        }))
        .unwrap()
    }

    /// A grasp from above (approach −z), closing along x across the 5 cm faces.
    pub(crate) fn grasp_across_x() -> Grasp {
        Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.15),
            -Vector3::z(),
            Vector3::x(),
            0.07,
        )
        .unwrap()
    }

    #[test]
    fn box_contacts_land_on_the_faces_with_outward_normals() {
        let pts = sample_points_uniformly(&box_mesh(), 20_000, 1).unwrap();
        let c = CloudForQuality::new(pts.points()).unwrap();
        let GraspContacts::TwoContacts([l, r]) = find_contacts_in_cloud(
            &c,
            &grasp_across_x(),
            &HandGeometry::default(),
            &Default::default(),
        ) else {
            panic!("expected two contacts");
        };
        assert!((l.point.x + 0.025).abs() < 1.5e-3, "{:?}", l.point);
        assert!((r.point.x - 0.025).abs() < 1.5e-3, "{:?}", r.point);
        assert!(
            l.normal.x < -0.99 && r.normal.x > 0.99,
            "{:?} {:?}",
            l.normal,
            r.normal
        );
        assert!((l.travel - 0.01).abs() < 2e-3 && (r.travel - 0.01).abs() < 2e-3);
    }

    /// Three vertical faces as a 1 mm × 2 mm grid, z ∈ [0.11, 0.14]: the right face at
    /// x = 0.025 for |y| ≤ `half_y`, the left face at x = −0.025 for y ∈ [0, `half_y`] and at
    /// x = −0.015 for y ∈ [−`half_y`, 0): a step in the left face.
    pub(crate) fn stepped_faces(half_y: f32) -> Vec<Point3<f32>> {
        let n = (half_y * 1000.0).round() as i32;
        let mut pts = Vec::new();
        for iy in -n..=n {
            let y = iy as f32 * 1e-3;
            for iz in 0..=15 {
                let z = 0.11 + iz as f32 * 2e-3;
                pts.push(Point3::new(0.025, y, z));
                pts.push(Point3::new(if y >= 0.0 { -0.025 } else { -0.015 }, y, z));
            }
        }
        pts
    }

    /// A 3-finger layout in the hand frame of [`grasp_across_x`] (hand z = −world y): the
    /// pair on the left at z = ±3 cm, the lone finger on the right at z = 0, in a hand 9 cm
    /// tall.
    pub(crate) fn three_fingers() -> (HandGeometry, FingerSpans) {
        let hand = HandGeometry {
            hand_height: 0.09,
            ..HandGeometry::default()
        };
        let spans = FingerSpans {
            left: vec![[0.0175, 0.0425], [-0.0425, -0.0175]],
            right: vec![[-0.0125, 0.0125]],
        };
        (hand, spans)
    }

    #[test]
    fn each_finger_meets_the_points_of_its_own_span() {
        let (hand, spans) = three_fingers();
        let c = CloudForQuality::new(&stepped_faces(0.045)).unwrap();
        let config = CloudContactConfig::default();
        // One finger per side: the left contact is the face nearest it, at x = −0.025.
        let GraspContacts::TwoContacts([l, _]) =
            find_contacts_in_cloud(&c, &grasp_across_x(), &hand, &config)
        else {
            panic!("expected two contacts");
        };
        assert!((l.point.x + 0.025).abs() < 1e-6, "{:?}", l.point);
        assert!(l.point.y > 0.0, "{:?}", l.point);
        // The pair: one finger on each level of the step (world y = ±3 cm), pressing as
        // one at their midpoint; the lone finger on the right face at y = 0.
        let GraspContacts::TwoContacts([l, r]) =
            find_finger_contacts_in_cloud(&c, &grasp_across_x(), &hand, &spans, &config)
        else {
            panic!("expected two contacts");
        };
        assert!((l.point.x + 0.020).abs() < 1e-6, "{:?}", l.point);
        assert!(l.point.y.abs() < 1e-3, "{:?}", l.point);
        assert!(l.normal.x < -0.999 && r.normal.x > 0.999, "{l:?} {r:?}");
        assert!((l.travel - 0.015).abs() < 1e-6, "{}", l.travel);
        assert!(
            (r.point.x - 0.025).abs() < 1e-6 && r.point.y.abs() < 1e-3,
            "{r:?}"
        );
        // A post 2 cm wide: only the lone finger meets it, though one-finger-a-side boxes
        // find both faces.
        let post = CloudForQuality::new(&stepped_faces(0.01)).unwrap();
        assert_eq!(
            find_contacts_in_cloud(&post, &grasp_across_x(), &hand, &config).count(),
            2
        );
        let GraspContacts::OneContact(r) =
            find_finger_contacts_in_cloud(&post, &grasp_across_x(), &hand, &spans, &config)
        else {
            panic!("expected the lone finger's contact only");
        };
        assert_eq!(r.finger, Finger::Right);
        // A side given no finger has no contact, rather than a mean over none.
        let no_left = FingerSpans {
            left: vec![],
            ..spans.clone()
        };
        let GraspContacts::OneContact(r) =
            find_finger_contacts_in_cloud(&c, &grasp_across_x(), &hand, &no_left, &config)
        else {
            panic!("expected the right side's contact only");
        };
        assert_eq!(r.finger, Finger::Right);
        // Invalid spans are refused by the evaluation, naming the side.
        let bad = FingerSpans {
            right: vec![],
            ..spans
        };
        let e = evaluate_finger_grasp_on_cloud(
            &c,
            &grasp_across_x(),
            &hand,
            &bad,
            &config,
            &QualityConfig::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("right"), "{e}");
    }

    /// The two side faces of a short wedge, as a 1 mm grid: x = ±(0.025 + (z − 0.005)·tan θ)
    /// for z ∈ [0, 0.01], y ∈ [−0.04, 0.04]. A grasp closing along x has its contact line
    /// along x and the outward normals θ off it, so it is in force closure exactly when
    /// μ ≥ tan θ.
    fn wedge_faces(tan_theta: f32) -> Vec<Point3<f32>> {
        let mut pts = Vec::new();
        for iz in 0..=10 {
            let z = iz as f32 * 0.001;
            let half = 0.025 + (z - 0.005) * tan_theta;
            for iy in -40..=40 {
                let y = iy as f32 * 0.001;
                pts.push(Point3::new(-half, y, z));
                pts.push(Point3::new(half, y, z));
            }
        }
        pts
    }

    #[test]
    fn closure_switches_at_the_friction_angle() {
        let hand = HandGeometry::default();
        let q = QualityConfig::default();
        // Palm 1 cm above the wedge, closing along x; the fingers span its whole height.
        let g = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.03),
            -Vector3::z(),
            Vector3::x(),
            0.08,
        )
        .unwrap();
        // tan θ just below and above the friction steps 0.5, 0.8 and 1.2.
        let cases = [
            (0.48f32, 0.5f32),
            (0.52, 0.8),
            (0.78, 0.8),
            (0.82, 1.2),
            (1.15, 1.2),
        ];
        for (tan_theta, want) in cases {
            let c = CloudForQuality::new(&wedge_faces(tan_theta)).unwrap();
            let r = evaluate_grasp_on_cloud(&c, &g, &hand, &Default::default(), &q).unwrap();
            assert_eq!(r.collides, Some(false), "tan θ {tan_theta}");
            assert_eq!(r.force_closure_mu, Some(want), "tan θ {tan_theta}");
        }
        // Beyond the widest cone (μ = 2) there is no closure.
        let c = CloudForQuality::new(&wedge_faces(2.1)).unwrap();
        let r = evaluate_grasp_on_cloud(&c, &g, &hand, &Default::default(), &q).unwrap();
        assert_eq!((r.collides, r.contacts.count()), (Some(false), 2));
        assert_eq!(r.force_closure_mu, None);
    }

    #[test]
    fn misses_collisions_and_bad_input() {
        let pts = sample_points_uniformly(&box_mesh(), 5_000, 3).unwrap();
        let c = CloudForQuality::new(pts.points()).unwrap();
        let hand = HandGeometry::default();
        let q = QualityConfig::default();
        let beside = Grasp::from_axes(
            Point3::new(0.3, 0.0, 0.15),
            -Vector3::z(),
            Vector3::x(),
            0.07,
        )
        .unwrap();
        let r = evaluate_grasp_on_cloud(&c, &beside, &hand, &Default::default(), &q).unwrap();
        assert_eq!(r.contacts.count(), 0);
        assert_eq!(r.class, 0);
        // Closing across the 8 cm side with a 7 cm opening puts the fingers in the box.
        let through = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.15),
            -Vector3::z(),
            Vector3::y(),
            0.07,
        )
        .unwrap();
        let r = evaluate_grasp_on_cloud(&c, &through, &hand, &Default::default(), &q).unwrap();
        assert_eq!(r.collides, Some(true));
        assert_eq!(r.label_score, None);
        assert!(matches!(
            CloudForQuality::new(&pts.points()[..2]),
            Err(QualityError::InvalidInput { .. })
        ));
        let mut bad = pts.points().to_vec();
        bad[7].y = f32::NAN;
        let e = CloudForQuality::new(&bad).err().unwrap().to_string();
        assert!(e.contains("point 7"), "{e}");
    }
}
