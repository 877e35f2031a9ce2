//! One call from a grasp to its analytic quality and PointNetGPD label.

use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::Point3;

use crate::closure::{antipodal_force_closure, lowest_force_closure_mu};
use crate::contacts::{ContactConfig, GraspContacts, find_contacts, hand_collides};
use crate::error::{QualityError, Result, check_positive};
use crate::ferrari_canny::{WrenchSpace, ferrari_canny_epsilon};
use crate::label::{ClassThresholds, FRICTION_STEPS, pointnetgpd_score};
use crate::object::ObjectForQuality;
use crate::wrench::{ContactModel, TorqueScale, check_edges};

/// Everything [`evaluate_grasp`] needs besides the object, grasp and hand.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualityConfig {
    /// How the closing fingers are ray cast against the mesh.
    pub contacts: ContactConfig,
    /// Friction coefficients to test, first to last (PointNetGPD's, descending).
    pub friction_steps: Vec<f64>,
    /// Edges of each linearised friction cone (dex-net: 8).
    pub friction_cone_edges: usize,
    /// Point contacts or soft fingers.
    pub contact_model: ContactModel,
    /// Factor (1/metres) that makes torques comparable with forces.
    pub torque_scale: TorqueScale,
    /// Full 6-D wrenches or forces only, for ε.
    pub wrench_space: WrenchSpace,
    /// Score thresholds that make the classes.
    pub classes: ClassThresholds,
    /// Test the open hand against the mesh first; a colliding grasp gets no
    /// score and class 0 (PointNetGPD's training grasps are collision-free).
    pub reject_colliding: bool,
}

impl Default for QualityConfig {
    /// The 6-D ε with soft fingers of PointNetGPD's 0.01 m finger radius,
    /// torques scaled by 1/object radius, PointNetGPD's friction steps and its
    /// two classes, colliding grasps rejected.
    fn default() -> Self {
        QualityConfig {
            contacts: ContactConfig::default(),
            friction_steps: FRICTION_STEPS.to_vec(),
            friction_cone_edges: 8,
            contact_model: ContactModel::SoftFinger { patch_radius: 0.01 },
            torque_scale: TorqueScale::InverseObjectRadius,
            wrench_space: WrenchSpace::Full,
            classes: ClassThresholds::POINTNETGPD_TWO_CLASS,
            reject_colliding: true,
        }
    }
}

impl QualityConfig {
    /// As PointNetGPD's dataset generation (non-robust part): ε in force space
    /// only, point contacts.
    pub fn pointnetgpd() -> Self {
        QualityConfig {
            contact_model: ContactModel::PointWithFriction,
            wrench_space: WrenchSpace::ForceOnly,
            ..Self::default()
        }
    }

    /// Checks the contact settings, the cone edges (at least 3), that there is at
    /// least one friction step and that every μ, the patch radius and the torque
    /// scale are positive.
    pub fn validate(&self) -> Result<()> {
        self.contacts.validate()?;
        check_edges(self.friction_cone_edges)?;
        if self.friction_steps.is_empty() {
            return Err(QualityError::InvalidParameter {
                field: "friction_steps",
                expected: "at least one friction coefficient",
                found: "[]".into(),
            });
        }
        for &mu in &self.friction_steps {
            check_positive("friction_steps", mu)?;
        }
        if let ContactModel::SoftFinger { patch_radius } = self.contact_model {
            check_positive("patch_radius", patch_radius)?;
        }
        if let TorqueScale::PerMetre(s) = self.torque_scale {
            check_positive("torque_scale", s)?;
        }
        Ok(())
    }
}

/// The analytic quality of one grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspQuality {
    /// Where the fingers touched.
    pub contacts: GraspContacts,
    /// Whether the open hand overlaps the mesh (None when not checked).
    pub collides: Option<bool>,
    /// Lowest friction step at which the grasp is in (antipodal) force
    /// closure; None when never, or with fewer than two contacts.
    pub force_closure_mu: Option<f32>,
    /// Ferrari–Canny ε at `force_closure_mu`; 0 without closure.
    pub ferrari_canny: f64,
    /// `μ + 0.01 ε` (lower is better); None without closure.
    pub label_score: Option<f64>,
    /// Class under the configured thresholds (0 = bad).
    pub class: u8,
}

impl GraspQuality {
    fn without_closure(contacts: GraspContacts, collides: Option<bool>) -> Self {
        GraspQuality {
            contacts,
            collides,
            force_closure_mu: None,
            ferrari_canny: 0.0,
            label_score: None,
            class: 0,
        }
    }
}

/// Closes `grasp` on `object`, finds its PointNetGPD friction level, ε and class.
///
/// Errors: a grasp width ≤ 0 or non-finite pose, an invalid hand or config
/// (μ ≤ 0, fewer than 3 cone edges, ...).
pub fn evaluate_grasp(
    object: &ObjectForQuality,
    grasp: &Grasp,
    hand: &HandGeometry,
    config: &QualityConfig,
) -> Result<GraspQuality> {
    config.validate()?;
    let contacts = find_contacts(object, grasp, hand, &config.contacts)?;
    let collides = config
        .reject_colliding
        .then(|| hand_collides(object, grasp, hand));
    let torque_scale = match config.torque_scale {
        TorqueScale::InverseObjectRadius => 1.0 / object.max_radius().max(1e-9),
        TorqueScale::PerMetre(s) => s,
    };
    quality_from_contacts(
        contacts,
        collides,
        &object.center_of_mass(),
        torque_scale,
        grasp,
        config,
    )
}

/// The friction level, ε, label and class of contacts already found (on a mesh by
/// [`find_contacts`], or on a cloud by [`crate::cloud_quality`]); `torque_scale` in 1/m
/// turns torques into the units of forces. `config` must be valid.
pub fn quality_from_contacts(
    contacts: GraspContacts,
    collides: Option<bool>,
    center_of_mass: &Point3<f64>,
    torque_scale: f64,
    grasp: &Grasp,
    config: &QualityConfig,
) -> Result<GraspQuality> {
    let Some(pair) = contacts.pair().filter(|_| collides != Some(true)) else {
        return Ok(GraspQuality::without_closure(contacts, collides));
    };
    let Some(mu) = lowest_force_closure_mu(&config.friction_steps, |mu| {
        antipodal_force_closure(pair, mu)
    })?
    else {
        return Ok(GraspQuality::without_closure(contacts, collides));
    };
    let reference = grasp.approach().cast::<f64>();
    let epsilon = ferrari_canny_epsilon(
        pair,
        center_of_mass,
        &reference,
        mu,
        config.friction_cone_edges,
        config.contact_model,
        torque_scale,
        config.wrench_space,
    )?;
    let score = pointnetgpd_score(mu, epsilon);
    Ok(GraspQuality {
        contacts,
        collides,
        force_closure_mu: Some(mu as f32),
        ferrari_canny: epsilon,
        label_score: Some(score),
        class: config.classes.classify(Some(score)),
    })
}
