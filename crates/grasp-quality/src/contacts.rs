//! Contacts of a parallel-jaw grasp, found by closing the fingers onto the mesh.
//!
//! Each finger's inner pad is the rectangle x ∈ [0, hand_depth],
//! |z| ≤ hand_height/2 at y = ∓width/2 of the hand frame (see
//! [`grasp_proposal::HandGeometry`]). A grid of `rays_along_depth ×
//! rays_along_height` rays, at the centres of equal cells of the pad, is cast
//! along the finger's motion (+y for the finger at −width/2, −y for the other)
//! for the whole opening width, as dex-net's `close_fingers` lets each jaw
//! travel the full line of action. The finger stops at the smallest hit
//! distance `t_min`; every ray that hits within `tie_tolerance` of `t_min`
//! touches at the same time, and the contact is the mean of those hit points
//! with the normalised mean of their surface normals (so a pad landing flat
//! on a face contacts at the centre of the touching patch, not at a grid
//! corner). Normals point out of the object: from the triangle winding when
//! [`ObjectForQuality::outward_normals_trusted`], otherwise the triangle normal
//! facing the finger. Metres throughout.

use cloud::parry_interop::{point_from_parry, point_to_parry, vector_to_parry};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{Point3, Vector3};
use parry3d::math::{Pose, Rot3, Vector as ParryVector};
use parry3d::query::details::intersection_test_cuboid_triangle;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;

use crate::error::{QualityError, Result};
use crate::object::ObjectForQuality;

/// Which finger touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Finger {
    /// The finger on the hand's −y side, moving along +y.
    Left,
    /// The finger on the hand's +y side, moving along −y.
    Right,
}

/// Where one finger touches the object (object frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Which finger.
    pub finger: Finger,
    /// Contact point on the surface.
    pub point: Point3<f64>,
    /// Unit surface normal pointing out of the object.
    pub normal: Vector3<f64>,
    /// Distance the finger travelled from its open position, metres.
    pub travel: f64,
}

impl Contact {
    /// Unit normal pointing into the object (the direction a frictionless
    /// finger pushes).
    pub fn inward_normal(&self) -> Vector3<f64> {
        -self.normal
    }
}

/// What closing the fingers found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GraspContacts {
    /// Neither finger touched the object within the opening.
    NoContact,
    /// Only one finger touched: the object would be pushed, not held. With
    /// both fingers sweeping the same full-width segments this needs a
    /// grazing hit at a segment's very end (or a ray lost to rounding); it is
    /// reported, never silently treated as a pair.
    OneContact(Contact),
    /// Both fingers touched: `[left, right]`.
    TwoContacts([Contact; 2]),
}

impl GraspContacts {
    /// Both contacts, when there are two.
    pub fn pair(&self) -> Option<&[Contact; 2]> {
        match self {
            GraspContacts::TwoContacts(c) => Some(c),
            _ => None,
        }
    }

    /// How many fingers touched (0, 1 or 2).
    pub fn count(&self) -> usize {
        match self {
            GraspContacts::NoContact => 0,
            GraspContacts::OneContact(_) => 1,
            GraspContacts::TwoContacts(_) => 2,
        }
    }
}

/// How the finger pads are sampled by rays.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactConfig {
    /// Rays along the approach (finger length); at least 1.
    pub rays_along_depth: usize,
    /// Rays along the hand's z axis (finger height); at least 1.
    pub rays_along_height: usize,
    /// Hits within this distance (metres) of the first are simultaneous.
    pub tie_tolerance: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            rays_along_depth: 5,
            rays_along_height: 3,
            tie_tolerance: 1e-4,
        }
    }
}

impl ContactConfig {
    /// Checks that both ray counts are at least 1 and `tie_tolerance` is a finite length ≥ 0 m.
    pub fn validate(&self) -> Result<()> {
        for (field, n) in [
            ("rays_along_depth", self.rays_along_depth),
            ("rays_along_height", self.rays_along_height),
        ] {
            if n == 0 {
                return Err(QualityError::InvalidParameter {
                    field,
                    expected: "at least 1 ray",
                    found: "0".into(),
                });
            }
        }
        if !(self.tie_tolerance.is_finite() && self.tie_tolerance >= 0.0) {
            return Err(QualityError::InvalidParameter {
                field: "tie_tolerance",
                expected: "a finite length >= 0 m",
                found: self.tie_tolerance.to_string(),
            });
        }
        Ok(())
    }
}

/// Checks that the grasp's width can be closed on.
pub(crate) fn check_grasp(grasp: &Grasp) -> Result<()> {
    if !(grasp.width.is_finite() && grasp.width > 0.0) {
        return Err(QualityError::InvalidParameter {
            field: "grasp.width",
            expected: "a finite opening > 0 m",
            found: grasp.width.to_string(),
        });
    }
    let t = grasp.pose.translation.vector;
    if !t.iter().all(|v| v.is_finite()) {
        return Err(QualityError::InvalidParameter {
            field: "grasp.pose",
            expected: "a finite palm position",
            found: format!("{t:?}"),
        });
    }
    Ok(())
}

/// Closes both fingers of `grasp` onto `object` and returns what they touch.
///
/// Errors: a width that is not a finite positive length, a non-finite pose, or
/// an invalid `config` or `hand`.
pub fn find_contacts(
    object: &ObjectForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    config: &ContactConfig,
) -> Result<GraspContacts> {
    check_grasp(grasp)?;
    config.validate()?;
    hand.validate()?;
    let left = close_finger(object, grasp, hand, config, Finger::Left);
    let right = close_finger(object, grasp, hand, config, Finger::Right);
    Ok(match (left, right) {
        (None, None) => GraspContacts::NoContact,
        (Some(c), None) | (None, Some(c)) => GraspContacts::OneContact(c),
        (Some(l), Some(r)) => GraspContacts::TwoContacts([l, r]),
    })
}

fn close_finger(
    object: &ObjectForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    config: &ContactConfig,
    finger: Finger,
) -> Option<Contact> {
    let half_width = 0.5 * grasp.width;
    let (y0, dir_hand) = match finger {
        Finger::Left => (-half_width, Vector3::y()),
        Finger::Right => (half_width, -Vector3::y()),
    };
    let dir = grasp.pose.rotation * dir_hand;
    let dir_parry = vector_to_parry(&dir);
    let max_travel = grasp.width;
    let (nd, nh) = (config.rays_along_depth, config.rays_along_height);
    let mut hits: Vec<(f64, Point3<f64>, Vector3<f64>)> = Vec::with_capacity(nd * nh);
    for i in 0..nd {
        let x = hand.hand_depth * (i as f32 + 0.5) / nd as f32;
        for j in 0..nh {
            let z = hand.hand_height * ((j as f32 + 0.5) / nh as f32 - 0.5);
            let origin = grasp.pose * Point3::new(x, y0, z);
            let ray = Ray::new(point_to_parry(&origin), dir_parry);
            let Some(hit) = object
                .trimesh()
                .cast_local_ray_and_get_normal(&ray, max_travel, false)
            else {
                continue;
            };
            let t = hit.time_of_impact as f64;
            let p = point_from_parry(ray.point_at(hit.time_of_impact)).cast::<f64>();
            let normal = surface_normal(object, hit.subshape as usize, &dir.cast::<f64>())
                .unwrap_or_else(|| -dir.cast::<f64>());
            hits.push((t, p, normal));
        }
    }
    let t_min = hits.iter().map(|h| h.0).fold(f64::INFINITY, f64::min);
    if !t_min.is_finite() {
        return None;
    }
    let (mut sum_p, mut sum_n, mut count) = (Vector3::zeros(), Vector3::zeros(), 0usize);
    for (t, p, n) in &hits {
        if *t <= t_min + config.tie_tolerance {
            sum_p += p.coords;
            sum_n += n;
            count += 1;
        }
    }
    let point = Point3::from(sum_p / count as f64);
    let normal = sum_n
        .try_normalize(1e-12)
        .unwrap_or_else(|| -dir.cast::<f64>());
    Some(Contact {
        finger,
        point,
        normal,
        travel: t_min,
    })
}

/// The outward unit normal of triangle `t`; `ray_dir` orients it when the
/// winding is not trusted. None for a degenerate triangle.
fn surface_normal(
    object: &ObjectForQuality,
    t: usize,
    ray_dir: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let tri = object.mesh().triangles().get(t)?;
    let v = object.mesh().vertices();
    let [a, b, c] = tri.map(|i| v.get(i as usize).map(|p| p.coords.cast::<f64>()));
    let (a, b, c) = (a?, b?, c?);
    let n = (b - a).cross(&(c - a)).try_normalize(1e-20)?;
    if object.outward_normals_trusted() || n.dot(ray_dir) <= 0.0 {
        Some(n)
    } else {
        Some(-n)
    }
}

/// Whether the open hand (both finger boxes and the palm box of
/// [`HandGeometry`]'s documentation) overlaps the object's surface.
///
/// Only the surface is tested, so a hand entirely inside a closed object is
/// not reported. Why not parry's `intersection_test`: it culls the BVH with
/// the box's axis-aligned bounds, which for a long finger at an angle cover
/// most of the object, and then runs one exact test per triangle. Here the
/// BVH is culled with the oriented box itself (separating axes of the node and
/// the box faces) and only surviving triangles get parry's exact
/// cuboid–triangle test.
pub fn hand_collides(object: &ObjectForQuality, grasp: &Grasp, hand: &HandGeometry) -> bool {
    let w = grasp.width;
    let h = hand.hand_height;
    let fw = hand.finger_width;
    let boxes = [
        // (centre in the hand frame, half extents)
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
    let rotation = grasp.pose.rotation.to_rotation_matrix();
    let axes: [Vector3<f32>; 3] = std::array::from_fn(|k| rotation.matrix().column(k).into());
    let q = grasp.pose.rotation.quaternion();
    let parry_rotation = Rot3::from_xyzw(q.i, q.j, q.k, q.w);
    let trimesh = object.trimesh();
    boxes.iter().any(|(centre, half)| {
        let world_centre = grasp.pose * Point3::from(*centre);
        let box_pose = Pose::from_parts(point_to_parry(&world_centre), parry_rotation);
        let mesh_in_box = box_pose.inverse();
        let cuboid = Cuboid::new(ParryVector::new(half.x, half.y, half.z));
        trimesh
            .bvh()
            .leaves(|node| {
                !aabb_separated_from_box(
                    point_from_parry(node.mins()),
                    point_from_parry(node.maxs()),
                    &world_centre,
                    &axes,
                    half,
                )
            })
            .any(|t| intersection_test_cuboid_triangle(&mesh_in_box, &cuboid, &trimesh.triangle(t)))
    })
}

/// Whether a separating axis among the world axes and the box's face normals
/// parts the AABB `[mins, maxs]` from the oriented box (conservative: the
/// nine edge–edge axes are not tried, so `false` may still be disjoint).
fn aabb_separated_from_box(
    mins: Point3<f32>,
    maxs: Point3<f32>,
    centre: &Point3<f32>,
    axes: &[Vector3<f32>; 3],
    half: &Vector3<f32>,
) -> bool {
    let a_centre = nalgebra::center(&mins, &maxs);
    let a_half = (maxs - mins) * 0.5;
    let d = centre - a_centre;
    // World axes: the box's extent along e_i is Σ_k half_k |axes_k[i]|.
    for i in 0..3 {
        let r = (0..3).map(|k| half[k] * axes[k][i].abs()).sum::<f32>();
        if d[i].abs() > a_half[i] + r {
            return true;
        }
    }
    for (k, axis) in axes.iter().enumerate() {
        let r = a_half.x * axis.x.abs() + a_half.y * axis.y.abs() + a_half.z * axis.z.abs();
        if d.dot(axis).abs() > half[k] + r {
            return true;
        }
    }
    false
}
