//! The parallel-jaw box model a grasp planner should assume for a gripper:
//! [`GripperModel::planning_hand`] (with its finger spans and height rule,
//! [`GripperModel::planning`]).
//!
//! Planners (GPG, the antipodal sampler of `grasp-proposal`) and the
//! analytic scorer see a hand as [`HandGeometry`]'s boxes in the GPG hand
//! frame: a closing region `x ∈ [0, hand_depth]`, `|y| ≤ w/2`,
//! `|z| ≤ hand_height/2` between two finger boxes of width `finger_width`.
//! Planning for one gripper with another's boxes gives grasps the gripper
//! cannot execute: the object lands on a finger base the planner did not
//! know was there, or outside the reach of its fingertips. So each
//! gripper's boxes are read off its own colliders, fully open (closing
//! command 0, the pose every trial starts in):
//!
//! - `max_width` is twice the smallest distance from the hand's x–z plane
//!   to any finger collider (the narrowest gap of the open hand, usually at
//!   the finger bases of hands whose fingers splay outwards), so an object
//!   that fits the planner's closing region fits between the open fingers;
//! - `finger_width` reaches from there to the farthest finger collider
//!   along ±y, `hand_height` spans every collider along z (palm included),
//!   so a planner that keeps its boxes clear of the object keeps the real
//!   fingers clear on the way in;
//! - `hand_depth` is the reach along the approach of the *shortest* finger
//!   (every finger reaches an object point the planner puts between them);
//! - `min_width` is the gap left fully closed (0 where fingers meet or
//!   cross), `force_limit_n` the effort of a prismatic finger joint;
//!   `init_bite` is GPG's 1 cm, capped below the depth.
//!
//! Fingers are told apart by side: a finger whose open colliders lie on
//! +y closes towards −y and vice versa. A gripper with no finger on one
//! side cannot be modelled as two opposed jaws, and is refused. Metres.

use grasp_proposal::{FingerSpans, HandGeometry};
use nalgebra::Isometry3;

use crate::convert::pose_to_rapier;
use crate::coupling::joint_targets;
use crate::error::{Result, SimError};
use crate::gripper::GripperModel;
use crate::scene::forward_kinematics;
use crate::urdf::JointKind;

/// How far past a finger's nearest edge an object must reach to be pressed by it, metres.
pub const FINGER_OVERLAP_M: f32 = 0.005;

/// GPG's initial bite, metres (its default `init_bite`).
const INIT_BITE_M: f32 = 0.01;

/// Axis-aligned bounds in the hand frame: `[min, max]` per axis.
type Bounds = [[f32; 2]; 3];

fn empty() -> Bounds {
    [[f32::INFINITY, f32::NEG_INFINITY]; 3]
}

fn grow(b: &mut Bounds, o: &Bounds) {
    for k in 0..3 {
        b[k][0] = b[k][0].min(o[k][0]);
        b[k][1] = b[k][1].max(o[k][1]);
    }
}

impl GripperModel {
    /// Bounds of each body's colliders in the hand frame at closing command `c`.
    fn body_bounds(&self, c: f32) -> Vec<Bounds> {
        let q = joint_targets(self, c);
        let hand_from_root: Isometry3<f32> = self.root_from_hand.inverse();
        let poses = forward_kinematics(self, &hand_from_root, &q);
        self.bodies
            .iter()
            .zip(&poses)
            .map(|(body, pose)| {
                let mut b = empty();
                for (local, shape) in &body.shapes {
                    let aabb = shape.compute_aabb(&pose_to_rapier(&(pose * local)));
                    let (lo, hi) = (aabb.mins, aabb.maxs);
                    grow(&mut b, &[[lo.x, hi.x], [lo.y, hi.y], [lo.z, hi.z]]);
                }
                b
            })
            .collect()
    }

    /// Each finger's bounds (all its bodies) at closing command `c`.
    fn finger_bounds(&self, c: f32) -> Vec<Bounds> {
        let bodies = self.body_bounds(c);
        let mut fingers = vec![empty(); self.fingers.len()];
        for (body, b) in self.bodies.iter().zip(&bodies) {
            if let Some(f) = body.finger {
                grow(&mut fingers[f], b);
            }
        }
        fingers
    }

    /// The box model of this gripper a planner should assume (module doc).
    ///
    /// Errors when a side of the closing axis has no finger, when the open
    /// fingers leave no gap, or when the gripper has no collider on a finger.
    pub fn planning_hand(&self) -> Result<HandGeometry> {
        let invalid = |m: String| SimError::invalid("planning_hand", m);
        let all = self.body_bounds(0.0);
        let open = self.finger_bounds(0.0);
        // Distance of a finger's inner face from the x–z plane, its outer
        // face's, and its side.
        let mut sides = (false, false);
        let (mut inner, mut outer, mut depth) = (f32::INFINITY, 0.0f32, f32::INFINITY);
        for (name, b) in self.fingers.iter().zip(&open) {
            let [x, y, _] = b;
            if !(y[0].is_finite() && y[1].is_finite()) {
                return Err(invalid(format!("finger `{name}` has no collider")));
            }
            let (near, far) = if y[0] + y[1] >= 0.0 {
                sides.0 = true;
                (y[0], y[1])
            } else {
                sides.1 = true;
                (-y[1], -y[0])
            };
            inner = inner.min(near);
            outer = outer.max(far);
            depth = depth.min(x[1]);
        }
        if !(sides.0 && sides.1) {
            return Err(invalid(format!(
                "`{}` has fingers on only one side of its closing axis (hand y): \
                 it is not a pair of opposed jaws",
                self.name
            )));
        }
        if !(inner > 0.0 && depth > 0.0) {
            return Err(invalid(format!(
                "`{}` fully open leaves no gap between its fingers \
                 (nearest finger {inner} m from the hand's x–z plane, reach {depth} m)",
                self.name
            )));
        }
        let half_height = all
            .iter()
            .flat_map(|b| [b[2][0].abs(), b[2][1].abs()])
            .filter(|v| v.is_finite())
            .fold(0.0f32, f32::max);
        // Closed: the gap left between the two sides' nearest faces.
        let closed = self.finger_bounds(1.0);
        let mut gap = f32::INFINITY;
        for (b_open, b) in open.iter().zip(&closed) {
            let near = if b_open[1][0] + b_open[1][1] >= 0.0 {
                b[1][0]
            } else {
                -b[1][1]
            };
            gap = gap.min(near);
        }
        let min_width = (2.0 * gap).max(0.0).min(0.5 * inner);
        let prismatic = self
            .joints
            .iter()
            .filter(|j| j.kind == JointKind::Prismatic && j.parent_body == 0)
            .map(|j| j.effort)
            .fold(None, |m: Option<f32>, e| Some(m.map_or(e, |m| m.min(e))));
        let hand = HandGeometry {
            min_width,
            max_width: 2.0 * inner,
            finger_width: outer - inner,
            hand_depth: depth,
            hand_height: 2.0 * half_height,
            init_bite: INIT_BITE_M.min(0.5 * depth),
            force_limit_n: prismatic,
        };
        hand.validate().map_err(|e| invalid(e.to_string()))?;
        Ok(hand)
    }
}

impl GripperModel {
    /// Where each finger presses along the hand's z axis, fully open: the z interval of each
    /// finger's colliders, the fingers told apart by side as [`GripperModel::planning_hand`]
    /// does (`grasp_proposal::fingers`). A scorer reads each finger's contact within its own
    /// interval: the 3-finger gripper's pair presses at z = ±3 cm, not between.
    ///
    /// Errors when a finger has no collider or a side has no finger.
    pub fn planning_finger_spans(&self) -> Result<FingerSpans> {
        let invalid = |m: String| SimError::invalid("planning_finger_spans", m);
        let mut spans = FingerSpans {
            left: Vec::new(),
            right: Vec::new(),
        };
        for (name, [_, y, z]) in self.fingers.iter().zip(self.finger_bounds(0.0)) {
            if !y.iter().chain(&z).all(|v| v.is_finite()) {
                return Err(invalid(format!("finger `{name}` has no collider")));
            }
            if y[0] + y[1] >= 0.0 {
                spans.right.push(z);
            } else {
                spans.left.push(z);
            }
        }
        spans
            .validate()
            .map_err(|e| invalid(format!("`{}`: {e}", self.name)))?;
        Ok(spans)
    }

    /// How far the object must reach along the hand's z axis, metres, for every finger to
    /// meet it: on a side whose open fingers leave the hand's centre plane z = 0 uncovered
    /// (the 3-finger gripper's pair at z = ±3 cm), an object centred there must extend past
    /// the nearest finger edge on both sides, plus [`FINGER_OVERLAP_M`] to be pressed, or the
    /// pair straddles it and the lone finger pushes it out. 0 when every side covers z = 0
    /// (a parallel jaw). A planner requires this span of the points between the fingers.
    pub fn planning_min_closing_height(&self) -> f32 {
        let bodies = self.body_bounds(0.0);
        let open = self.finger_bounds(0.0);
        // Per side (+y, −y): the z intervals of its fingers' bodies.
        let mut sides: [Vec<[f32; 2]>; 2] = [Vec::new(), Vec::new()];
        for (body, b) in self.bodies.iter().zip(&bodies) {
            let Some(f) = body.finger else { continue };
            let Some(fb) = open.get(f) else { continue };
            if !(b[2][0].is_finite() && b[2][1].is_finite()) {
                continue;
            }
            let side = usize::from(fb[1][0] + fb[1][1] < 0.0);
            sides[side].push(b[2]);
        }
        let mut half = 0.0f32;
        for intervals in &sides {
            if intervals.is_empty() || intervals.iter().any(|z| z[0] <= 0.0 && z[1] >= 0.0) {
                continue;
            }
            let above = intervals.iter().filter(|z| z[0] > 0.0).map(|z| z[0]);
            let below = intervals.iter().filter(|z| z[1] < 0.0).map(|z| -z[1]);
            let reach = above.chain(below).fold(f32::INFINITY, f32::min);
            if reach.is_finite() {
                half = half.max(reach + FINGER_OVERLAP_M);
            }
        }
        2.0 * half
    }

    /// All a planner needs of this gripper at once: [`GripperModel::planning_hand`],
    /// [`GripperModel::planning_finger_spans`] and
    /// [`GripperModel::planning_min_closing_height`], with their errors.
    pub fn planning(&self) -> Result<GripperPlanning> {
        Ok(GripperPlanning {
            hand: self.planning_hand()?,
            fingers: self.planning_finger_spans()?,
            min_closing_height: self.planning_min_closing_height(),
        })
    }
}

/// What a grasp planner should assume of one gripper ([`GripperModel::planning`]): its
/// open hand as boxes, where each finger presses along the hand's z axis (the analytic
/// score's `FingerSpans`), and how far along z the object must reach for every finger to
/// meet it (GPG's `min_closing_height`). Metres.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperPlanning {
    /// The open hand's boxes ([`GripperModel::planning_hand`]).
    pub hand: HandGeometry,
    /// Where each finger presses ([`GripperModel::planning_finger_spans`]).
    pub fingers: FingerSpans,
    /// [`GripperModel::planning_min_closing_height`].
    pub min_closing_height: f32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BuiltinGripper;

    fn hand(kind: BuiltinGripper) -> HandGeometry {
        GripperModel::builtin(kind)
            .unwrap()
            .planning_hand()
            .unwrap()
    }

    #[test]
    fn planning_bundles_the_three_models() {
        for kind in BuiltinGripper::ALL {
            let g = GripperModel::builtin(kind).unwrap();
            let p = g.planning().unwrap();
            assert_eq!(p.hand, g.planning_hand().unwrap(), "{kind:?}");
            assert_eq!(p.fingers, g.planning_finger_spans().unwrap(), "{kind:?}");
            assert_eq!(p.min_closing_height, g.planning_min_closing_height());
        }
    }

    #[test]
    fn only_the_three_finger_pair_needs_a_tall_object() {
        let height = |k| {
            GripperModel::builtin(k)
                .unwrap()
                .planning_min_closing_height()
        };
        assert_eq!(height(BuiltinGripper::ParallelJaw), 0.0);
        // The pair's links (0.025 m along z) sit at z = ±0.03: inner edges at ±0.0175 m,
        // from `urdf/three_finger.urdf`.
        let three = height(BuiltinGripper::ThreeFinger);
        assert!(
            (three - 2.0 * (0.0175 + FINGER_OVERLAP_M)).abs() < 1e-5,
            "{three}"
        );
    }

    #[test]
    fn the_parallel_jaw_gives_the_robotiq_boxes_it_was_built_from() {
        // `urdf/parallel_jaw.urdf` is HandGeometry::ROBOTIQ_2F85 in boxes.
        let h = hand(BuiltinGripper::ParallelJaw);
        let r = HandGeometry::ROBOTIQ_2F85;
        for (got, want) in [
            (h.min_width, r.min_width),
            (h.max_width, r.max_width),
            (h.finger_width, r.finger_width),
            (h.hand_depth, r.hand_depth),
            (h.hand_height, r.hand_height),
            (h.init_bite, r.init_bite),
        ] {
            assert!((got - want).abs() < 1e-5, "{h:?}");
        }
        assert_eq!(h.force_limit_n, Some(60.0));
    }

    #[test]
    fn revolute_hands_give_their_open_fingers_boxes() {
        // three_finger.urdf: finger joints at |y| = 0.065, links 0.02 thick and 0.025 tall
        // (the outer two centred at z = ±0.03), straight chains of 0.12 m open along x; the
        // palm is 0.09 m tall.
        let h = hand(BuiltinGripper::ThreeFinger);
        let want = [0.11, 0.02, 0.12, 0.09];
        let got = [h.max_width, h.finger_width, h.hand_depth, h.hand_height];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-4, "{h:?}");
        }
        assert_eq!(h.force_limit_n, None);
        // Closed, the fingers cross: no gap is left.
        assert_eq!(h.min_width, 0.0);
        // barrett.urdf: flexion joints at |y| = 0.075, links 0.07 + 0.056 m.
        let h = hand(BuiltinGripper::Barrett);
        let want = [0.13, 0.02, 0.126, 0.09];
        let got = [h.max_width, h.finger_width, h.hand_depth, h.hand_height];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-4, "{h:?}");
        }
    }

    /// Spans read off the URDFs' link boxes: the parallel jaw's pads are as tall as its
    /// palm (0.03 m), the 3-finger gripper's lone finger (0.025 m links at z = 0) is on +y
    /// and its pair (at z = ±0.03) on −y, the Barrett's spread pair (links 0.025 m tall at
    /// z = ±0.025, on 0.02 m spread bases) on −y.
    #[test]
    fn finger_spans_follow_the_link_boxes() {
        let spans = |k| {
            GripperModel::builtin(k)
                .unwrap()
                .planning_finger_spans()
                .unwrap()
        };
        let close = |got: &[[f32; 2]], want: &[[f32; 2]]| {
            got.len() == want.len()
                && got
                    .iter()
                    .zip(want)
                    .all(|(g, w)| (g[0] - w[0]).abs() < 1e-5 && (g[1] - w[1]).abs() < 1e-5)
        };
        let pj = spans(BuiltinGripper::ParallelJaw);
        assert!(close(&pj.left, &[[-0.015, 0.015]]), "{pj:?}");
        assert!(close(&pj.right, &[[-0.015, 0.015]]), "{pj:?}");
        let three = spans(BuiltinGripper::ThreeFinger);
        assert!(close(&three.right, &[[-0.0125, 0.0125]]), "{three:?}");
        let mut pair = three.left.clone();
        pair.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert!(
            close(&pair, &[[-0.0425, -0.0175], [0.0175, 0.0425]]),
            "{three:?}"
        );
        let barrett = spans(BuiltinGripper::Barrett);
        assert_eq!(
            (barrett.left.len(), barrett.right.len()),
            (2, 1),
            "{barrett:?}"
        );
        let mut pair = barrett.left.clone();
        pair.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert!(
            close(&pair, &[[-0.0375, -0.0125], [0.0125, 0.0375]]),
            "{barrett:?}"
        );
    }

    #[test]
    fn a_gripper_with_fingers_on_one_side_is_refused() {
        let mut g = GripperModel::builtin(BuiltinGripper::ParallelJaw).unwrap();
        // The hand frame 0.1 m towards −y of the palm: both fingers lie on its +y side.
        g.root_from_hand = Isometry3::translation(0.0, -0.1, 0.0);
        let e = g.planning_hand().unwrap_err().to_string();
        assert!(e.contains("one side"), "{e}");
        let e = g.planning_finger_spans().unwrap_err().to_string();
        assert!(e.contains("left") && e.contains("no finger"), "{e}");
    }
}
