//! Physical grasp trials: does a hand placed at a grasp pick the object up?
//!
//! For: evaluating [`grasp_proposal::Grasp`]s (GPG hand frame, object frame,
//! metres) by simulation in rapier, as the paper's GraspIt! experiment does
//! with a Barrett hand: the hand starts 20 cm back along the approach,
//! approaches until contact, closes with force-limited motors, lifts 10 cm,
//! shakes and holds ([`trial`]). A trial passes, as real-robot protocols
//! count it, when the object is still lifted (lowest point ≥ 5 cm over the
//! table) and in the fingers at the end; its slip in the hand is reported
//! beside, and the earlier rule (slip under 2 cm throughout) is an option
//! ([`pass_rule`]). Grippers come from URDF ([`urdf`],
//! resolved without ROS by [`package`]): a Robotiq 2F-85-like parallel jaw,
//! a Robotiq 3F-like underactuated 3-finger gripper and a Barrett-like hand
//! ship with the crate ([`BuiltinGripper`]); real URDFs with STL/OBJ meshes
//! load too. Finger coupling (mimic joints, underactuation) is ours
//! ([`coupling`]). Objects come from triangle meshes ([`object`]). Trials
//! and clouds can be recorded as MCAP files for Foxglove ([`record`],
//! [`trial_record`]).
//!
//! Not for: proposing or scoring grasps (the `grasp-proposal` and
//! `grasp-quality` crates), arm motion planning, visual meshes, or soft
//! contact. Deterministic: same inputs and seed ⇒ the same report; it never
//! learns anything and prints nothing.
//!
//! Units: metres, kilograms, seconds, radians, newtons everywhere.
//!
//! The main use, trying grasps on an object with a shipped gripper
//! ([`GraspTrials`]):
//!
//! ```
//! use grasp_proposal::Grasp;
//! use grasp_sim::{BuiltinGripper, GraspTrials, GripperModel, TrialPhase};
//! use nalgebra::{Point3, Vector3};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A 5 × 5 × 10 cm box (500 kg/m³: 125 g) on a table under its lowest point.
//! let mesh = cloud::TriangleMesh::cuboid([0.05, 0.05, 0.10])?;
//! let gripper = GripperModel::builtin(BuiltinGripper::ParallelJaw)?;
//! let trials = GraspTrials::new(gripper, &mesh)?.with_threads(2)?;
//! // From the side (approach +x) at half height, closing across the box (y) with the
//! // fingers 5 cm apart; and the same grasp 15 cm beside the box.
//! let side = |dy: f32| {
//!     Grasp::from_axes(Point3::new(-0.035, dy, 0.0), Vector3::x(), Vector3::y(), 0.05)
//! };
//! let reports = trials.run(&[side(0.0)?, side(0.15)?], 0)?;
//! assert!(reports[0].passed && reports[0].phase_reached == TrialPhase::Done);
//! assert!(!reports[1].passed);
//! // Grasps the antipodal sampler plans for this gripper's own hand.
//! let planned = trials.sample_grasps(3, 0)?;
//! assert_eq!(trials.run(&planned, 0)?.len(), planned.len());
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod batch;
pub mod convert;
pub mod coupling;
pub mod error;
pub mod gripper;
pub mod object;
pub mod package;
pub mod pass_rule;
pub mod planning;
pub mod record;
pub mod scene;
pub mod trial;
pub mod trial_record;
pub mod urdf;

pub use batch::{
    GraspTrials, RecordedTrial, simulate_grasps, simulate_grasps_recorded, trial_seed,
};
pub use coupling::ProximalStop;
pub use error::{Result, SimError};
pub use gripper::{BuiltinGripper, GripperModel, LoadReport};
pub use object::{
    MAX_OBJECT_DIAGONAL_M, MIN_OBJECT_DIAGONAL_M, ObjectCollision, ObjectOptions, SimObject,
    object_diagonal_m,
};
pub use package::PackageMap;
pub use pass_rule::{FrictionModel, PassRule};
pub use planning::GripperPlanning;
pub use record::McapRecorder;
pub use trial::{
    FingerContacts, JointValue, TrialConfig, TrialOutcome, TrialPhase, TrialReport, simulate_grasp,
    simulate_grasp_recorded,
};
pub use trial_record::TrialRecording;
