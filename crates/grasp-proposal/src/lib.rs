//! Grasp candidates for a parallel-jaw hand.
//!
//! This room owns the [`Grasp`] type every other grasp crate speaks, the hand
//! geometry it is checked against ([`HandGeometry`], PointNetGPD's
//! `params.json` fields), and the proposers: GPG (ten Pas & Platt) on point
//! clouds ([`propose_gpg`]) and an antipodal sampler on meshes
//! ([`propose_antipodal`]). Each proposer reports how many candidates each
//! filter removed ([`GraspProposals::rejected`], keys from [`Filter::name`]),
//! so "no grasp" is always explained.
//!
//! Not for: scoring grasps (the `grasp-quality` crate), simulating them
//! (`grasp-sim`), or point-cloud I/O and normals (the `cloud` crate, which this
//! one builds on).
//!
//! Units: metres and radians everywhere. Frames are right-handed; a grasp's
//! pose maps the hand frame into the frame of the cloud or mesh it was
//! proposed on.

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod antipodal;
pub mod collision;
pub mod error;
pub mod frames;
pub mod gpg;
pub mod grasp;
pub mod hand;
pub mod json;
pub mod proposals;
pub mod support;

pub use antipodal::{AntipodalConfig, propose_antipodal};
pub use collision::HandBoxes;
pub use error::{GraspError, Result};
pub use frames::NormalOrientation;
pub use gpg::{GpgConfig, propose_gpg};
pub use grasp::Grasp;
pub use hand::HandGeometry;
pub use proposals::{Filter, GraspOrigin, GraspProposals};
pub use support::SupportPlane;
