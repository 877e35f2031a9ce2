//! GPG: grasp pose generation on a point cloud (ten Pas & Platt, "Grasp Pose
//! Detection in Point Clouds", IJRR 2017; the reference is atenpas/gpg).
//!
//! Steps, each a filter whose rejections are counted (see [`crate::proposals`]):
//! 1. voxelise the cloud ([`GpgConfig::voxel_size`]); a cloud left with fewer
//!    than [`GpgConfig::min_cloud_points`] points is `too_few_points_in_cloud`,
//!    one whose points lie on a line is `degenerate_cloud`;
//! 2. draw [`GpgConfig::num_samples`] seed points (without replacement, seeded);
//! 3. PCA normals within [`GpgConfig::normal_radius`], oriented by
//!    [`GpgConfig::normal_orientation`], at the points the frames need;
//! 4. at each seed, GPG's local frame from the normals within
//!    [`GpgConfig::frame_radius`] (`no_normal` when none has one);
//! 5. for each of [`GpgConfig::normal_rotations`] turns of that frame about
//!    its normal (1 by default: GPG's frame alone) and each of
//!    [`GpgConfig::num_orientations`] hand orientations, rotating
//!    the hand about the curvature axis over [−π/2, π/2) (GPG's
//!    `LinSpaced(n + 1, −π/2, π/2)` without its last angle, which repeats the
//!    first with the fingers swapped): approach = −normal rotated, closing =
//!    binormal rotated, hand z = −curvature axis;
//! 6. slide the opened hand (max_width) along the closing direction over
//!    [`GpgConfig::num_finger_placements`] offsets that keep the seed between
//!    the fingers, with the fingertips [`HandGeometry::init_bite`] past the
//!    seed; keep the placements whose fingers and palm clear every point by
//!    [`GpgConfig::collision_margin`] (`collision` when none does); take the
//!    middle one (GPG's `chooseMiddleHand`);
//! 7. deepen the hand along the approach in [`GpgConfig::deepen_step`] steps
//!    while it stays collision-free, at most until the palm reaches the seed
//!    (fingertips `hand_depth` past it), as GPG's `deepenHand`;
//!
//! With a [`GpgConfig::support`] plane (the table, [`crate::support`]) the
//! plane is an obstacle in steps 6, 7 and 9 like the points, so deepening
//! stops above it; approaches from outside its cone and seeds below it are
//! dropped first. All of these count as `table` (a placement is `collision`
//! only when the points alone leave none free).
//!
//! 8. require [`GpgConfig::min_points_between_fingers`] points in the closing
//!    region (`too_few_points_between_fingers`), reaching
//!    [`GpgConfig::min_closing_height`] along the hand's z axis (`too_short`),
//!    and an object span of at least `min_width` (`too_narrow`);
//! 9. close the hand onto the points: width = their span along the closing
//!    direction + [`GpgConfig::width_clearance`] (capped at max_width), centred
//!    on them; if that narrower hand would collide, the opened hand is kept.
//!
//! Differences from the C++ reference, on purpose: the palm is the box of
//! [`HandGeometry`]'s doc rather than "no point anywhere behind the palm face",
//! points are balls of `collision_margin` (the reference uses bare points),
//! and the width is measured along the closing axis (the reference's
//! `createHypothesis` takes the approach axis's extent). Limitation shared with
//! the reference: only surface points are tested, so a hand box lying wholly
//! inside a large object between its surfaces would not be seen; with the
//! seed on the surface and the approach within 90° of the inward normal this
//! needs an object much larger than the hand.
//!
//! Determinism: seeds are drawn from a ChaCha8 stream of [`GpgConfig::seed`];
//! seeds are evaluated in parallel but merged in draw order, so the same seed
//! gives the same grasps for any thread count. Units: metres and radians.

use std::f32::consts::PI;

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use cloud::PointCloud;
use cloud::kdtree::KdTree;

use crate::collision::HandBoxes;
use crate::error::{GraspError, Result};
use crate::frames::{self, LocalFrame, NormalOrientation};
use crate::grasp::Grasp;
use crate::hand::HandGeometry;
use crate::proposals::{Filter, GraspOrigin, GraspProposals};
use crate::support::{PlaneInHandAxes, SupportPlane};

/// Smallest deepening step accepted (0.1 mm).
pub const MIN_DEEPEN_STEP_M: f32 = 1e-4;

/// GPG's settings. Lengths in metres, angles in radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpgConfig {
    /// Voxel side for the downsampling done first (`cloud::filters::voxel_down_sample`);
    /// `None` uses the cloud as given. Default 0.003 m (GPG's).
    pub voxel_size: Option<f32>,
    /// Radius of the PCA normal neighbourhood. Default 0.03 m (GPG's).
    pub normal_radius: f32,
    /// Sign of the normals. Default [`NormalOrientation::AwayFromCentroid`]
    /// (complete clouds); use a viewpoint for single-view clouds.
    pub normal_orientation: NormalOrientation,
    /// Radius of the normals that define a seed's local frame. Default 0.01 m
    /// (GPG's `nn_radius`).
    pub frame_radius: f32,
    /// Seed points drawn (fewer when the cloud has fewer points). Default 100.
    pub num_samples: usize,
    /// Hand orientations per seed over [−π/2, π/2). Default 8 (GPG's).
    pub num_orientations: usize,
    /// Turns of the seed's local frame about its normal, over [0, π), each
    /// followed by the `num_orientations` sweep (GPD's `hand_axes` with the
    /// normal added to the curvature axis). On a flat face the curvature
    /// axis is whatever the PCA of near-identical normals gives, so with 1
    /// (GPG's only frame, the default) the closing direction takes a random
    /// heading there and rarely lines up across a box; more turns try
    /// headings every π/n.
    pub normal_rotations: usize,
    /// Offsets of the opened hand along the closing direction. Default 10 (GPG's).
    pub num_finger_placements: usize,
    /// Step of the deepening along the approach, at least
    /// [`MIN_DEEPEN_STEP_M`]. Default 0.005 m (GPG's).
    pub deepen_step: f32,
    /// Fewest cloud points between the fingers of a kept grasp. Default 10.
    pub min_points_between_fingers: usize,
    /// Points count as balls of this radius in the collision tests, so the
    /// hand also clears the surface between samples. Default 0.002 m (about
    /// the gap between 3 mm voxel centres).
    pub collision_margin: f32,
    /// Added to the points' span to give the grasp width; must exceed
    /// 2·collision_margin so the closed fingers still clear the points.
    /// Default 0.005 m.
    pub width_clearance: f32,
    /// Fewest points the (voxelised) cloud must keep. Default 20.
    pub min_cloud_points: usize,
    /// How far the points between the fingers must reach along the hand's z axis, metres:
    /// at least half of it above and half below the seed's plane (`too_short` otherwise).
    /// For hands whose fingers on one side leave that plane uncovered, such as a 3-finger
    /// gripper's pair (`grasp_sim::GripperModel::planning_min_closing_height`). Default 0.
    pub min_closing_height: f32,
    /// Seed of the ChaCha8 stream that draws the seed points. Default 0.
    pub seed: u64,
    /// The table the object stands on, an obstacle while the hand is placed
    /// and deepened, and the half-space approaches come from
    /// ([`crate::support`]). Default none: the cloud alone.
    pub support: Option<SupportPlane>,
}

impl Default for GpgConfig {
    fn default() -> Self {
        GpgConfig {
            voxel_size: Some(0.003),
            normal_radius: 0.03,
            normal_orientation: NormalOrientation::AwayFromCentroid,
            frame_radius: 0.01,
            num_samples: 100,
            num_orientations: 8,
            normal_rotations: 1,
            num_finger_placements: 10,
            deepen_step: 0.005,
            min_points_between_fingers: 10,
            collision_margin: 0.002,
            width_clearance: 0.005,
            min_cloud_points: 20,
            min_closing_height: 0.0,
            seed: 0,
            support: None,
        }
    }
}

impl GpgConfig {
    /// Checks every field is finite and in range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, expected: &'static str, found: String| {
            Err(GraspError::InvalidConfig {
                config: "GPG config",
                field,
                expected,
                found,
            })
        };
        let positive = |v: f32| v.is_finite() && v > 0.0;
        if let Some(v) = self.voxel_size
            && !positive(v)
        {
            return bad(
                "voxel_size",
                "a finite length > 0 m (or none)",
                v.to_string(),
            );
        }
        // A floor on the step bounds the deepening loop (hand_depth / step
        // collision tests per candidate).
        if !(self.deepen_step.is_finite() && self.deepen_step >= MIN_DEEPEN_STEP_M) {
            return bad(
                "deepen_step",
                "a finite length >= 0.0001 m",
                self.deepen_step.to_string(),
            );
        }
        for (field, v) in [
            ("normal_radius", self.normal_radius),
            ("frame_radius", self.frame_radius),
        ] {
            if !positive(v) {
                return bad(field, "a finite length > 0 m", v.to_string());
            }
        }
        for (field, v) in [
            ("num_samples", self.num_samples),
            ("num_orientations", self.num_orientations),
            ("normal_rotations", self.normal_rotations),
            ("num_finger_placements", self.num_finger_placements),
            (
                "min_points_between_fingers",
                self.min_points_between_fingers,
            ),
            ("min_cloud_points", self.min_cloud_points),
        ] {
            if v == 0 {
                return bad(field, "a count of at least 1", v.to_string());
            }
        }
        if !(self.collision_margin.is_finite() && self.collision_margin >= 0.0) {
            return bad(
                "collision_margin",
                "a finite length >= 0 m",
                self.collision_margin.to_string(),
            );
        }
        if !(self.width_clearance.is_finite() && self.width_clearance > 2.0 * self.collision_margin)
        {
            return bad(
                "width_clearance",
                "a finite length > 2 * collision_margin",
                self.width_clearance.to_string(),
            );
        }
        if let NormalOrientation::TowardsViewpoint(v) = self.normal_orientation
            && !v.iter().all(|c| c.is_finite())
        {
            return bad("normal_orientation", "a finite viewpoint", format!("{v:?}"));
        }
        if !(self.min_closing_height.is_finite() && self.min_closing_height >= 0.0) {
            return bad(
                "min_closing_height",
                "a finite length >= 0 m",
                self.min_closing_height.to_string(),
            );
        }
        if let Some(plane) = &self.support {
            plane.validate()?;
        }
        Ok(())
    }
}

/// Proposes grasps on `cloud` (metres, any frame; the grasps are in that
/// frame) with GPG. Zero grasps is an answer, explained by `rejected`.
///
/// Errors: an invalid hand or configuration, or a non-finite point.
pub fn propose_gpg(
    cloud: &PointCloud,
    hand: &HandGeometry,
    config: &GpgConfig,
) -> Result<GraspProposals> {
    hand.validate()?;
    config.validate()?;
    cloud.check_finite()?;
    let points: Vec<Point3<f32>> = match config.voxel_size {
        Some(v) => {
            cloud::filters::voxel_down_sample(&PointCloud::new(cloud.points().to_vec()), v)?
                .into_parts()
                .0
        }
        None => cloud.points().to_vec(),
    };
    let mut out = GraspProposals::default();
    let planned = config.num_samples * config.num_orientations * config.normal_rotations;
    if points.len() < config.min_cloud_points {
        out.reject(Filter::TooFewPointsInCloud, planned);
        return Ok(out);
    }
    if frames::is_collinear(&points) {
        out.reject(Filter::DegenerateCloud, planned);
        return Ok(out);
    }
    let tree = KdTree::build(&points);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let count = config.num_samples.min(points.len());
    let seeds = rand::seq::index::sample(&mut rng, points.len(), count).into_vec();
    // Frames read only the normals near a seed; on a large cloud with few
    // seeds that is a small fraction of all points.
    let mut needed: Vec<usize> = seeds
        .iter()
        .filter_map(|&i| points.get(i))
        .flat_map(|s| tree.within_radius_unsorted(s, config.frame_radius))
        .map(|(j, _)| j)
        .collect();
    needed.sort_unstable();
    needed.dedup();
    let normals = frames::estimate_normals_at(
        &points,
        &tree,
        config.normal_radius,
        config.normal_orientation,
        &needed,
    );
    let search = HandSearch::new(hand, config);
    let per_seed: Vec<Result<GraspProposals>> = seeds
        .par_iter()
        .map(|&i| {
            let sample = points.get(i).copied().unwrap_or_else(Point3::origin);
            search.at_seed(sample, &points, &tree, &normals)
        })
        .collect();
    for r in per_seed {
        out.absorb(r?);
    }
    Ok(out)
}

/// One hand placement found by the search, in the seed-centred rotated frame.
struct Placement {
    bottom_x: f32,
    center_y: f32,
    width: f32,
    points: usize,
}

struct HandSearch<'a> {
    hand: &'a HandGeometry,
    config: &'a GpgConfig,
    angles: Vec<f32>,
    offsets: Vec<f32>,
    /// Radius around a seed beyond which no point can touch any hand tried.
    reach: f32,
}

impl<'a> HandSearch<'a> {
    fn new(hand: &'a HandGeometry, config: &'a GpgConfig) -> Self {
        let n = config.num_orientations;
        let angles = (0..n)
            .map(|i| -PI / 2.0 + PI * i as f32 / n as f32)
            .collect();
        let w = hand.max_width;
        let p = config.num_finger_placements;
        // Centres of p equal bins over [−w/2, w/2]: the seed sits anywhere
        // between the fingers, never on a finger face.
        let offsets = (0..p)
            .map(|i| -0.5 * w + w * (i as f32 + 0.5) / p as f32)
            .collect();
        let m = config.collision_margin;
        let x_reach =
            (hand.hand_depth + m).max(hand.hand_depth - hand.init_bite + hand.finger_width + m);
        let y_reach = w + hand.finger_width + m;
        let z_reach = 0.5 * hand.hand_height + m;
        let reach = Vector3::new(x_reach, y_reach, z_reach).norm() * 1.001;
        HandSearch {
            hand,
            config,
            angles,
            offsets,
            reach,
        }
    }

    fn at_seed(
        &self,
        sample: Point3<f32>,
        points: &[Point3<f32>],
        tree: &KdTree,
        normals: &[Option<Vector3<f32>>],
    ) -> Result<GraspProposals> {
        let mut out = GraspProposals::default();
        let turns = self.config.normal_rotations;
        if let Some(plane) = &self.config.support
            && plane.signed_distance(&sample) < -plane.margin_m
        {
            // Below the table: a sensor's noise, or the wrong side of a user's plane.
            out.reject(Filter::Table, self.angles.len() * turns);
            return Ok(out);
        }
        let Some(seed_frame) = frames::local_frame(sample, tree, normals, self.config.frame_radius)
        else {
            out.reject(Filter::NoNormal, self.angles.len() * turns);
            return Ok(out);
        };
        let near: Vec<Vector3<f32>> = tree
            .within_radius_unsorted(&sample, self.reach)
            .into_iter()
            .filter_map(|(j, _)| points.get(j))
            .map(|p| p - sample)
            .collect();
        let mut slab = Vec::with_capacity(near.len());
        for turn in 0..turns {
            let frame = turned_about_normal(&seed_frame, PI * turn as f32 / turns as f32);
            self.sweep(&frame, sample, &near, &mut slab, &mut out)?;
        }
        Ok(out)
    }

    /// Step 5 onwards for one local frame: the `num_orientations` hands about
    /// its curvature axis.
    fn sweep(
        &self,
        frame: &LocalFrame,
        sample: Point3<f32>,
        near: &[Vector3<f32>],
        slab: &mut Vec<Vector3<f32>>,
        out: &mut GraspProposals,
    ) -> Result<()> {
        for &angle in &self.angles {
            let (approach, closing) = hand_axes(frame, angle);
            let table = match &self.config.support {
                Some(plane) if !plane.admits_approach(&approach) => {
                    out.reject(Filter::Table, 1);
                    continue;
                }
                Some(plane) => Some(PlaneInHandAxes::new(plane, &sample, &approach, &closing)),
                None => None,
            };
            let z_axis = approach.cross(&closing);
            let half_height = 0.5 * self.hand.hand_height + self.config.collision_margin;
            slab.clear();
            slab.extend(
                near.iter()
                    .map(|d| Vector3::new(d.dot(&approach), d.dot(&closing), d.dot(&z_axis)))
                    .filter(|q| q.z.abs() <= half_height),
            );
            match self.place(slab, table.as_ref()) {
                Ok(p) => {
                    let bottom = sample + approach * p.bottom_x + closing * p.center_y;
                    let grasp = Grasp::from_axes(bottom, approach, closing, p.width)?;
                    out.keep(
                        grasp,
                        GraspOrigin {
                            sample,
                            contacts: None,
                            points_between_fingers: p.points,
                        },
                    );
                }
                Err(filter) => out.reject(filter, 1),
            }
        }
        Ok(())
    }

    /// Steps 6–9 of the module doc for one orientation; `slab` holds the
    /// nearby points in the rotated seed frame (x approach, y closing), cropped
    /// to the hand's height plus the margin; `table` is the support plane in
    /// that frame, an obstacle like the points.
    fn place(
        &self,
        slab: &[Vector3<f32>],
        table: Option<&PlaneInHandAxes>,
    ) -> std::result::Result<Placement, Filter> {
        let hand = self.hand;
        let m = self.config.collision_margin;
        let open = HandBoxes::new(hand, hand.max_width);
        let at = |q: &Vector3<f32>, bottom_x: f32, center_y: f32| {
            Vector3::new(q.x - bottom_x, q.y - center_y, q.z)
        };
        let hits_points = |boxes: &HandBoxes, bottom_x: f32, center_y: f32| {
            slab.iter()
                .any(|q| boxes.collides(&at(q, bottom_x, center_y), m))
        };
        let hits_table = |boxes: &HandBoxes, bottom_x: f32, center_y: f32| {
            table.is_some_and(|t| !t.clears(boxes, bottom_x, center_y))
        };
        let collides = |boxes: &HandBoxes, bottom_x: f32, center_y: f32| {
            hits_table(boxes, bottom_x, center_y) || hits_points(boxes, bottom_x, center_y)
        };
        let start = hand.init_bite - hand.hand_depth;
        let clear_of_points: Vec<f32> = self
            .offsets
            .iter()
            .copied()
            .filter(|&c| !hits_points(&open, start, c))
            .collect();
        if clear_of_points.is_empty() {
            return Err(Filter::Collision);
        }
        let free: Vec<f32> = clear_of_points
            .into_iter()
            .filter(|&c| !hits_table(&open, start, c))
            .collect();
        // GPG's chooseMiddleHand. The seed itself lies between the fingers of
        // every placement, so each free one has a point to close on.
        let Some(&center_y) = free.get(free.len().div_ceil(2).saturating_sub(1)) else {
            return Err(Filter::Table);
        };

        let mut bottom_x = start;
        let steps = ((hand.hand_depth - hand.init_bite) / self.config.deepen_step + 1e-4).floor();
        for k in 1..=(steps as usize) {
            let deeper = start + k as f32 * self.config.deepen_step;
            if collides(&open, deeper, center_y) {
                break;
            }
            bottom_x = deeper;
        }

        let mut count = 0usize;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut z_lo, mut z_hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for q in slab {
            let local = at(q, bottom_x, center_y);
            if open.in_closing_region(&local) {
                count += 1;
                lo = lo.min(q.y);
                hi = hi.max(q.y);
                z_lo = z_lo.min(q.z);
                z_hi = z_hi.max(q.z);
            }
        }
        if count < self.config.min_points_between_fingers {
            return Err(Filter::TooFewPointsBetweenFingers);
        }
        let half = 0.5 * self.config.min_closing_height;
        if half > 0.0 && (z_hi < half || z_lo > -half) {
            return Err(Filter::TooShort);
        }
        let span = hi - lo;
        if span < hand.min_width {
            return Err(Filter::TooNarrow);
        }
        let width = (span + self.config.width_clearance).max(hand.min_width);
        let opened = Placement {
            bottom_x,
            center_y,
            width: hand.max_width,
            points: count,
        };
        if width >= hand.max_width {
            return Ok(opened);
        }
        let closed_center = 0.5 * (lo + hi);
        if collides(&HandBoxes::new(hand, width), bottom_x, closed_center) {
            return Ok(opened);
        }
        Ok(Placement {
            bottom_x,
            center_y: closed_center,
            width,
            points: count,
        })
    }
}

/// `frame` turned by `angle` about its normal (right-handed), the binormal
/// kept equal to curvature_axis × normal.
fn turned_about_normal(frame: &LocalFrame, angle: f32) -> LocalFrame {
    if angle == 0.0 {
        return *frame;
    }
    let (s, c) = angle.sin_cos();
    // About n, the right-handed turn takes the curvature axis a towards n × a = −binormal.
    let curvature_axis = frame.curvature_axis * c - frame.binormal * s;
    LocalFrame {
        curvature_axis,
        binormal: curvature_axis.cross(&frame.normal),
        ..*frame
    }
}

/// Approach and closing directions of the hand rotated by `angle` about the
/// frame's curvature axis (GPG's `frame · rot_binormal · rot_z(angle)`).
fn hand_axes(frame: &LocalFrame, angle: f32) -> (Vector3<f32>, Vector3<f32>) {
    let (s, c) = angle.sin_cos();
    let inward = -frame.normal;
    let approach = inward * c + frame.binormal * s;
    let closing = -inward * s + frame.binormal * c;
    (approach, closing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_axes_are_right_handed_about_the_curvature_axis() {
        let frame = LocalFrame {
            sample: Point3::origin(),
            normal: Vector3::z(),
            binormal: Vector3::x().cross(&Vector3::z()),
            curvature_axis: Vector3::x(),
        };
        for angle in [-1.2f32, 0.0, 0.7] {
            let (a, c) = hand_axes(&frame, angle);
            assert!((a.cross(&c) + frame.curvature_axis).norm() < 1e-6);
            assert!((a.dot(&-frame.normal) - angle.cos()).abs() < 1e-6);
        }
    }

    #[test]
    fn turning_about_the_normal_keeps_the_frame_orthonormal() {
        let frame = LocalFrame {
            sample: Point3::origin(),
            normal: Vector3::z(),
            binormal: Vector3::x().cross(&Vector3::z()),
            curvature_axis: Vector3::x(),
        };
        let quarter = turned_about_normal(&frame, PI / 2.0);
        // A right-handed quarter turn about z takes x to y.
        assert!((quarter.curvature_axis - Vector3::y()).norm() < 1e-6);
        assert!((quarter.binormal - quarter.curvature_axis.cross(&Vector3::z())).norm() < 1e-6);
        assert_eq!(quarter.normal, frame.normal);
        let (a, c) = hand_axes(&quarter, 0.0);
        assert!((a + Vector3::z()).norm() < 1e-6 && c.dot(&Vector3::x()).abs() > 0.999);
    }

    #[test]
    fn config_errors_name_the_field() {
        let mut c = GpgConfig {
            deepen_step: 0.0,
            ..GpgConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("deepen_step"), "{e}");
        c.deepen_step = 0.005;
        c.width_clearance = 0.001;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("width_clearance"), "{e}");
        c.width_clearance = 0.005;
        c.voxel_size = Some(f32::NAN);
        assert!(c.validate().unwrap_err().to_string().contains("voxel_size"));
        c.voxel_size = None;
        c.num_orientations = 0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("num_orientations")
        );
        GpgConfig::default().validate().unwrap();
        let json = serde_json::to_string(&GpgConfig::default()).unwrap();
        let back: GpgConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, GpgConfig::default());
    }
}
