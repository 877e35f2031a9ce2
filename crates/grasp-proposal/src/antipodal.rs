//! An antipodal grasp sampler on triangle meshes (the Dex-Net / PointNetGPD
//! style of proposer), the second proposer next to GPG.
//!
//! For each of [`AntipodalConfig::num_samples`] surface points (area-weighted,
//! seeded: `cloud::sampling::sample_points_uniformly`) and each of
//! [`AntipodalConfig::num_cone_samples`] directions inside the friction cone
//! about its inward normal (the first exactly −normal, the others uniform in
//! the cone), a ray is cast through the object (parry3d) to the surface where
//! it leaves; that is the opposite contact. Where the line leaves the object
//! for good farther on (through a hollow body: the near wall's inside first,
//! the far wall's outside last), that last exit is a second opposite contact,
//! with candidates of its own: the grasp around a whole mug, not only across
//! its wall. Filters, counted as in [`crate::proposals`]:
//! - `no_opposite_contact`: the ray leaves through nothing (an open mesh, or a
//!   normal pointing inwards);
//! - `outside_friction_cone`: the contact axis makes more than atan μ with the
//!   inward normal at either contact (Coulomb friction, μ =
//!   [`AntipodalConfig::friction_coef`]);
//! - `too_wide` / `too_narrow`: the contacts are farther apart than the hand's
//!   max_width / closer than its min_width;
//! - `collision`: for each of [`AntipodalConfig::num_approaches`] approach
//!   directions perpendicular to the contact axis (evenly spaced over 2π from a
//!   seeded phase), the hand centred on the contacts with its fingertips
//!   `init_bite` past them intersects the mesh (exact box–triangle tests);
//!   otherwise it is deepened in [`AntipodalConfig::deepen_step`] steps while it
//!   stays clear, at most until the palm reaches the contacts;
//! - `table`: with a [`AntipodalConfig::support`] plane (the table the object
//!   stands on, [`crate::support`]), an approach from outside its cone, or a
//!   hand that comes within its margin of the plane at the grasp or on the
//!   straight approach from `approach_back_m` behind it even at the
//!   shallowest depth; the deepening stops above the table, so another
//!   approach about the axis gets its turn instead of every grasp being
//!   filtered out afterwards.
//!
//! The grasp's closing axis points from the sampled contact to the opposite
//! one; its width is the contact distance plus
//! [`AntipodalConfig::width_clearance`], capped at max_width. Normals are the
//! triangles' right-hand-rule normals, flipped for the whole mesh when its
//! signed volume is negative (inside-out). Only box–triangle intersections are
//! tested, not containment: a hand part wholly inside the object would need
//! the part next to a contact, which lies outside, to cross the surface, and
//! that crossing is found. Metres and radians.

use std::f32::consts::TAU;

use nalgebra::{Point3, Translation3, Vector3};
use parry3d::math::{Pose, Rotation};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{Cuboid, TriMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use cloud::TriangleMesh;
use cloud::parry_interop::{point_from_parry, point_to_parry, vector_to_parry};

use crate::collision::HandBoxes;
use crate::error::{GraspError, Result};
use crate::gpg::MIN_DEEPEN_STEP_M;
use crate::grasp::Grasp;
use crate::hand::HandGeometry;
use crate::proposals::{Filter, GraspOrigin, GraspProposals};
pub use crate::support::SupportPlane;

/// The ray starts this far inside the surface so that it cannot hit its own
/// triangle; objects thinner than this are not graspable by this sampler.
const RAY_START_OFFSET_M: f32 = 1e-5;

/// The last exit along a contact line counts as a second opposite contact
/// when it lies at least this far beyond the first (metres): a wall between.
const MIN_SECOND_EXIT_M: f32 = 1e-3;

/// The antipodal sampler's settings. Lengths in metres, angles in radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntipodalConfig {
    /// Surface points drawn. Default 200.
    pub num_samples: usize,
    /// Coulomb friction coefficient μ; the cone's half-angle is atan μ.
    /// Default 0.5 (≈ 26.6°; Dex-Net's and PointNetGPD's value).
    pub friction_coef: f32,
    /// Contact axes tried per surface point; the first is the inward normal.
    /// Default 1.
    pub num_cone_samples: usize,
    /// Approach directions per contact pair, about the contact axis. Default 8.
    pub num_approaches: usize,
    /// Step of the deepening along the approach, at least
    /// [`MIN_DEEPEN_STEP_M`]. Default 0.005 m.
    pub deepen_step: f32,
    /// Added to the contact distance to give the grasp width. Default 0.005 m.
    pub width_clearance: f32,
    /// Seed of the ChaCha8 streams (surface points; cone directions and
    /// approach phases). Default 0.
    pub seed: u64,
    /// A plane the hand must stay above (module doc). Default none.
    pub support: Option<SupportPlane>,
}

impl Default for AntipodalConfig {
    fn default() -> Self {
        AntipodalConfig {
            num_samples: 200,
            friction_coef: 0.5,
            num_cone_samples: 1,
            num_approaches: 8,
            deepen_step: 0.005,
            width_clearance: 0.005,
            seed: 0,
            support: None,
        }
    }
}

impl AntipodalConfig {
    /// Checks every field is finite and in range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, expected: &'static str, found: String| {
            Err(GraspError::InvalidConfig {
                config: "antipodal config",
                field,
                expected,
                found,
            })
        };
        for (field, v) in [
            ("num_samples", self.num_samples),
            ("num_cone_samples", self.num_cone_samples),
            ("num_approaches", self.num_approaches),
        ] {
            if v == 0 {
                return bad(field, "a count of at least 1", v.to_string());
            }
        }
        if !(self.friction_coef.is_finite() && self.friction_coef >= 0.0) {
            return bad(
                "friction_coef",
                "a finite coefficient >= 0",
                self.friction_coef.to_string(),
            );
        }
        if !(self.deepen_step.is_finite() && self.deepen_step >= MIN_DEEPEN_STEP_M) {
            return bad(
                "deepen_step",
                "a finite length >= 0.0001 m",
                self.deepen_step.to_string(),
            );
        }
        if !(self.width_clearance.is_finite() && self.width_clearance > 0.0) {
            return bad(
                "width_clearance",
                "a finite length > 0 m",
                self.width_clearance.to_string(),
            );
        }
        if let Some(plane) = &self.support {
            plane.validate()?;
        }
        Ok(())
    }
}

/// Proposes antipodal grasps on `mesh` (metres; the grasps are in its frame).
/// Each kept grasp's [`GraspOrigin::contacts`] holds its two contacts.
///
/// Errors: an invalid hand or configuration, a mesh without triangles or with
/// zero surface area.
pub fn propose_antipodal(
    mesh: &TriangleMesh,
    hand: &HandGeometry,
    config: &AntipodalConfig,
) -> Result<GraspProposals> {
    hand.validate()?;
    config.validate()?;
    if mesh.is_empty() {
        return Err(GraspError::InvalidInput {
            what: "mesh",
            message: "has no triangles; the antipodal sampler needs a surface".into(),
        });
    }
    let samples = cloud::sampling::sample_points_uniformly(mesh, config.num_samples, config.seed)?;
    let trimesh = mesh.to_parry_trimesh()?;
    let outward = if mesh.signed_volume() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let ray_range = mesh
        .aabb()
        .map(|(lo, hi)| 2.0 * (hi - lo).norm() + 1.0)
        .unwrap_or(1.0);
    let normals = samples.normals().unwrap_or(&[]);

    // Every random draw happens here, in sample order, so the parallel part
    // below is a pure function of its inputs.
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xA471_9D0D_A1C0_5EED);
    let cos_cone = 1.0 / (1.0 + config.friction_coef * config.friction_coef).sqrt();
    let seeds: Vec<SeedDraw> = samples
        .points()
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let n = normals.get(i).copied().unwrap_or_else(Vector3::z) * outward;
            let mut directions = vec![-n];
            for _ in 1..config.num_cone_samples {
                directions.push(cone_direction(&mut rng, -n, cos_cone));
            }
            SeedDraw {
                point: p,
                normal: n,
                directions,
                phase: rng.random::<f32>() * TAU,
            }
        })
        .collect();

    let ctx = Context {
        mesh,
        trimesh: &trimesh,
        hand,
        config,
        outward,
        ray_range,
        cos_cone,
    };
    let per_seed: Vec<Result<GraspProposals>> = seeds.par_iter().map(|s| ctx.at_seed(s)).collect();
    let mut out = GraspProposals::default();
    for r in per_seed {
        out.absorb(r?);
    }
    Ok(out)
}

struct SeedDraw {
    point: Point3<f32>,
    normal: Vector3<f32>,
    directions: Vec<Vector3<f32>>,
    phase: f32,
}

struct Context<'a> {
    mesh: &'a TriangleMesh,
    trimesh: &'a TriMesh,
    hand: &'a HandGeometry,
    config: &'a AntipodalConfig,
    outward: f32,
    ray_range: f32,
    cos_cone: f32,
}

impl Context<'_> {
    fn at_seed(&self, seed: &SeedDraw) -> Result<GraspProposals> {
        let mut out = GraspProposals::default();
        let per_pair = self.config.num_approaches;
        for &dir in &seed.directions {
            let p = seed.point;
            let origin = p + dir * RAY_START_OFFSET_M;
            let ray = Ray::new(point_to_parry(&origin), vector_to_parry(&dir));
            let Some(hit) = self
                .trimesh
                .cast_local_ray_and_get_normal(&ray, self.ray_range, false)
            else {
                out.reject(Filter::NoOppositeContact, per_pair);
                continue;
            };
            let first = point_from_parry(ray.point_at(hit.time_of_impact));
            self.at_pair(seed, dir, first, hit.subshape as usize, &mut out)?;
            // Through a hollow body (a mug, a bowl) the first exit is the inside of the
            // near wall; the last, where the line leaves the object for good, gives the
            // grasp around the whole body. Cast back from beyond the mesh to find it.
            let far = origin + dir * self.ray_range;
            let back = Ray::new(point_to_parry(&far), vector_to_parry(&-dir));
            if let Some(hit) =
                self.trimesh
                    .cast_local_ray_and_get_normal(&back, self.ray_range, false)
            {
                let last = point_from_parry(back.point_at(hit.time_of_impact));
                if (last - first).dot(&dir) > MIN_SECOND_EXIT_M {
                    self.at_pair(seed, dir, last, hit.subshape as usize, &mut out)?;
                }
            }
        }
        Ok(out)
    }

    /// The candidates of the contact pair (seed point, `q` on `triangle`) along
    /// `dir`: the friction, width and collision filters of the module doc.
    fn at_pair(
        &self,
        seed: &SeedDraw,
        dir: Vector3<f32>,
        q: Point3<f32>,
        triangle: usize,
        out: &mut GraspProposals,
    ) -> Result<()> {
        let per_pair = self.config.num_approaches;
        let p = seed.point;
        if triangle >= self.mesh.triangles().len() {
            out.reject(Filter::NoOppositeContact, per_pair);
            return Ok(());
        }
        let n_q = self.mesh.triangle_normal(triangle) * self.outward;
        let distance = (q - p).norm();
        let Some(axis) = (q - p).try_normalize(1e-12) else {
            out.reject(Filter::NoOppositeContact, per_pair);
            return Ok(());
        };
        debug_assert!(axis.dot(&dir) > 0.0);
        if axis.dot(&-seed.normal) < self.cos_cone || axis.dot(&n_q) < self.cos_cone {
            out.reject(Filter::OutsideFrictionCone, per_pair);
            return Ok(());
        }
        if distance > self.hand.max_width {
            out.reject(Filter::TooWide, per_pair);
            return Ok(());
        }
        if distance < self.hand.min_width {
            out.reject(Filter::TooNarrow, per_pair);
            return Ok(());
        }
        let width = (distance + self.config.width_clearance).min(self.hand.max_width);
        let center = nalgebra::center(&p, &q);
        let e1 = any_perpendicular(&axis);
        let e2 = axis.cross(&e1);
        for k in 0..per_pair {
            let phi = seed.phase + TAU * k as f32 / per_pair as f32;
            let approach = e1 * phi.cos() + e2 * phi.sin();
            if let Some(plane) = &self.config.support
                && !plane.admits_approach(&approach)
            {
                out.reject(Filter::Table, 1);
                continue;
            }
            match self.deepest_clear(center, approach, axis, width)? {
                Ok(grasp) => out.keep(
                    grasp,
                    GraspOrigin {
                        sample: p,
                        contacts: Some([p, q]),
                        points_between_fingers: 0,
                    },
                ),
                Err(filter) => out.reject(filter, 1),
            }
        }
        Ok(())
    }

    /// The deepest hand clear of the mesh and the support plane with the
    /// contact midpoint between the fingers, or the filter that stops even
    /// the shallowest (`collision` before `table`).
    fn deepest_clear(
        &self,
        center: Point3<f32>,
        approach: Vector3<f32>,
        closing: Vector3<f32>,
        width: f32,
    ) -> Result<std::result::Result<Grasp, Filter>> {
        let hand = self.hand;
        let shallowest = hand.hand_depth - hand.init_bite;
        let at = |depth: f32| Grasp::from_axes(center - approach * depth, approach, closing, width);
        let first = at(shallowest)?;
        if self.collides(&first) {
            return Ok(Err(Filter::Collision));
        }
        if !self.clears_support(&first) {
            return Ok(Err(Filter::Table));
        }
        let mut best = first;
        let steps = (shallowest / self.config.deepen_step + 1e-4).floor() as usize;
        for k in 1..=steps {
            let g = at(shallowest - k as f32 * self.config.deepen_step)?;
            if !self.clears_support(&g) || self.collides(&g) {
                break;
            }
            best = g;
        }
        Ok(Ok(best))
    }

    fn clears_support(&self, grasp: &Grasp) -> bool {
        self.config
            .support
            .as_ref()
            .is_none_or(|plane| plane.hand_clears(grasp, self.hand))
    }

    /// Whether the hand boxes intersect the mesh.
    fn collides(&self, grasp: &Grasp) -> bool {
        let boxes = HandBoxes::new(self.hand, grasp.width);
        let q = grasp.pose.rotation.quaternion();
        let rotation = Rotation::from_xyzw(q.i, q.j, q.k, q.w);
        boxes.boxes().iter().any(|(c, half)| {
            let box_pose = grasp.pose * Translation3::from(*c);
            let t = box_pose.translation.vector;
            let pose = Pose::from_parts(parry3d::math::Vector::new(t.x, t.y, t.z), rotation);
            let cuboid = Cuboid::new(vector_to_parry(half));
            // An unsupported pair cannot happen for cuboid/trimesh; if it did,
            // counting it as a collision keeps the output safe.
            parry3d::query::intersection_test(&pose, &cuboid, &Pose::IDENTITY, self.trimesh)
                .map(|r| r.intersecting)
                .unwrap_or(true)
        })
    }
}

/// A unit vector perpendicular to the unit vector `v`, chosen by a fixed rule.
fn any_perpendicular(v: &Vector3<f32>) -> Vector3<f32> {
    let helper = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    (helper - v * v.dot(&helper)).normalize()
}

/// A direction uniform (by solid angle) in the cone of half-angle acos(cos_max)
/// about the unit vector `axis`.
fn cone_direction(rng: &mut ChaCha8Rng, axis: Vector3<f32>, cos_max: f32) -> Vector3<f32> {
    let cos_t = 1.0 - rng.random::<f32>() * (1.0 - cos_max);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = rng.random::<f32>() * TAU;
    let u = any_perpendicular(&axis);
    let w = axis.cross(&u);
    (axis * cos_t + (u * phi.cos() + w * phi.sin()) * sin_t).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_directions_stay_in_the_cone() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let axis = Vector3::new(0.3, -0.4, 0.866).normalize();
        let cos_max = 1.0 / (1.0f32 + 0.25).sqrt();
        for _ in 0..500 {
            let d = cone_direction(&mut rng, axis, cos_max);
            assert!((d.norm() - 1.0).abs() < 1e-5);
            assert!(d.dot(&axis) >= cos_max - 1e-5);
        }
        for v in [Vector3::x(), Vector3::y(), Vector3::new(0.6, 0.0, 0.8)] {
            assert!(any_perpendicular(&v).dot(&v).abs() < 1e-6);
        }
    }

    #[test]
    fn config_errors_name_the_field() {
        let c = AntipodalConfig {
            friction_coef: -0.1,
            ..AntipodalConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("friction_coef"), "{e}");
        let c = AntipodalConfig {
            num_approaches: 0,
            ..AntipodalConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("num_approaches")
        );
        AntipodalConfig::default().validate().unwrap();
    }
}
