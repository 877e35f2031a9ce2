//! Grasp quality for parallel-jaw grasps.
//!
//! This room owns how good a [`grasp_proposal::Grasp`] is: contacts found by
//! ray casting the closing fingers against a mesh, friction cones, force
//! closure at PointNetGPD's friction steps, the Ferrari–Canny ε metric, the
//! PointNetGPD label built from them, and the PointNetGPD classifier that
//! learns those labels from the points between the fingers.
//!
//! Not for: proposing grasps (`grasp-proposal`), simulating them
//! (`grasp-sim`), or network layers (the `nn` crate, which the classifier
//! uses).
//!
//! Units: metres, radians, newtons; wrenches use a torque scale (metres)
//! stated where it is chosen.
//!
//! Map: [`object`] prepares a mesh once (BVH, centre of mass, radius);
//! [`contacts`] closes the fingers by ray casting; [`wrench`] builds friction
//! cones and wrenches; [`closure`] tests force closure (antipodal and by
//! wrench hull); [`ferrari_canny`] computes ε; [`label`] forms PointNetGPD's
//! score and classes; [`quality`] ties them into [`evaluate_grasp`];
//! [`ranking`] turns a quality into the continuous score grasps are ranked by;
//! [`scoring`] scores a list of grasps by a [`Scorer`] (that score, or the
//! classifier) and orders them; [`planner`] is the one call that proposes
//! grasps on a cloud with GPG and ranks them ([`GraspPlanner`]);
//! [`dataset`] writes labelled grasp datasets; [`pointnetgpd`] crops the
//! points between the fingers (`crop_closing_region`) and is the classifier
//! that learns the labels from them.

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod closure;
pub mod cloud_quality;
pub mod contacts;
pub mod dataset;
pub mod error;
pub mod ferrari_canny;
mod hull;
pub mod label;
pub mod object;
pub mod planner;
pub mod pointnetgpd;
pub mod quality;
pub mod ranking;
mod resume;
mod sampler;
pub mod scoring;
pub mod wrench;

pub use cloud_quality::{CloudContactConfig, CloudForQuality, evaluate_grasp_on_cloud};
pub use contacts::{Contact, ContactConfig, Finger, GraspContacts, find_contacts};
pub use error::{QualityError, Result};
pub use label::{ClassThresholds, FRICTION_STEPS};
pub use object::ObjectForQuality;
pub use planner::{GraspPlanner, PlannedGrasps};
pub use pointnetgpd::{crop_closing_region, resample_to};
pub use quality::{GraspQuality, QualityConfig, evaluate_grasp};
pub use ranking::{RANK_WEIGHTS, RankTerms};
pub use scoring::{Scorer, analytic_scores_on_cloud, analytic_scores_on_mesh, rank_order};
