//! What counts as a pass, and the contact model the fingers hold with.
//!
//! [`PassRule::Lifted`] (the default) counts what a real-robot protocol
//! counts, a lift that holds: at the end of the hold the object's lowest
//! point is at least [`crate::TrialConfig::min_lift_height_m`] (5 cm) above
//! the table top and at least min(2, fingers) fingers touch it (both jaws
//! of the parallel gripper, two of the 3-finger one's three). How far the
//! object moved in the hand on the way (its *slip*) is measured every step
//! and reported, but does not fail the trial: pivots, sag and solver creep
//! are not drops. A trial with no lift phase (`lift_m == 0`, the GraspIt!
//! style close-only trial) skips the height condition; it passes when the
//! fingers closed on the object.
//!
//! [`PassRule::Slip`] is the rule before it: from the start of the lift on,
//! a slip above [`crate::TrialConfig::slip_threshold_m`] fails the trial at
//! once.

use crate::trial::TrialOutcome;

/// How a trial's pass or fail is decided (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PassRule {
    /// Still lifted and in the hand at the end of the hold; a trial that
    /// ends otherwise is [`TrialOutcome::Dropped`].
    #[default]
    Lifted,
    /// Slip within [`crate::TrialConfig::slip_threshold_m`] at every step from
    /// the lift on; over it ends the trial as [`TrialOutcome::Slipped`].
    Slip,
}

/// Rapier's contact friction models, named here so that a configuration
/// serialises without rapier's serde feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionModel {
    /// Rapier's default: one friction constraint per group of four contact
    /// points plus one twist constraint per manifold.
    #[default]
    Simplified,
    /// One Coulomb friction constraint per contact point.
    Coulomb,
}

impl FrictionModel {
    pub(crate) fn to_rapier(self) -> rapier3d::dynamics::FrictionModel {
        match self {
            FrictionModel::Simplified => rapier3d::dynamics::FrictionModel::Simplified,
            FrictionModel::Coulomb => rapier3d::dynamics::FrictionModel::Coulomb,
        }
    }
}

/// Under [`PassRule::Lifted`], a trial ends as [`TrialOutcome::Dropped`]
/// once no finger has touched the object for this long after the lift
/// started, seconds. Nothing in a trial can grasp it again, so simulating
/// the rest would only cost time; and 0.05 s is long enough not to mistake
/// a contact that flickers for a step or two under the shake (a quarter of
/// a 5 Hz cycle) for a drop, while an object in free fall for it has
/// already fallen 12 mm clear of the pads.
pub const DROP_NO_CONTACT_S: f32 = 0.05;

/// Fingers that must touch the object at the end for a
/// [`PassRule::Lifted`] pass: two (an object held by friction needs two
/// opposing contacts), or every finger of a hand with fewer.
pub fn fingers_required(fingers: usize) -> u32 {
    fingers.min(2) as u32
}

/// The [`PassRule::Lifted`] verdict on a trial that reached the end of the
/// hold, the object's lowest point `height_m` above the table and
/// `fingers_touching` of the hand's `fingers` fingers on it. `lifted` is
/// false for a trial without a lift phase, which skips the height check.
pub(crate) fn lifted_verdict(
    lifted: bool,
    min_height_m: f32,
    height_m: f32,
    fingers_touching: u32,
    fingers: usize,
) -> TrialOutcome {
    let high_enough = !lifted || height_m >= min_height_m;
    if high_enough && fingers_touching >= fingers_required(fingers) {
        TrialOutcome::Held
    } else {
        TrialOutcome::Dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifted_needs_height_and_two_fingers() {
        let v = |lifted, h, f, n| lifted_verdict(lifted, 0.05, h, f, n);
        assert_eq!(v(true, 0.06, 2, 2), TrialOutcome::Held);
        assert_eq!(v(true, 0.04, 2, 2), TrialOutcome::Dropped);
        assert_eq!(v(true, 0.06, 1, 2), TrialOutcome::Dropped);
        assert_eq!(v(true, 0.06, 2, 3), TrialOutcome::Held);
        // No lift phase: only the fingers count.
        assert_eq!(v(false, 0.0, 2, 2), TrialOutcome::Held);
        assert_eq!(v(false, 0.0, 1, 3), TrialOutcome::Dropped);
        // A one-finger hand needs its one finger.
        assert_eq!(v(true, 0.06, 1, 1), TrialOutcome::Held);
    }
}
