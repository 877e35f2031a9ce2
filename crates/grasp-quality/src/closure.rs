//! Force closure of two-finger grasps.
//!
//! Two tests, which agree where they should:
//! - [`antipodal_force_closure`], dex-net's `PointGraspMetrics3D.force_closure`
//!   (the test behind PointNetGPD's labels): the segment between the contacts
//!   must lie inside both (exact, circular) friction cones, i.e. the angle
//!   `α_i` between contact i's inward normal and the direction to the other
//!   contact satisfies `α_i ≤ atan μ` for both. Unlike dex-net (which takes
//!   `|n · d|`), a normal facing away from the other contact fails. For two
//!   soft-finger contacts this is exactly force closure (Nguyen 1988).
//! - [`force_closure_by_wrench_hull`]: the origin is strictly inside the convex
//!   hull of the linearised contact wrenches (ε > tolerance). With soft
//!   fingers it matches the antipodal test when `tan α < μ cos(π/m)` (the line
//!   is inside the inscribed polygon cone) or `tan α > μ` (outside the exact
//!   cone); between the two the linearisation decides.

use crate::contacts::Contact;
use crate::error::{Result, check_positive};

/// The angles (radians) between each contact's inward normal and the segment
/// to the other contact; None when the contacts coincide.
pub fn antipodal_angles(contacts: &[Contact; 2]) -> Option<[f64; 2]> {
    let d = contacts[1].point - contacts[0].point;
    let len = d.norm();
    if len.is_nan() || len <= 1e-12 {
        return None;
    }
    let d = d / len;
    let a0 = contacts[0].inward_normal().dot(&d).clamp(-1.0, 1.0).acos();
    let a1 = contacts[1]
        .inward_normal()
        .dot(&(-d))
        .clamp(-1.0, 1.0)
        .acos();
    Some([a0, a1])
}

/// Whether the segment between the contacts lies in both friction cones of
/// coefficient `mu` (`tan α_i ≤ μ`).
///
/// Errors: `mu` not finite and > 0.
pub fn antipodal_force_closure(contacts: &[Contact; 2], mu: f64) -> Result<bool> {
    check_positive("friction coefficient", mu)?;
    Ok(antipodal_angles(contacts).is_some_and(|a| a.iter().all(|&a| a <= mu.atan())))
}

/// PointNetGPD's friction level: walking `steps` in the given (descending)
/// order, the last μ at which the grasp is still in closure before it first
/// fails after having held, or the last step if it holds throughout; None if
/// it never holds. For a monotone test this is the lowest μ in `steps` with
/// closure. As in `generate-dataset-canny.py`, a grasp that fails at the
/// first steps and holds later is still scored.
pub fn lowest_force_closure_mu(
    steps: &[f64],
    mut in_closure: impl FnMut(f64) -> Result<bool>,
) -> Result<Option<f64>> {
    let mut previous: Option<f64> = None;
    for &mu in steps {
        if in_closure(mu)? {
            previous = Some(mu);
        } else if previous.is_some() {
            return Ok(previous);
        }
    }
    Ok(previous)
}

/// Whether the origin lies strictly inside the hull of `wrenches` (6-D), with
/// `tolerance` on the Ferrari–Canny ε (see [`crate::ferrari_canny`]).
pub fn force_closure_by_wrench_hull(wrenches: &[[f64; 6]], tolerance: f64) -> Result<bool> {
    Ok(crate::ferrari_canny::epsilon_of_wrenches(wrenches)? > tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_level_follows_the_dataset_script_loop() {
        let steps = [2.0, 1.6, 1.2, 0.8, 0.5];
        let run = |pattern: [bool; 5]| {
            lowest_force_closure_mu(&steps, |mu| {
                Ok(pattern[steps.iter().position(|&s| s == mu).unwrap()])
            })
            .unwrap()
        };
        assert_eq!(run([true, true, true, false, false]), Some(1.2));
        assert_eq!(run([true; 5]), Some(0.5));
        assert_eq!(run([false; 5]), None);
        // Holds late, then fails: the script records the last success.
        assert_eq!(run([false, true, true, false, true]), Some(1.2));
        assert_eq!(run([false, false, false, false, true]), Some(0.5));
    }

    #[test]
    fn coincident_contacts_are_never_in_closure() {
        let c = Contact {
            finger: crate::contacts::Finger::Left,
            point: nalgebra::Point3::new(0.0, 0.0, 0.0),
            normal: nalgebra::Vector3::x(),
            travel: 0.0,
        };
        let mut d = c;
        d.normal = -d.normal;
        assert!(antipodal_angles(&[c, d]).is_none());
        assert!(!antipodal_force_closure(&[c, d], 2.0).unwrap());
    }
}
