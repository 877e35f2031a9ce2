//! Linearised friction cones and the contact wrenches they generate.
//!
//! Coulomb friction at a contact with inward unit normal `n` and friction
//! coefficient μ allows forces in the cone `|f_t| ≤ μ f_n`. As dex-net's
//! `Contact3D.friction_cone` (which PointNetGPD's labels come from), the cone
//! is replaced by `m` edges `n + μ (cos θ_j t₁ + sin θ_j t₂)`, θ_j = 2πj/m:
//! the polygon is inscribed in the cone (unit normal component, edges on the
//! cone surface). The tangent `t₁` is the grasp's approach axis projected on
//! the tangent plane (any perpendicular when they are parallel), so the
//! linearisation turns with the grasp and wrenches are covariant under rigid
//! motions of object and grasp together; `t₂ = n × t₁`.
//!
//! A wrench is `[f; s · (p − c) × f]` with `c` the centre of mass and `s` the
//! torque scale ([`TorqueScale`], 1/metres) that makes torques comparable with
//! forces. For soft fingers ([`ContactModel::SoftFinger`]) each contact adds
//! the two pure torsions `[0; ±s · γ n]` with `γ = (2/3) μ r`, the largest
//! frictional torque per unit normal force of a uniform-pressure disc of
//! radius `r` (Howe & Cutkosky); dex-net adds the same two columns with
//! `γ = π r² μ`. Torsion and the tangential cone are taken as independent
//! generators (their elliptic coupling is ignored, as in dex-net). Forces are
//! per unit normal force (newtons per newton), torques are in metres before
//! scaling.

use nalgebra::Vector3;

use crate::contacts::Contact;
use crate::error::{QualityError, Result, check_positive};

/// How torques are made commensurate with forces.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TorqueScale {
    /// `s = 1 / ρ`, ρ the largest distance from the centre of mass to a mesh
    /// vertex (metres): a unit force at the object's rim gives at most a unit
    /// scaled torque. Invariant under rigid motions, unlike dex-net's
    /// `1 / median(bounding-box maximum corner)`.
    InverseObjectRadius,
    /// A fixed `s` in 1/metres (dex-net's config sets 1.0 or 0.01).
    PerMetre(f64),
}

/// The contact model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ContactModel {
    /// Point contact with friction: forces in the cone, no torsion. Two such
    /// contacts can never resist a torque about the line through them, so
    /// their 6-D ε is always 0.
    PointWithFriction,
    /// Soft finger with a contact patch of `patch_radius` metres (PointNetGPD's
    /// Robotiq `finger_radius` is 0.01 m).
    SoftFinger {
        /// Radius of the contact patch, metres.
        patch_radius: f64,
    },
}

/// A unit tangent at `normal`: `reference` projected on the tangent plane, or
/// any perpendicular when `reference` is (nearly) parallel to `normal`.
pub fn tangent_basis(
    normal: &Vector3<f64>,
    reference: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let t1 = (reference - normal * normal.dot(reference))
        .try_normalize(1e-6)
        .unwrap_or_else(|| {
            let axis = if normal.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            (axis - normal * normal.dot(&axis)).normalize()
        });
    let t2 = normal.cross(&t1);
    (t1, t2)
}

/// The `edges` generators of the linearised friction cone at a contact with
/// inward unit normal `inward`.
///
/// Errors: `mu` not finite and > 0, fewer than 3 edges.
pub fn friction_cone_edges(
    inward: &Vector3<f64>,
    reference: &Vector3<f64>,
    mu: f64,
    edges: usize,
) -> Result<Vec<Vector3<f64>>> {
    check_positive("friction coefficient", mu)?;
    check_edges(edges)?;
    let (t1, t2) = tangent_basis(inward, reference);
    Ok((0..edges)
        .map(|j| {
            let theta = std::f64::consts::TAU * j as f64 / edges as f64;
            inward + (t1 * theta.cos() + t2 * theta.sin()) * mu
        })
        .collect())
}

pub(crate) fn check_edges(edges: usize) -> Result<()> {
    if edges < 3 {
        return Err(QualityError::InvalidParameter {
            field: "friction_cone_edges",
            expected: "at least 3 edges",
            found: edges.to_string(),
        });
    }
    Ok(())
}

/// All wrench generators of `contacts`, each `[force; scaled torque]`: per
/// contact the `edges` cone edges, then (soft fingers) the two torsions.
/// `torque_scale` is `s` in 1/metres.
pub fn contact_wrenches(
    contacts: &[Contact],
    center_of_mass: &nalgebra::Point3<f64>,
    reference: &Vector3<f64>,
    mu: f64,
    edges: usize,
    model: ContactModel,
    torque_scale: f64,
) -> Result<Vec<[f64; 6]>> {
    check_positive("torque scale", torque_scale)?;
    let mut out = Vec::with_capacity(contacts.len() * (edges + 2));
    for c in contacts {
        let inward = c.inward_normal();
        let arm = c.point - center_of_mass;
        for f in friction_cone_edges(&inward, reference, mu, edges)? {
            let t = arm.cross(&f) * torque_scale;
            out.push([f.x, f.y, f.z, t.x, t.y, t.z]);
        }
        if let ContactModel::SoftFinger { patch_radius } = model {
            check_positive("patch_radius", patch_radius)?;
            let torsion = inward * (2.0 / 3.0 * mu * patch_radius * torque_scale);
            out.push([0.0, 0.0, 0.0, torsion.x, torsion.y, torsion.z]);
            out.push([0.0, 0.0, 0.0, -torsion.x, -torsion.y, -torsion.z]);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_edges_make_the_friction_angle_with_the_normal() {
        let n = Vector3::new(0.0, 0.6, 0.8);
        let edges = friction_cone_edges(&n, &Vector3::x(), 0.5, 8).unwrap();
        assert_eq!(edges.len(), 8);
        for e in &edges {
            let angle = (e.dot(&n) / e.norm()).acos();
            assert!((angle - 0.5f64.atan()).abs() < 1e-12);
            assert!((e.dot(&n) - 1.0).abs() < 1e-12);
        }
        let sum: Vector3<f64> = edges.iter().sum();
        assert!(
            (sum / 8.0 - n).norm() < 1e-12,
            "edges are symmetric about n"
        );
        assert!(matches!(
            friction_cone_edges(&n, &Vector3::x(), 0.0, 8),
            Err(QualityError::InvalidParameter {
                field: "friction coefficient",
                ..
            })
        ));
        assert!(matches!(
            friction_cone_edges(&n, &Vector3::x(), 0.5, 2),
            Err(QualityError::InvalidParameter {
                field: "friction_cone_edges",
                ..
            })
        ));
    }
}
