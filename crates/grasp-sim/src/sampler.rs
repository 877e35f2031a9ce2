//! A small antipodal grasp sampler on meshes, so trials can run without the
//! grasp-proposal crate's proposers (which do this properly, with filters
//! and counts). Used by `cargo xtask sim-grasp` when no grasps are given.
//!
//! A surface point `p` is drawn area-weighted with its face normal `n`; a ray
//! from `p` into the object, tilted from `−n` by at most half the friction
//! cone, finds the opposite surface point `q`. The pair is antipodal when
//! both contact normals lie within the friction cone (half-angle
//! `atan(friction)`) of the line `pq`, and graspable when `|pq|` is below
//! the hand's opening less a margin. The closing axis is `pq`; the approach
//! is a random direction perpendicular to it, turned to point downwards or
//! sideways (never up from under the table); the palm is put 5 mm outside
//! the object along the approach, and the grasp is dropped when that is
//! further from the contact centre than the fingers are long. Object frame,
//! metres; deterministic for a seed.

use grasp_proposal::Grasp;
use nalgebra::{Point3, Vector3};
use parry3d::math::Vector;
use parry3d::query::{Ray, RayCast};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};

/// What the sampler needs to know about the hand and the contact (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntipodalSampler {
    /// Largest opening between the fingers.
    pub max_width_m: f32,
    /// Finger length along the approach.
    pub finger_depth_m: f32,
    /// Friction coefficient defining the cone.
    pub friction: f32,
    /// Gap kept between the palm and the object.
    pub palm_clearance_m: f32,
    /// Draws per wanted grasp before giving up.
    pub attempts_per_grasp: usize,
}

impl Default for AntipodalSampler {
    /// The Robotiq 2F-85's opening and finger depth, µ = 0.5.
    fn default() -> Self {
        AntipodalSampler {
            max_width_m: 0.085,
            finger_depth_m: 0.125,
            friction: 0.5,
            palm_clearance_m: 0.005,
            attempts_per_grasp: 50,
        }
    }
}

impl AntipodalSampler {
    /// Up to `n` antipodal grasps on `mesh` (fewer when draws run out).
    pub fn sample(&self, mesh: &cloud::TriangleMesh, n: usize, seed: u64) -> Result<Vec<Grasp>> {
        let tri = mesh
            .to_parry_trimesh()
            .map_err(|e| SimError::InvalidObject(e.to_string()))?;
        let areas: Vec<f64> = (0..mesh.triangles().len())
            .map(|t| mesh.triangle_area(t) as f64)
            .collect();
        let total: f64 = areas.iter().sum();
        if !(total.is_finite() && total > 0.0) {
            return Err(SimError::InvalidObject(
                "the mesh has no surface area".into(),
            ));
        }
        let mut cdf = Vec::with_capacity(areas.len());
        let mut acc = 0.0;
        for a in &areas {
            acc += a / total;
            cdf.push(acc);
        }
        let cone = self.friction.atan();
        let margin = 0.005;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut grasps = Vec::with_capacity(n);
        for _ in 0..n.saturating_mul(self.attempts_per_grasp) {
            if grasps.len() == n {
                break;
            }
            let u: f64 = rng.random();
            let t = cdf.partition_point(|&c| c < u).min(areas.len() - 1);
            let [a, b, c] = mesh.triangle(t);
            let (mut r1, mut r2): (f32, f32) = (rng.random(), rng.random());
            if r1 + r2 > 1.0 {
                (r1, r2) = (1.0 - r1, 1.0 - r2);
            }
            let p = a + (b - a) * r1 + (c - a) * r2;
            let normal = mesh.triangle_normal(t);
            let Some(nrm) = normal.try_normalize(1e-12) else {
                continue;
            };
            // Tilt the inward ray by up to half the cone.
            let tilt =
                random_perpendicular(&nrm, &mut rng) * (0.5 * cone).tan() * rng.random::<f32>();
            let d = (-nrm + tilt).normalize();
            let origin = p + d * 1e-5;
            let ray = Ray::new(to_parry(&origin.coords), to_parry(&d));
            let Some(hit) = tri.cast_local_ray_and_get_normal(&ray, self.max_width_m, false) else {
                continue;
            };
            let width = hit.time_of_impact + 1e-5;
            if width < 0.002 || width > self.max_width_m - margin {
                continue;
            }
            let mut n2 = Vector3::new(hit.normal.x, hit.normal.y, hit.normal.z);
            if n2.dot(&d) < 0.0 {
                n2 = -n2;
            }
            if (-nrm).dot(&d) < cone.cos() || n2.dot(&d) < cone.cos() {
                continue;
            }
            let q = origin + d * hit.time_of_impact;
            let centre = Point3::from((p.coords + q.coords) / 2.0);
            let mut approach = random_perpendicular(&d, &mut rng);
            if approach.z > 0.0 {
                approach = -approach;
            }
            // How far the object reaches back from the centre along −approach.
            let back = Ray::new(to_parry(&centre.coords), to_parry(&-approach));
            let Some(exit) = tri.cast_local_ray(&back, 10.0, false) else {
                continue;
            };
            let standoff = exit + self.palm_clearance_m;
            if standoff > self.finger_depth_m - margin {
                continue;
            }
            let bottom = centre - approach * standoff;
            if let Ok(g) = Grasp::from_axes(bottom, approach, d, width) {
                grasps.push(g);
            }
        }
        Ok(grasps)
    }
}

fn to_parry(v: &Vector3<f32>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A uniformly random unit vector perpendicular to the unit vector `v`.
fn random_perpendicular(v: &Vector3<f32>, rng: &mut ChaCha8Rng) -> Vector3<f32> {
    let helper = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = v.cross(&helper).normalize();
    let e2 = v.cross(&e1);
    let phi: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    e1 * phi.cos() + e2 * phi.sin()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_mesh(half: [f32; 3]) -> cloud::TriangleMesh {
        cloud::TriangleMesh::cuboid(half.map(|h| 2.0 * h)).unwrap()
    }

    #[test]
    fn box_grasps_close_across_a_thin_side_and_repeat_for_a_seed() {
        // 5 × 5 × 10 cm: only the 5 cm sides fit the 8.5 cm hand.
        let mesh = box_mesh([0.025, 0.025, 0.05]);
        let s = AntipodalSampler::default();
        let g = s.sample(&mesh, 20, 3).unwrap();
        assert_eq!(g.len(), 20);
        for grasp in &g {
            assert!(grasp.width > 0.049 && grasp.width < 0.06, "{}", grasp.width);
            let c = grasp.closing();
            // Closing runs across x or y (within the half-cone tilt of 13°).
            assert!(c.z.abs() < 0.25, "{c:?}");
            assert!(grasp.approach().z <= 1e-6);
            // The palm is outside the box.
            let b = grasp.bottom();
            assert!(
                b.x.abs() > 0.025 || b.y.abs() > 0.025 || b.z.abs() > 0.05,
                "{b:?}"
            );
        }
        assert_eq!(g, s.sample(&mesh, 20, 3).unwrap());
        assert_ne!(g, s.sample(&mesh, 20, 4).unwrap());
        // A cube too big for the hand has no grasp.
        assert!(s.sample(&box_mesh([0.1; 3]), 5, 0).unwrap().is_empty());
    }
}
