//! One continuous number to rank grasps by, from the analytic quality and
//! where the object sits in the hand.
//!
//! Force closure alone is a step function of PointNetGPD's friction steps:
//! on a soup can 152 of 309 grasps tied at the top, so "the top ten" was a
//! lottery. What a simulated (or real) lift punishes is torque about the
//! contacts and contacts near the fingertips, so the score adds terms for
//! both. Each term lies in [0, 1], higher better:
//!
//! - `friction` = 1 − μ/μ_max, μ the lowest friction step in force closure,
//!   μ_max the widest step tested; 0 without closure;
//! - `epsilon` = Ferrari–Canny ε clamped to [0, 1]; 0 without closure;
//! - `axis` = 1 − min(d/L, 1), d the distance of the object's centre (of
//!   mass, or the cloud's centroid) from the grasp axis (the line through
//!   the two contacts, else the closing line through the middle of the
//!   closing region), L = half the finger length: gravity's lever arm;
//! - `depth` = how far the contacts sit from the fingertips, as a fraction
//!   of the finger length (mean over the contacts; 0 without any);
//! - `contacts` = fingers touching / 2.
//!
//! score = 0.15·friction + 0.10·epsilon + 0.40·axis + 0.25·depth + 0.10·contacts.
//!
//! The weights put the geometric terms first because issue 17 reported them
//! predicting the simulator's verdicts better on the sugar box (AUC 0.93 for
//! the centre's depth between the fingers against 0.60 for closure alone);
//! closure and ε still break the remaining ties. The weights are chosen, not
//! fitted. `eval-grasp` reports the AUC of this score against trial outcomes
//! per gripper, so a change of weights is measured: on the partial and true
//! clouds of 2 settled views per object, filled down to the table, with each
//! finger's contact read within its own span (2026-12-25), it read 0.95 / 0.83
//! (parallel / 3-finger) on the 13 `ycb` scans, 0.63 / 0.76 on 27 of the 28
//! `ycb-extra` ones and 0.56 / 0.91 on the procedural objects.

use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{Point3, Vector3};

use crate::contacts::GraspContacts;
use crate::quality::GraspQuality;

/// Weights of [`RankTerms`] in [`RankTerms::score`], in the order
/// friction, epsilon, axis, depth, contacts (they sum to 1).
pub const RANK_WEIGHTS: [f64; 5] = [0.15, 0.10, 0.40, 0.25, 0.10];

/// The terms of the ranking score (module doc), each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RankTerms {
    /// 1 − μ/μ_max; 0 without closure.
    pub friction: f64,
    /// Ferrari–Canny ε clamped to [0, 1]; 0 without closure.
    pub epsilon: f64,
    /// 1 − min(d/L, 1), d the object centre's distance from the grasp axis, L half
    /// the finger length.
    pub axis: f64,
    /// Mean distance of the contacts from the fingertips, as a fraction of the finger length.
    pub depth: f64,
    /// Fingers touching / 2.
    pub contacts: f64,
}

impl RankTerms {
    /// The terms of `quality` for `grasp` with `hand` on an object whose
    /// centre is `centre` (metres, the grasp's parent frame); `mu_max` is the
    /// widest friction step tested.
    pub fn new(
        quality: &GraspQuality,
        grasp: &Grasp,
        hand: &HandGeometry,
        centre: &Point3<f64>,
        mu_max: f64,
    ) -> RankTerms {
        let (friction, epsilon) = match quality.force_closure_mu {
            Some(mu) if mu_max > 0.0 => (
                (1.0 - mu as f64 / mu_max).clamp(0.0, 1.0),
                quality.ferrari_canny.clamp(0.0, 1.0),
            ),
            _ => (0.0, 0.0),
        };
        let depth_m = hand.hand_depth as f64;
        let approach = grasp.approach().cast::<f64>();
        let closing = grasp.closing().cast::<f64>();
        let bottom = grasp.bottom().cast::<f64>();
        // The grasp axis and the contacts' distances from the fingertips.
        let (through, depth) = match &quality.contacts {
            GraspContacts::TwoContacts([a, b]) => (
                nalgebra::center(&a.point, &b.point),
                0.5 * (tip_fraction(&a.point, &bottom, &approach, depth_m)
                    + tip_fraction(&b.point, &bottom, &approach, depth_m)),
            ),
            GraspContacts::OneContact(a) => (
                bottom + approach * (0.5 * depth_m),
                0.5 * tip_fraction(&a.point, &bottom, &approach, depth_m),
            ),
            GraspContacts::NoContact => (bottom + approach * (0.5 * depth_m), 0.0),
        };
        let axis =
            1.0 - (distance_from_line(centre, &through, &closing) / (0.5 * depth_m)).min(1.0);
        RankTerms {
            friction,
            epsilon,
            axis,
            depth,
            contacts: quality.contacts.count() as f64 / 2.0,
        }
    }

    /// The weighted sum ([`RANK_WEIGHTS`]), in [0, 1].
    pub fn score(&self) -> f32 {
        let terms = [
            self.friction,
            self.epsilon,
            self.axis,
            self.depth,
            self.contacts,
        ];
        terms
            .iter()
            .zip(RANK_WEIGHTS)
            .map(|(t, w)| t * w)
            .sum::<f64>()
            .clamp(0.0, 1.0) as f32
    }
}

/// How far `p` sits from the fingertips towards the palm, as a fraction of
/// the finger length `depth_m` (1 at the palm face, 0 at the tips or beyond).
fn tip_fraction(
    p: &Point3<f64>,
    bottom: &Point3<f64>,
    approach: &Vector3<f64>,
    depth_m: f64,
) -> f64 {
    let along = (p - bottom).dot(approach);
    ((depth_m - along) / depth_m).clamp(0.0, 1.0)
}

/// Distance of `p` from the line through `q` along the unit `dir`.
fn distance_from_line(p: &Point3<f64>, q: &Point3<f64>, dir: &Vector3<f64>) -> f64 {
    let d = p - q;
    (d - dir * d.dot(dir)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contacts::{Contact, Finger};

    fn contact(finger: Finger, p: [f64; 3], n: [f64; 3]) -> Contact {
        Contact {
            finger,
            point: Point3::from(p),
            normal: Vector3::from(n),
            travel: 0.0,
        }
    }

    /// A top-down grasp of a 5 cm wide object: palm at z = 0.2, approach −z,
    /// closing along y; contacts at `z_contact`, the centre at `centre`.
    fn terms(z_contact: f64, centre: [f64; 3], mu: Option<f32>, eps: f64) -> RankTerms {
        let hand = HandGeometry::default();
        let grasp = Grasp::from_axes(
            nalgebra::Point3::new(0.0, 0.0, 0.2),
            -Vector3::z(),
            Vector3::y(),
            0.06,
        )
        .unwrap();
        let quality = GraspQuality {
            contacts: GraspContacts::TwoContacts([
                contact(Finger::Left, [0.0, -0.025, z_contact], [0.0, -1.0, 0.0]),
                contact(Finger::Right, [0.0, 0.025, z_contact], [0.0, 1.0, 0.0]),
            ]),
            collides: Some(false),
            force_closure_mu: mu,
            ferrari_canny: eps,
            label_score: mu.map(|m| m as f64),
            class: 1,
        };
        RankTerms::new(&quality, &grasp, &hand, &Point3::from(centre), 1.0)
    }

    #[test]
    fn terms_follow_the_geometry() {
        // Contacts 10 cm below the palm: 2.5 cm of the 12.5 cm finger left to the tips.
        let t = terms(0.1, [0.0, 0.0, 0.1], Some(0.4), 0.3);
        // f32 poses: lengths agree to about 1e-7.
        assert!((t.depth - 0.2).abs() < 1e-6, "{t:?}");
        assert!((t.axis - 1.0).abs() < 1e-6, "centre on the axis: {t:?}");
        assert!((t.friction - 0.6).abs() < 1e-6 && (t.epsilon - 0.3).abs() < 1e-12);
        assert_eq!(t.contacts, 1.0);
        let want = 0.15 * 0.6 + 0.1 * 0.3 + 0.4 + 0.25 * 0.2 + 0.1;
        assert!((t.score() as f64 - want).abs() < 1e-6);
        // The centre 3.125 cm off the axis (half of L = 6.25 cm) along the approach.
        let off = terms(0.1, [0.0, 0.0, 0.06875], Some(0.4), 0.3);
        assert!((off.axis - 0.5).abs() < 1e-5, "{off:?}");
        // A centre offset along the axis itself costs nothing.
        let along = terms(0.1, [0.0, 0.02, 0.1], Some(0.4), 0.3);
        assert!((along.axis - 1.0).abs() < 1e-6);
        // Deeper contacts and less friction needed rank higher; no closure zeroes both terms.
        assert!(terms(0.15, [0.0, 0.0, 0.15], Some(0.4), 0.3).score() > t.score());
        assert!(terms(0.1, [0.0, 0.0, 0.1], Some(0.2), 0.3).score() > t.score());
        let open = terms(0.1, [0.0, 0.0, 0.1], None, 0.3);
        assert_eq!((open.friction, open.epsilon), (0.0, 0.0));
        assert!((RANK_WEIGHTS.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
