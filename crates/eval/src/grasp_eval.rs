//! The grasp experiments of the paper, per held-out view, in the simulator.
//!
//! Frames: every cloud, mesh and grasp here is in the view's *rest frame*:
//! the world frame (table top z = 0, z up) shifted horizontally so the
//! object's origin is over the world origin. The object stands as it came to
//! rest; the camera pose is the view's. Metres, radians.
//!
//! - **GraspIt!-style** ([`crate::graspit_eval::graspit_view`], the paper's Table V): each method's
//!   cloud is meshed (α-hull, `cloud::reconstruction`), antipodal grasps are
//!   planned on that mesh and ranked by the analytic score, and each planned
//!   grasp is closed in the simulator twice, with approach-and-close only (no
//!   lift), as GraspIt! does: on the method's mesh (the *planned* grasp) and
//!   on the true mesh (the *executed* one). Joint error = mean |Δq| over the
//!   gripper's driven revolute joints (degrees), pose error = |Δ| of where
//!   the approach stopped (millimetres; the hand only moves along its
//!   approach). A plan counts only if at least two fingers touch the
//!   method's mesh. Each executed grasp is also run through the full trial
//!   (lift, shake, hold) on the true object for a success rate.
//! - **With vs without completion** ([`success_view`], the paper's real-robot
//!   table): GPG grasps proposed on the partial cloud, on the completed cloud
//!   and on the true cloud, ranked by the analytic cloud score; the top K of
//!   each run through the full trial on the true object with each gripper.
//!
//! Every planner plans for the gripper that executes: its hand boxes are the
//! gripper's own ([`planning_hand`]), not one hand for all.
//!
//! Every planner knows the table top (z = 0 of the rest frame, or where the
//! method's mesh rests): GPG and the antipodal sampler place and deepen the
//! hand around it, so no hand passes through it at the grasp or where a
//! trial starts (20 cm back), and approaches come from above.

use std::collections::BTreeMap;

use cloud::PointCloud;
use completion::visibility::DEFAULT_MARGIN_M;
use completion::{Completer, Silhouette, fuse_by_visibility, mirror_completion};
use dataset::views::ObjectView;
use grasp_proposal::{
    AntipodalConfig, FingerSpans, GpgConfig, Grasp, HandGeometry, NormalOrientation, SupportPlane,
    propose_antipodal,
};
use grasp_quality::{GraspPlanner, Scorer};
use grasp_sim::{
    BuiltinGripper, GripperModel, ObjectOptions, SimObject, TrialConfig, TrialReport,
    simulate_grasps,
};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use serde::Serialize;

use crate::error::{Context, Result};
pub use crate::tally::{TrialTally, wilson_interval};

/// Start of a trial behind the grasp along the approach (the protocol's 20 cm).
pub(crate) const APPROACH_BACK_M: f32 = 0.20;
/// Clearance the hand must keep above the table, metres.
const TABLE_MARGIN_M: f32 = 0.002;
/// The table top at height `z_m` (z up) as the antipodal sampler's support plane: the hand
/// keeps [`TABLE_MARGIN_M`] above it over its last `approach_back_m` of approach.
pub(crate) fn table_plane(z_m: f32, approach_back_m: f32) -> SupportPlane {
    SupportPlane {
        margin_m: TABLE_MARGIN_M,
        ..SupportPlane::table(z_m, approach_back_m)
    }
}

/// What the partial of a held-out view is of its object's silhouette
/// (`completion::Silhouette`): the views of `dataset::views` with its default settings, the
/// only ones the experiments render, are lone objects wholly inside the image.
const VIEW_SILHOUETTE: Silhouette = Silhouette::Whole;

/// Spacing of the columns under every cloud point that GPG plans on and the ranking scores
/// (`grasp_proposal::SupportPlane::fill_below`): the space under the object, which no
/// camera above the table sees, is an obstacle. Chosen on the validation objects, `demo
/// --seed` 7, 8 and 9 (72 views, the top 10 grasps each); grasps that held without → with
/// the fill: parallel jaw partial 280 → 300 of 490, completed 292 of 490 → 305 of 489,
/// truth 368 of 480 → 367 of 481; 3-finger partial 173 → 193, completed 172 → 205, truth
/// 223 → 253, each of 480. What led to it: of the parallel-jaw grasps planned on the
/// completed windex bottle, lying (seeds 1 and 7), that struck the true object, 30 of 59 did
/// so with fingertips under its widest part; that bottle itself did not gain.
const SUPPORT_FILL_STEP_M: f32 = 0.004;

/// Where a method's cloud comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The partial cloud as seen.
    Partial,
    /// The partial and its mirror image (`completion::mirror_completion`).
    Mirror,
    /// The network, fed the partial in the object frame (the paper's canonical).
    OursCanonical,
    /// The network, fed the partial in the camera frame (the paper's arbitrary).
    OursCamera,
    /// Ground-truth points of the true mesh: the floor (or ceiling) of the table.
    GroundTruth,
}

impl Method {
    /// The method's kebab-case name, as in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::Partial => "partial",
            Method::Mirror => "mirror",
            Method::OursCanonical => "ours-canonical",
            Method::OursCamera => "ours-camera",
            Method::GroundTruth => "ground-truth",
        }
    }

    /// The paper's Table V row (joint error °, pose error mm), where it has one.
    pub fn paper_graspit(self) -> Option<(f64, f64)> {
        match self {
            Method::Partial => Some((6.27, 20.8)),
            Method::Mirror => Some((4.05, 15.6)),
            Method::OursCanonical => Some((1.15, 0.4)),
            Method::OursCamera => Some((2.02, 0.2)),
            Method::GroundTruth => None,
        }
    }
}

/// One view, moved into its rest frame.
pub struct RestView<'a> {
    /// The held-out view (world frame).
    pub view: &'a ObjectView,
    /// Camera frame to rest frame (metres).
    pub rest_from_camera: Isometry3<f32>,
    /// Object frame to rest frame (metres).
    pub rest_from_object: Isometry3<f32>,
    /// The true object for trials.
    pub truth: SimObject,
}

impl<'a> RestView<'a> {
    /// Moves `view` into its rest frame and builds the collider of its true object.
    pub fn new(view: &'a ObjectView) -> Result<Self> {
        let t = view.world_from_object.translation.vector;
        let rest_from_world = Isometry3::from_parts(
            Translation3::new(-t.x, -t.y, 0.0),
            nalgebra::UnitQuaternion::identity(),
        );
        let rest_from_object = rest_from_world * view.world_from_object;
        let mesh = view.mesh.transformed(&rest_from_object);
        let truth = SimObject::from_mesh(&mesh, &ObjectOptions::default())
            .with_context(|| format!("building the collider of {}", view.object))?;
        Ok(RestView {
            view,
            rest_from_camera: rest_from_world * view.world_from_camera,
            rest_from_object,
            truth,
        })
    }

    /// The camera's position in the rest frame, metres.
    pub fn viewpoint(&self) -> Point3<f32> {
        self.rest_from_camera * Point3::origin()
    }

    /// The partial cloud as seen, in the rest frame, metres.
    pub fn partial(&self) -> Vec<Point3<f32>> {
        self.view
            .partial_camera
            .iter()
            .map(|p| self.rest_from_camera * p)
            .collect()
    }

    /// The network's completion of the partial (`method` picks the input frame: the
    /// object's or the camera's), as dense as the partial, snapped onto the seen points
    /// (`completion::Completer::complete_snapped` in the input frame), moved to the rest
    /// frame, then fused with the seen points by what the camera could see
    /// (`completion::fuse_by_visibility`, the steps of `complete --fuse
    /// --whole-silhouette`): the seen points, and the completion only where the camera could
    /// not see. Metres.
    ///
    /// Grasps are planned on that fusion rather than on the completion's points farther than
    /// 3 cm from every seen point (`completion::fuse_with_partial`, planned on until
    /// 2026-12-25): a radius drops the whole completion of a thin object (the screwdriver's
    /// and the knife's planning clouds were their partials), and leaves a band without points
    /// round the seen surface. On the validation objects (`demo --seed` 7, 8 and 9, 72 views,
    /// the top 10 grasps each) the grasps on the completion that held went from 305 of 489 to
    /// 330 of 490 with the parallel jaw and from 205 to 211 of 480 with the 3-finger gripper
    /// (the partial: 300 of 490 and 193 of 480); a 1 cm radius gave 310 and 184.
    fn fused_completion(
        &self,
        method: Method,
        completer: &Completer,
        seed: u64,
    ) -> Result<PointCloud> {
        let (input, rest_from_input) = if method == Method::OursCanonical {
            (self.view.partial_object(), self.rest_from_object)
        } else {
            (self.view.partial_camera.clone(), self.rest_from_camera)
        };
        // As dense as the partial: GPG's collision test needs density. Snapped: the seen
        // surface fixes where the object is better than the estimated normalisation did.
        let (snapped, _) = completer.complete_snapped(&PointCloud::new(input), seed)?;
        let in_rest = snapped
            .points()
            .iter()
            .map(|p| rest_from_input * p)
            .collect();
        let (fused, _) = fuse_by_visibility(
            &PointCloud::new(in_rest),
            &PointCloud::new(self.partial()),
            &self.viewpoint(),
            DEFAULT_MARGIN_M,
            VIEW_SILHOUETTE,
        )?;
        Ok(fused)
    }

    /// The cloud `method` gives for this view (rest frame, metres), points
    /// below the table top dropped. `None` when the method needs a network
    /// and there is none.
    pub fn cloud(
        &self,
        method: Method,
        completer: Option<&Completer>,
        seed: u64,
    ) -> Result<Option<Vec<Point3<f32>>>> {
        let points = match method {
            Method::Partial => self.partial(),
            Method::Mirror => mirror_completion(&self.partial(), &self.viewpoint(), &Vector3::z())?,
            Method::GroundTruth => self
                .view
                .complete_object
                .iter()
                .map(|p| self.rest_from_object * p)
                .collect(),
            Method::OursCanonical | Method::OursCamera => {
                let Some(c) = completer else {
                    return Ok(None);
                };
                self.fused_completion(method, c, seed)?.points().to_vec()
            }
        };
        Ok(usable(points))
    }
}

/// The points not below the table top, if there are at least three: a cloud to plan on.
fn usable(points: impl IntoIterator<Item = Point3<f32>>) -> Option<Vec<Point3<f32>>> {
    let kept = above_table(points);
    (kept.len() >= 3).then_some(kept)
}

/// The points not below the table top (rest frame: the table is z = 0).
fn above_table(points: impl IntoIterator<Item = Point3<f32>>) -> Vec<Point3<f32>> {
    points
        .into_iter()
        .filter(|p| p.z >= -TABLE_MARGIN_M)
        .collect()
}

/// The shipped gripper called `name` (`parallel`, `three-finger`, `barrett`).
pub fn builtin_gripper(name: &str) -> Result<GripperModel> {
    let kind =
        BuiltinGripper::from_name(name).with_context(|| format!("unknown gripper `{name}`"))?;
    Ok(GripperModel::builtin(kind)?)
}

/// What every experiment shares: the hand the planners fall back on, the
/// trial protocol and the seed of the planners and trials.
pub struct Protocol<'a> {
    /// The hand planned for when a gripper gives no box model of its own
    /// ([`planning_hand`]); every shipped gripper gives one.
    pub hand: &'a HandGeometry,
    /// The trial protocol (approach, close, lift, shake, hold).
    pub trial: TrialConfig,
    /// Seed of the planners and trials.
    pub seed: u64,
    /// Try grasps also on views where the object, as it rests, cannot fit the gripper
    /// ([`unfit_reason`]); by default such views are counted apart and not tried.
    pub try_unfit: bool,
}

/// The hand to plan `gripper`'s grasps for: its own box model
/// ([`GripperModel::planning_hand`], read off its open colliders), else
/// `fallback`. Grasps planned for another hand's boxes put the object where
/// this gripper has a finger base, or beyond its fingertips.
pub fn planning_hand(gripper: &GripperModel, fallback: &HandGeometry) -> HandGeometry {
    gripper.planning_hand().unwrap_or(*fallback)
}

/// Where `gripper`'s fingers press along the hand's z axis
/// ([`GripperModel::planning_finger_spans`]), else one finger a side over the height of
/// `hand`, its planning hand (`grasp_proposal::FingerSpans::whole`). The 3-finger
/// gripper's pair presses at z = ±3 cm: a score that reads one contact a side from every
/// point between its boxes credits the pair with points between its two fingers.
pub fn planning_finger_spans(gripper: &GripperModel, hand: &HandGeometry) -> FingerSpans {
    gripper
        .planning_finger_spans()
        .unwrap_or_else(|_| FingerSpans::whole(hand))
}

/// Top-K GPG grasps of one cloud (rest frame: the table is z = 0), ranked by the analytic
/// cloud score with each finger's contact read where `fingers` puts it
/// (`grasp_quality::Scorer::AnalyticPerFinger`), with their scores:
/// `grasp_quality::GraspPlanner` with the table and the cloud filled down to it
/// ([`SUPPORT_FILL_STEP_M`]). `min_closing_height` is the gripper's
/// ([`GpgConfig::min_closing_height`]).
pub fn ranked_gpg_grasps(
    points: &[Point3<f32>],
    viewpoint: Option<Point3<f32>>,
    hand: &HandGeometry,
    fingers: &FingerSpans,
    min_closing_height: f32,
    k: usize,
    seed: u64,
) -> Result<(Vec<Grasp>, Vec<f32>)> {
    let config = GpgConfig {
        normal_orientation: match viewpoint {
            Some(v) => NormalOrientation::TowardsViewpoint([v.x, v.y, v.z]),
            None => NormalOrientation::AwayFromCentroid,
        },
        num_samples: 200,
        // Closing headings every 22.5° about the normal: on the flat faces of a box GPG's
        // own frame gives one random heading per seed, and a box fits between the fingers
        // only across its narrow side.
        normal_rotations: 8,
        min_closing_height,
        ..GpgConfig::default()
    };
    // The table top of the rest frame: GPG places and deepens the hand around it.
    let mut planner = GraspPlanner::new(*hand)
        .with_gpg(config)
        .with_table(table_plane(0.0, APPROACH_BACK_M))
        .with_fill_below(SUPPORT_FILL_STEP_M)
        .with_scorer(Scorer::AnalyticPerFinger(fingers.clone()));
    let planned = planner
        .plan(&PointCloud::new(points.to_vec()), seed)
        .context("planning GPG grasps")?;
    let kept = planned.proposals.grasps.len().min(k);
    Ok((
        planned.proposals.grasps[..kept].to_vec(),
        // The analytic scorer scores every grasp.
        planned.scores[..kept]
            .iter()
            .map(|s| s.unwrap_or(0.0))
            .collect(),
    ))
}

/// The narrowest width of the object's horizontal outline as it rests (over closing
/// directions in the table plane, 0.5° apart), and its height, metres (rest frame).
pub fn rest_extent(rest: &RestView) -> (f32, f32) {
    let vertices: Vec<Point3<f32>> = rest
        .view
        .mesh
        .vertices()
        .iter()
        .map(|p| rest.rest_from_object * p)
        .collect();
    let height = vertices.iter().map(|p| p.z).fold(0.0, f32::max);
    let narrowest = (0..360)
        .map(|k| {
            let (s, c) = (std::f32::consts::PI * k as f32 / 360.0).sin_cos();
            let (lo, hi) = vertices
                .iter()
                .map(|p| c * p.x + s * p.y)
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            hi - lo
        })
        .fold(f32::INFINITY, f32::min);
    (narrowest, height)
}

/// The bite of the fit test's hand past its contacts, metres ([`unfit_reason`]).
const MIN_FIT_BITE_M: f32 = 0.005;
/// The fit test's least contact distance, metres ([`unfit_reason`]).
const MIN_FIT_WIDTH_M: f32 = 0.01;
/// The fit test's clearance between each open finger and the object, metres
/// ([`unfit_reason`]).
const FIT_CLEARANCE_M: f32 = 0.005;

/// [`unfit_reason`] for each gripper's own planning hand, or all `None` when `protocol`
/// tries unfit views: one fit test per view, shared by every source cloud of it.
pub fn unfit_per_gripper(
    rest: &RestView,
    protocol: &Protocol,
    grippers: &[(String, GripperModel)],
) -> Result<Vec<Option<String>>> {
    grippers
        .iter()
        .map(|(_, gripper)| match protocol.try_unfit {
            true => Ok(None),
            false => unfit_reason(rest, &planning_hand(gripper, protocol.hand)),
        })
        .collect()
}

/// Why the object of this view cannot fit `hand` as it rests, or `None` when it fits: it
/// fits when the antipodal sampler finds, on the true mesh, at least one grasp for `hand`
/// (contacts within the friction cone of μ = 0.5, from 1 cm apart to the opening less
/// 5 mm a side) whose hand clears the table. With the table under it no finger can close
/// from below, so a box lying flat wider than the opening has none, while a clamp too wide
/// overall has one across its handle. The reason names the narrowest horizontal width and
/// the sampler's counts.
pub fn unfit_reason(rest: &RestView, hand: &HandGeometry) -> Result<Option<String>> {
    let mesh = rest.view.mesh.transformed(&rest.rest_from_object);
    let config = AntipodalConfig {
        num_samples: 400,
        num_cone_samples: 2,
        seed: 0,
        support: Some(table_plane(0.0, APPROACH_BACK_M)),
        ..AntipodalConfig::default()
    };
    // Fingertips 5 mm past the contacts rather than GPG's 1 cm bite: a marker lying on the
    // table is held by contacts a centimetre up, which a hand biting 1 cm past them cannot
    // reach without touching the table. Contacts at least 1 cm apart: a pinch across a can's
    // 3 mm top rim is a pair within the opening that no planner grasps.
    // And 5 mm between each open finger and the object: a hand whose open fingers
    // just touch the object's sides cannot be placed around it by any robot that
    // errs by a few millimetres (a tuna can 85.6 mm across, lying, in an 85 mm jaw).
    let reach = HandGeometry {
        init_bite: MIN_FIT_BITE_M,
        min_width: hand.min_width.max(MIN_FIT_WIDTH_M),
        max_width: hand.max_width - 2.0 * FIT_CLEARANCE_M,
        ..*hand
    };
    let found = propose_antipodal(&mesh, &reach, &config)
        .with_context(|| format!("checking that {} fits the hand", rest.view.object))?;
    if !found.grasps.is_empty() {
        return Ok(None);
    }
    let (narrowest, height) = rest_extent(rest);
    let counts: Vec<String> = found
        .rejected
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    Ok(Some(format!(
        "no antipodal grasp within the {:.0} mm opening (less {:.0} mm a side) clears the \
         table (narrowest horizontal width {:.0} mm, {:.0} mm tall; rejected: {})",
        hand.max_width * 1e3,
        FIT_CLEARANCE_M * 1e3,
        narrowest * 1e3,
        height * 1e3,
        counts.join(", ")
    )))
}

/// Trials of one source's top grasps on the true object, per gripper name.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SuccessView {
    /// Gripper name → its trials on this view.
    pub per_gripper: BTreeMap<String, TrialTally>,
    /// Gripper name → grasps planned for it that reached the trials (fewer
    /// than K when GPG found fewer).
    pub grasps_per_gripper: BTreeMap<String, usize>,
    /// The fewest grasps any gripper got.
    pub grasps: usize,
}

/// One gripper's share of the with/without-completion experiment: the grasps
/// planned for its hand and how many held.
pub struct GripperTrials {
    /// The box model GPG planned with ([`planning_hand`]).
    pub hand: HandGeometry,
    /// Best first; fewer than K when GPG found fewer.
    pub grasps: Vec<Grasp>,
    /// The ranking score of each grasp.
    pub scores: Vec<f32>,
    /// One trial per grasp, same order.
    pub reports: Vec<TrialReport>,
}

impl GripperTrials {
    /// How many of the trials passed.
    pub fn passed(&self) -> usize {
        self.reports.iter().filter(|r| r.passed).count()
    }

    /// This view's tally ([`TrialTally::of_view`]).
    pub fn tally(&self) -> TrialTally {
        TrialTally::of_view(&self.scores, &self.reports)
    }
}

/// GPG grasps planned on `points` for `gripper`'s own hand, the top `k` run
/// with `trial` on the true object of `rest`.
#[allow(clippy::too_many_arguments)]
pub fn try_gpg_grasps(
    rest: &RestView,
    points: &[Point3<f32>],
    viewpoint: Option<Point3<f32>>,
    base_hand: &HandGeometry,
    gripper: &GripperModel,
    trial: &TrialConfig,
    k: usize,
    seed: u64,
) -> Result<GripperTrials> {
    let hand = planning_hand(gripper, base_hand);
    // The 3-finger gripper's pair straddles objects shorter than its gap: GPG must see
    // points under every finger.
    let min_height = gripper.planning_min_closing_height();
    let fingers = planning_finger_spans(gripper, &hand);
    let (grasps, scores) =
        ranked_gpg_grasps(points, viewpoint, &hand, &fingers, min_height, k, seed)?;
    let reports = simulate_grasps(&rest.truth, &grasps, gripper, trial, &|| {})
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .context("a trial")?;
    Ok(GripperTrials {
        hand,
        grasps,
        scores,
        reports,
    })
}

/// The with/without-completion experiment of one source cloud on one view:
/// [`try_gpg_grasps`] for each gripper.
pub fn success_view(
    rest: &RestView,
    points: &[Point3<f32>],
    viewpoint: Option<Point3<f32>>,
    protocol: &Protocol,
    grippers: &[(String, GripperModel)],
    unfit: &[Option<String>],
    k: usize,
) -> Result<SuccessView> {
    let mut out = SuccessView::default();
    for ((name, gripper), unfit) in grippers.iter().zip(unfit) {
        if let Some(why) = unfit.clone() {
            out.per_gripper.insert(name.clone(), TrialTally::unfit(why));
            out.grasps_per_gripper.insert(name.clone(), 0);
            continue;
        }
        let t = try_gpg_grasps(
            rest,
            points,
            viewpoint,
            protocol.hand,
            gripper,
            &protocol.trial,
            k,
            protocol.seed,
        )?;
        // A view without a grasp adds no trial but counts as a failed view (TrialTally).
        out.per_gripper.insert(name.clone(), t.tally());
        out.grasps_per_gripper.insert(name.clone(), t.grasps.len());
    }
    out.grasps = out.grasps_per_gripper.values().copied().min().unwrap_or(0);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The with/without-completion protocol on its easiest input: GPG grasps planned on the
    /// true cloud of a procedural box (0.14 × 0.064 × 0.125 m, lying on its side in this
    /// view) for each gripper, the top ten run on the true box. A box whose narrow side fits
    /// both hands must be held by most of them; before the grippers got their own planning
    /// hands and the ranking its sign right, at most one of the ten held with either.
    #[test]
    fn ground_truth_grasps_on_a_procedural_box_mostly_hold() {
        use dataset::synthetic::ObjectCatalog;
        use dataset::views::{ViewConfig, render_object_views};
        let catalog = ObjectCatalog::procedural();
        let views = render_object_views(&catalog, "box", 6, &ViewConfig::default(), 1).unwrap();
        let grippers: Vec<(String, GripperModel)> = [
            grasp_sim::BuiltinGripper::ParallelJaw,
            grasp_sim::BuiltinGripper::ThreeFinger,
        ]
        .into_iter()
        .map(|k| (k.name().to_string(), GripperModel::builtin(k).unwrap()))
        .collect();
        let hand = HandGeometry::default();
        let protocol = Protocol {
            hand: &hand,
            trial: TrialConfig {
                seed: 1,
                ..TrialConfig::default()
            },
            seed: 1,
            try_unfit: false,
        };
        // The first view both grippers fit: redrawing views cut by the image edge changed
        // which comes first, and not every rest pose fits both.
        let (rest, unfit) = views
            .iter()
            .map(|v| {
                let rest = RestView::new(v).unwrap();
                let unfit = unfit_per_gripper(&rest, &protocol, &grippers).unwrap();
                (rest, unfit)
            })
            .find(|(_, unfit)| unfit.iter().all(Option::is_none))
            .expect("no view of six that both grippers fit");
        let points = rest.cloud(Method::GroundTruth, None, 1).unwrap().unwrap();
        let view = success_view(&rest, &points, None, &protocol, &grippers, &unfit, 10).unwrap();
        for (name, tally) in &view.per_gripper {
            assert_eq!(tally.trials, 10);
            assert_eq!(view.grasps_per_gripper[name], 10, "{name}");
            assert!(tally.passed >= 7, "{name}: {}/10 held", tally.passed);
        }
    }

    /// The completed cloud grasps are planned on is `complete_fused`'s (camera frame,
    /// viewpoint at the origin, the whole silhouette) moved to the rest frame, to rounding.
    #[test]
    fn ours_camera_cloud_is_complete_fused_moved_to_rest() {
        use dataset::synthetic::ObjectCatalog;
        use dataset::views::{ViewConfig, render_object_views};
        let catalog = ObjectCatalog::procedural();
        let views = render_object_views(&catalog, "mug", 1, &ViewConfig::default(), 2).unwrap();
        let rest = RestView::new(&views[0]).unwrap();
        let completer = Completer::load(&crate::shipped::shipped_checkpoint()).unwrap();
        let got = &rest
            .cloud(Method::OursCamera, Some(&completer), 3)
            .unwrap()
            .unwrap();
        let partial = PointCloud::new(views[0].partial_camera.clone());
        let fused = completer
            .complete_fused_in(&partial, &Point3::origin(), Silhouette::Whole, 3)
            .unwrap();
        let expected = above_table(
            fused
                .cloud
                .points()
                .iter()
                .map(|p| rest.rest_from_camera * p),
        );
        let n = expected.len();
        assert!(
            got.len().abs_diff(n) * 100 <= n,
            "{} vs {n} points",
            got.len()
        );
        // Every point of each has one of the other within rounding (brute force).
        for (a, b) in [(got, &expected), (&expected, got)] {
            let far = a
                .iter()
                .filter(|p| b.iter().all(|q| (*p - q).norm() > 1e-4))
                .count();
            assert!(
                far * 100 <= a.len(),
                "{far} of {} points unmatched",
                a.len()
            );
        }
        // The seen points come first, all of them that are above the table.
        let seen = above_table(rest.partial());
        assert_eq!(got[..seen.len()], seen[..]);
    }
}
