//! Grasp candidates for a parallel-jaw hand.
//!
//! This room owns the [`Grasp`] type every other grasp crate speaks, the hand
//! geometry it is checked against ([`HandGeometry`], PointNetGPD's
//! `params.json` fields), and the proposers: GPG (ten Pas & Platt) on point
//! clouds and an antipodal sampler on meshes. Each proposer reports how many
//! candidates each filter removed, so "no grasp" is always explained.
//!
//! Not for: scoring grasps (the `grasp-quality` crate), simulating them
//! (`grasp-sim`), or point-cloud I/O and normals (the `cloud` crate, which this
//! one builds on).
//!
//! Units: metres and radians everywhere. Frames are right-handed; a grasp's
//! pose maps the hand frame into the frame of the cloud or mesh it was
//! proposed on.

pub mod error;
pub mod grasp;
pub mod hand;

pub use error::{GraspError, Result};
pub use grasp::Grasp;
pub use hand::HandGeometry;
