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
pub use object::{ObjectCollision, ObjectOptions, SimObject};
pub use package::PackageMap;
pub use pass_rule::{FrictionModel, PassRule};
pub use record::McapRecorder;
pub use trial::{
    FingerContacts, JointValue, TrialConfig, TrialOutcome, TrialPhase, TrialReport, simulate_grasp,
    simulate_grasp_recorded,
};
pub use trial_record::TrialRecording;
