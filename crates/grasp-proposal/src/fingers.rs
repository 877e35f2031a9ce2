//! Where a hand's fingers press along its z axis: what [`HandGeometry`]'s two boxes leave out.
//!
//! [`HandGeometry`] models every hand as two opposed finger boxes spanning the hand's whole
//! height (|z| ≤ hand_height/2). That is true of a parallel jaw, whose pads are as tall as
//! its palm; it is not true of a 3-finger gripper, whose lone finger presses at z = 0 on one
//! side and whose pair presses at z = ±3 cm on the other. A scorer that reads one contact
//! per side from all the points between the boxes credits the pair with points that lie
//! between its two fingers, where nothing touches them. [`FingerSpans`] says, per side, the
//! z intervals each finger covers, so contacts can be read where the fingers are.
//!
//! Sides are the hand frame's (see [`crate::Grasp`]): `left` is the side at −y, whose
//! fingers close towards +y, `right` the side at +y. Metres.

use crate::error::{GraspError, Result};
use crate::hand::HandGeometry;

/// The z interval `[low, high]` (hand frame, metres) each finger of each side covers.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FingerSpans {
    /// Fingers of the −y side (closing towards +y), one interval each.
    pub left: Vec<[f32; 2]>,
    /// Fingers of the +y side (closing towards −y), one interval each.
    pub right: Vec<[f32; 2]>,
}

impl FingerSpans {
    /// One finger per side spanning the hand's whole height, as [`HandGeometry`]'s boxes
    /// do: a parallel jaw.
    pub fn whole(hand: &HandGeometry) -> FingerSpans {
        let h = 0.5 * hand.hand_height;
        FingerSpans {
            left: vec![[-h, h]],
            right: vec![[-h, h]],
        }
    }

    /// Checks that each side has at least one finger and every interval is finite with
    /// `low < high`; otherwise [`GraspError::InvalidConfig`] names the side.
    pub fn validate(&self) -> Result<()> {
        for (field, spans) in [("left", &self.left), ("right", &self.right)] {
            let invalid = |found: String| GraspError::InvalidConfig {
                config: "finger spans",
                field,
                expected: "at least one finger, each a finite z interval [low, high] with \
                           low < high (metres)",
                found,
            };
            if spans.is_empty() {
                return Err(invalid("no finger".into()));
            }
            if let Some([lo, hi]) = spans
                .iter()
                .find(|[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo < hi))
            {
                return Err(invalid(format!("[{lo}, {hi}]")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_spans_cover_the_hand_height_and_bad_spans_are_named() {
        let hand = HandGeometry::default();
        let whole = FingerSpans::whole(&hand);
        let h = 0.5 * hand.hand_height;
        assert_eq!(whole.left, vec![[-h, h]]);
        assert_eq!(whole.right, whole.left);
        assert!(whole.validate().is_ok());
        let none = FingerSpans {
            left: vec![],
            ..whole.clone()
        };
        let e = none.validate().unwrap_err().to_string();
        assert!(e.contains("left") && e.contains("no finger"), "{e}");
        let inverted = FingerSpans {
            right: vec![[0.01, -0.01]],
            ..whole
        };
        let e = inverted.validate().unwrap_err().to_string();
        assert!(e.contains("right") && e.contains("[0.01, -0.01]"), "{e}");
    }
}
