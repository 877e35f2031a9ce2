//! Our own finger coupling: rapier has no mimic joints, so one closing
//! command drives a force-limited position motor on every movable joint.
//!
//! The command `c` ramps from 0 (open) to 1 (closed). A joint's target is
//! `lower + c · (upper − lower)` ([`JointDrive::Command`]: every joint closes
//! towards its upper limit), `multiplier · q_followed + offset` for a URDF
//! `<mimic>`, or a constant for a held joint (the Barrett spread), always
//! clamped to the joint's limits. A mimic joint follows the *measured* value
//! of the joint it mimics (at most [`MIMIC_LEAD_M`] / [`MIMIC_LEAD_RAD`]
//! ahead of it, and never past its target): a linkage moves both
//! fingers of a Robotiq 2F-85 together, so when one finger is blocked the
//! other stops in the mirror position, and the object stays centred instead
//! of being pushed aside by two force-limited fingers. To act as that
//! linkage, a mimic joint's motor is [`MIMIC_GAIN`] times stiffer, better
//! damped and stronger than its own limits say; the grip force is then the
//! leading joint's. Each motor's force (N) or torque (N·m) is
//! capped at the joint's URDF effort times [`crate::TrialConfig::effort_scale`],
//! so a finger blocked by the object squeezes with at most that force.
//!
//! Underactuation, simply: a *proximal* joint (a revolute joint with another
//! movable joint after it on the same finger) stops where it is once its
//! own link, or its finger's last link (the fingertip), touches the object:
//! its target freezes at its current angle plus [`PROXIMAL_SQUEEZE_RAD`], so
//! it keeps pressing but no longer advances. A contact on the proximal
//! phalanx stops that joint alone and the joints after it wrap on (a Robotiq
//! 3F's encompassing grip); a contact on the fingertip first stops the whole
//! finger, whose tip then presses (its fingertip grip, and a Barrett
//! finger's torque switch). [`ProximalStop`] has the measurements and the
//! alternatives. The last joint of each finger and prismatic joints press
//! with their full force limit.

use crate::gripper::{GripperModel, JointDrive};

/// How far a mimic joint's followed value may run ahead of its leader's
/// measured value: while both move freely it follows the leader's target
/// (so it does not lag the leader by the motors' tracking error), once the
/// leader is blocked it stops this close to the mirror position.
pub const MIMIC_LEAD_M: f32 = 0.0005;
/// [`MIMIC_LEAD_M`] for revolute leaders, radians.
pub const MIMIC_LEAD_RAD: f32 = 0.01;

/// Factor on a mimic joint's motor stiffness, damping and force cap.
pub const MIMIC_GAIN: f32 = 4.0;

/// How far past its angle at first contact a stopped proximal joint keeps
/// pushing, radians. At the default revolute stiffness (20 N·m/rad) 0.2 rad
/// asks 4 N·m, over every shipped proximal joint's effort cap (2 N·m on the
/// 3-finger gripper), so a stopped joint presses with its actuator's full
/// torque, as a real motor behind a blocked phalanx does; 0.05 rad (1 N·m)
/// left a fingertip grip too weak to lift a box (docs/PERFORMANCE.md).
pub const PROXIMAL_SQUEEZE_RAD: f32 = 0.2;

/// Which contacts stop a proximal joint (module doc). Measured with the
/// 3-finger gripper (top 10 GPG grasps on the true cloud, 2 views an
/// object, `eval-grasp --experiments success`; docs/PERFORMANCE.md has the
/// table): under [`ProximalStop::OwnLink`] a fingertip that meets a short
/// object first (a top grasp of a lying box or can) is dragged up its side
/// by the joints behind it and over its top.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProximalStop {
    /// A contact on the joint's own link, or on its finger's last link (the
    /// fingertip): a Robotiq 3F's fingertip grip when the tip meets the
    /// object first, its encompassing grip when a proximal phalanx does.
    #[default]
    Fingertip,
    /// Only a contact on the joint's own child link.
    OwnLink,
}

/// Per joint, whether a contact now stops it under `rule`, from the object
/// contact count of each body ([`GripperModel::bodies`] order).
pub fn stopping_contacts(
    gripper: &GripperModel,
    contacts_per_body: &[u32],
    rule: ProximalStop,
) -> Vec<bool> {
    let mut touches: Vec<bool> = (0..gripper.bodies.len())
        .map(|b| contacts_per_body.get(b).copied().unwrap_or(0) > 0)
        .collect();
    let mut carried: Vec<bool> = (0..touches.len())
        .map(|b| rule == ProximalStop::Fingertip && touches[b] && is_fingertip(gripper, b))
        .collect();
    // A body's parent has a lower index, so one pass from the last joint back
    // carries a contact to every body before it.
    for j in gripper.joints.iter().rev() {
        if carried[j.child_body] {
            carried[j.parent_body] = true;
        }
    }
    for (t, c) in touches.iter_mut().zip(&carried) {
        *t |= *c;
    }
    gripper
        .joints
        .iter()
        .map(|j| touches[j.child_body])
        .collect()
}

/// Whether body `b` is the last link of a finger (no joint leaves it).
pub fn is_fingertip(gripper: &GripperModel, b: usize) -> bool {
    gripper.bodies[b].finger.is_some() && !gripper.joints.iter().any(|j| j.parent_body == b)
}

/// The motor target of every movable joint of `gripper` for command `c`
/// with every joint where the command puts it (mimic joints following
/// their leader's target), before any proximal joint is frozen.
pub fn joint_targets(gripper: &GripperModel, c: f32) -> Vec<f32> {
    let c = c.clamp(0.0, 1.0);
    let commanded = |i: usize| {
        let j = &gripper.joints[i];
        j.lower + c * (j.upper - j.lower)
    };
    gripper
        .joints
        .iter()
        .map(|j| {
            let q = match j.drive {
                JointDrive::Command => j.lower + c * (j.upper - j.lower),
                JointDrive::Mimic {
                    joint,
                    multiplier,
                    offset,
                } => {
                    // A mimic of a held joint follows the held value.
                    let followed = match gripper.joints[joint].drive {
                        JointDrive::Held(v) => v,
                        _ => commanded(joint),
                    };
                    multiplier * followed + offset
                }
                JointDrive::Held(v) => v,
            };
            q.clamp(j.lower, j.upper)
        })
        .collect()
}

/// Per-joint state of the underactuation rule during one trial.
#[derive(Debug, Clone)]
pub struct Coupling {
    /// `Some(target)` once a proximal joint has stopped.
    frozen: Vec<Option<f32>>,
}

impl Coupling {
    /// A fresh state for `gripper`: no joint stopped yet.
    pub fn new(gripper: &GripperModel) -> Coupling {
        Coupling {
            frozen: vec![None; gripper.joints.len()],
        }
    }

    /// Targets for command `c`, given each joint's current value and whether
    /// its child body touches the object now.
    pub fn targets(
        &mut self,
        gripper: &GripperModel,
        c: f32,
        current: &[f32],
        child_touches: &[bool],
    ) -> Vec<f32> {
        let mut targets = joint_targets(gripper, c);
        for (i, j) in gripper.joints.iter().enumerate() {
            if let JointDrive::Mimic {
                joint,
                multiplier,
                offset,
            } = j.drive
                && let Some(&q) = current.get(joint)
                && !matches!(gripper.joints[joint].drive, JointDrive::Held(_))
            {
                let leader = &gripper.joints[joint];
                let lead = leader.lower + c.clamp(0.0, 1.0) * (leader.upper - leader.lower);
                let ahead = match leader.kind {
                    crate::urdf::JointKind::Prismatic => MIMIC_LEAD_M,
                    _ => MIMIC_LEAD_RAD,
                };
                let followed = if leader.upper >= leader.lower {
                    lead.min(q + ahead)
                } else {
                    lead
                };
                targets[i] = (multiplier * followed + offset).clamp(j.lower, j.upper);
            }
            let stoppable = j.proximal && !matches!(j.drive, JointDrive::Held(_));
            if stoppable
                && self.frozen[i].is_none()
                && child_touches.get(i).copied().unwrap_or(false)
            {
                let q = current.get(i).copied().unwrap_or(targets[i]);
                self.frozen[i] = Some((q + PROXIMAL_SQUEEZE_RAD).clamp(j.lower, j.upper));
            }
            if let Some(f) = self.frozen[i] {
                targets[i] = f.min(targets[i]);
            }
        }
        targets
    }

    /// Which joints have stopped on contact.
    pub fn frozen(&self) -> Vec<bool> {
        self.frozen.iter().map(Option::is_some).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gripper::{BuiltinGripper, GripperModel};

    #[test]
    fn mimic_follows_and_limits_clamp() {
        let g = GripperModel::builtin(BuiltinGripper::ParallelJaw).unwrap();
        assert_eq!(joint_targets(&g, 0.0), vec![0.0, 0.0]);
        let half = joint_targets(&g, 0.5);
        assert!((half[0] - 0.02125).abs() < 1e-6 && (half[1] - half[0]).abs() < 1e-7);
        assert_eq!(joint_targets(&g, 7.0), joint_targets(&g, 1.0));
    }

    #[test]
    fn a_fingertip_contact_stops_its_whole_finger_only_under_the_fingertip_rule() {
        let g = GripperModel::builtin(BuiltinGripper::ThreeFinger).unwrap();
        let joint = |n: &str| g.joint_index(n).unwrap();
        let (m1, m2, m3) = (
            joint("finger_middle_joint_1"),
            joint("finger_middle_joint_2"),
            joint("finger_middle_joint_3"),
        );
        let other = joint("finger_1_joint_1");
        let mut per_body = vec![0; g.bodies.len()];
        per_body[g.joints[m3].child_body] = 2;
        let own = stopping_contacts(&g, &per_body, ProximalStop::OwnLink);
        assert!(!own[m1] && !own[m2] && own[m3] && !own[other]);
        let tip = stopping_contacts(&g, &per_body, ProximalStop::Fingertip);
        assert!(tip[m1] && tip[m2] && tip[m3] && !tip[other]);
        // A contact between stops its own joint alone under either rule.
        let mut per_body = vec![0; g.bodies.len()];
        per_body[g.joints[m2].child_body] = 1;
        for rule in [ProximalStop::Fingertip, ProximalStop::OwnLink] {
            let s = stopping_contacts(&g, &per_body, rule);
            assert!(!s[m1] && s[m2] && !s[m3], "{rule:?}");
        }
        assert!(is_fingertip(&g, g.joints[m3].child_body));
        assert!(!is_fingertip(&g, g.joints[m2].child_body) && !is_fingertip(&g, 0));
    }

    #[test]
    fn proximal_joint_stops_on_contact_distal_goes_on() {
        let g = GripperModel::builtin(BuiltinGripper::ThreeFinger).unwrap();
        let j1 = g.joint_index("finger_middle_joint_1").unwrap();
        let j3 = g.joint_index("finger_middle_joint_3").unwrap();
        assert!(g.joints[j1].proximal && !g.joints[j3].proximal);
        let mut c = Coupling::new(&g);
        let n = g.joints.len();
        let mut touch = vec![false; n];
        touch[j1] = true;
        touch[j3] = true;
        let now = joint_targets(&g, 0.3);
        c.targets(&g, 0.3, &now, &touch);
        let later = c.targets(&g, 1.0, &now, &vec![false; n]);
        assert!((later[j1] - (now[j1] + PROXIMAL_SQUEEZE_RAD)).abs() < 1e-6);
        assert_eq!(later[j3], g.joints[j3].upper);
        assert!(c.frozen()[j1] && !c.frozen()[j3]);
    }
}
