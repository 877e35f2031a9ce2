//! The dataset generator's grasp sampler. Unlike grasp-proposal's antipodal
//! proposer, which keeps only pairs inside a friction cone, this one tilts the
//! closing direction up to `max_tilt` off the normal on purpose, so the labels
//! span the whole quality range and a classifier sees bad grasps as well as
//! good ones.
//!
//! For a random surface point `p` with outward normal `n`, the closing
//! direction is `−n` tilted by an angle uniform in [0, `max_tilt`] towards a
//! uniform azimuth; a ray from `p` along it finds the far side `q` of the
//! object. The grasp opens `|p q| + 2 · width_margin` (rejected above the
//! hand's maximum) and approaches perpendicular to the closing direction, at
//! the first of 8 evenly spaced angles (from a uniform start) and 3 finger
//! depths where the open hand does not collide; when all collide the
//! attempt is dropped, or (`keep_colliding`) its first placement is kept and
//! the evaluation's collision check reports it.

use cloud::PointCloud;
use cloud::parry_interop::{point_from_parry, point_to_parry, vector_to_parry};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{Point3, Vector3};
use parry3d::query::{Ray, RayCast};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::contacts::hand_collides;
use crate::object::ObjectForQuality;

/// Approach angles tried about the closing axis before keeping a colliding grasp.
const APPROACH_ANGLES: usize = 8;

/// Extra opening on each side of the object, metres.
const WIDTH_MARGIN: f32 = 0.005;

/// Up to `count` grasps from at most `count · attempts_per_grasp` tries.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sample_antipodal_grasps(
    object: &ObjectForQuality,
    surface: &PointCloud,
    hand: &HandGeometry,
    count: usize,
    attempts_per_grasp: usize,
    max_tilt: f64,
    keep_colliding: bool,
    seed: u64,
) -> Vec<Grasp> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (points, Some(normals)) = (surface.points(), surface.normals()) else {
        return Vec::new();
    };
    if points.is_empty() {
        return Vec::new();
    }
    let mut grasps = Vec::with_capacity(count);
    for _ in 0..count.saturating_mul(attempts_per_grasp) {
        if grasps.len() == count {
            break;
        }
        let i = rng.random_range(0..points.len());
        let (p, n) = (points[i], normals[i]);
        let Some(n) = n.try_normalize(1e-9) else {
            continue;
        };
        let closing = tilt(&(-n), max_tilt as f32, &mut rng);
        let ray = Ray::new(
            point_to_parry(&(p + closing * 1e-5)),
            vector_to_parry(&closing),
        );
        let Some(t) = object.trimesh().cast_local_ray(&ray, hand.max_width, false) else {
            continue;
        };
        let q: Point3<f32> = point_from_parry(ray.point_at(t));
        let width = (q - p).norm() + 2.0 * WIDTH_MARGIN;
        if width > hand.max_width || width <= hand.min_width {
            continue;
        }
        let centre = p + (q - p) * 0.5;
        let (u, v) = perpendiculars(&closing);
        let phi0 = rng.random_range(0.0..std::f32::consts::TAU);
        // Deepest first: the contact line `init_bite` short of the
        // fingertips keeps the palm farthest from the object; shallower
        // placements, then other approach angles about the closing axis (as
        // dex-net's `num_grasp_rots`), are tried while the open hand collides.
        let depths = [
            hand.hand_depth - hand.init_bite,
            0.75 * hand.hand_depth,
            0.5 * hand.hand_depth,
        ];
        let grasp_at = |r: usize, depth: f32| {
            let phi = phi0 + std::f32::consts::TAU * r as f32 / APPROACH_ANGLES as f32;
            let approach = u * phi.cos() + v * phi.sin();
            Grasp::from_axes(centre - approach * depth, approach, closing, width).ok()
        };
        let placed = (0..APPROACH_ANGLES).find_map(|r| {
            depths.iter().find_map(|&depth| {
                let g = grasp_at(r, depth)?;
                (!hand_collides(object, &g, hand)).then_some(g)
            })
        });
        let fallback = || keep_colliding.then(|| grasp_at(0, depths[0])).flatten();
        if let Some(g) = placed.or_else(fallback) {
            grasps.push(g);
        }
    }
    grasps
}

fn perpendiculars(d: &Vector3<f32>) -> (Vector3<f32>, Vector3<f32>) {
    let a = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = (a - d * d.dot(&a)).normalize();
    (u, d.cross(&u))
}

/// `d` tilted by an angle uniform in [0, max_tilt] at a uniform azimuth.
fn tilt(d: &Vector3<f32>, max_tilt: f32, rng: &mut ChaCha8Rng) -> Vector3<f32> {
    let (u, v) = perpendiculars(d);
    let angle = rng.random_range(0.0..=max_tilt.max(0.0));
    let phi = rng.random_range(0.0..std::f32::consts::TAU);
    (d * angle.cos() + (u * phi.cos() + v * phi.sin()) * angle.sin()).normalize()
}
