//! The Ferrari–Canny ε metric (their L1 variant, dex-net's `ferrari_canny_L1`).
//!
//! With each contact pushing with unit total normal force shared among its
//! cone edges, the wrenches the grasp can resist form the convex hull `W` of
//! the union of all contacts' wrench generators ([`crate::wrench`]). ε is the
//! radius of the largest ball about the origin inside `W`: the smallest
//! distance from the origin to a facet hyperplane of `W`, and 0 when the
//! origin is not strictly inside (no force closure). dex-net computes the same
//! number as the minimum over qhull's facets of the min-norm point of each
//! facet; inside the hull the nearest facet point is the foot of the
//! perpendicular, so the two agree.
//!
//! [`WrenchSpace::ForceOnly`] is dex-net's `ferrari_canny_L1_force_only`
//! (what PointNetGPD's `robust_ferrari_canny` config uses): the same ε in the
//! 3-D space of forces alone, ignoring torques. Units: ε is a fraction of the
//! unit normal force (torques scaled by the torque scale); ε is accurate to
//! about 1e-6 relative to the largest wrench coordinate (the hull joggle, see
//! the `hull` module).

use crate::contacts::Contact;
use crate::error::{QualityError, Result};
use crate::hull::hull_facets;
use crate::wrench::{ContactModel, contact_wrenches};

/// Which space ε is measured in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum WrenchSpace {
    /// Forces and scaled torques (6-D): the textbook ε.
    Full,
    /// Forces only (3-D), as PointNetGPD's dataset generation.
    ForceOnly,
}

/// ε of a 6-D wrench set: the distance from the origin to the nearest facet
/// of the hull, or 0 when the origin is not strictly inside or the wrenches
/// do not span 6 dimensions.
pub fn epsilon_of_wrenches(wrenches: &[[f64; 6]]) -> Result<f64> {
    epsilon::<6>(wrenches)
}

/// ε of a 3-D force set (see [`WrenchSpace::ForceOnly`]).
pub fn epsilon_of_forces(forces: &[[f64; 3]]) -> Result<f64> {
    epsilon::<3>(forces)
}

fn epsilon<const D: usize>(points: &[[f64; D]]) -> Result<f64> {
    let facets = hull_facets::<D>(points).map_err(|message| QualityError::Hull {
        points: points.len(),
        dim: D,
        message,
    })?;
    let Some(facets) = facets else {
        return Ok(0.0);
    };
    let min = facets
        .iter()
        .map(|f| f.offset)
        .fold(f64::INFINITY, f64::min);
    Ok(if min.is_finite() && min > 0.0 {
        min
    } else {
        0.0
    })
}

/// Ferrari–Canny ε of a set of contacts at friction `mu`.
///
/// `reference` orients the linearised cones (the grasp's approach axis, see
/// [`crate::wrench`]); `torque_scale` is in 1/metres and is ignored for
/// [`WrenchSpace::ForceOnly`].
#[allow(clippy::too_many_arguments)]
pub fn ferrari_canny_epsilon(
    contacts: &[Contact],
    center_of_mass: &nalgebra::Point3<f64>,
    reference: &nalgebra::Vector3<f64>,
    mu: f64,
    edges: usize,
    model: ContactModel,
    torque_scale: f64,
    space: WrenchSpace,
) -> Result<f64> {
    let wrenches = contact_wrenches(
        contacts,
        center_of_mass,
        reference,
        mu,
        edges,
        model,
        torque_scale,
    )?;
    match space {
        WrenchSpace::Full => epsilon_of_wrenches(&wrenches),
        WrenchSpace::ForceOnly => {
            // Pure torsions have no force part; dex-net drops nothing, but a
            // zero force only adds the origin, which never changes ε.
            let forces: Vec<[f64; 3]> = wrenches
                .iter()
                .filter(|w| w[..3].iter().any(|v| *v != 0.0))
                .map(|w| [w[0], w[1], w[2]])
                .collect();
            epsilon_of_forces(&forces)
        }
    }
}
