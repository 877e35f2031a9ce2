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
//!
//! The main use, planning ranked grasps on an object's cloud standing on a
//! table ([`GraspPlanner`]):
//!
//! ```
//! use cloud::procedural::{BoxParams, ObjectParams, generate_with};
//! use grasp_proposal::{HandGeometry, SupportPlane};
//! use grasp_quality::{GraspPlanner, Scorer};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // 2000 points on a 6 × 4 × 10 cm box standing on the table z = 0.
//! let size = BoxParams { size_x: 0.06, size_y: 0.04, size_z: 0.10 };
//! let mesh = generate_with(&ObjectParams::Box(size))?;
//! let cloud = cloud::sampling::sample_points_uniformly(&mesh, 2000, 0)?;
//! let mut planner = GraspPlanner::new(HandGeometry::default())
//!     .with_table(SupportPlane::table(0.0, 0.20))
//!     .with_scorer(Scorer::Analytic)
//!     .with_threads(2)?;
//! let planned = planner.plan(&cloud, 0)?;
//! let (grasps, scores) = (&planned.proposals.grasps, &planned.scores);
//! assert!(!grasps.is_empty());
//! // Best first, each score in [0, 1]; every grasp's hand stays above the table.
//! assert!(scores.windows(2).all(|w| w[0] >= w[1]));
//! assert!(scores.iter().all(|s| s.is_some_and(|s| (0.0..=1.0).contains(&s))));
//! assert!(grasps.iter().all(|g| g.pose.translation.vector.z > 0.0));
//! // The candidates GPG dropped, by filter ("collision", "table", ...).
//! let dropped: usize = planned.proposals.rejected.values().sum();
//! assert_eq!(planned.proposals.candidates, grasps.len() + dropped);
//! # Ok(())
//! # }
//! ```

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

pub use cloud_quality::{
    CloudContactConfig, CloudForQuality, evaluate_finger_grasp_on_cloud, evaluate_grasp_on_cloud,
};
pub use contacts::{Contact, ContactConfig, Finger, GraspContacts, find_contacts};
pub use error::{QualityError, Result};
pub use label::{ClassThresholds, FRICTION_STEPS};
pub use object::ObjectForQuality;
pub use planner::{GraspPlanner, PlannedGrasps};
pub use pointnetgpd::{crop_closing_region, resample_to};
pub use quality::{GraspQuality, QualityConfig, evaluate_grasp};
pub use ranking::{RANK_WEIGHTS, RankTerms};
pub use scoring::{
    Scorer, analytic_scores_on_cloud, analytic_scores_on_cloud_per_finger, analytic_scores_on_mesh,
    rank_order,
};
