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
//! Grasps leave as JSON ([`json`]) or as ROS 2 messages in an MCAP file ([`ros2`]: a
//! `geometry_msgs/msg/PoseArray` and a `transsc_msgs/msg/GraspArray` with widths and scores,
//! beside the cloud as PointCloud2), one pose convention for both.
//!
//! Not for: scoring grasps (the `grasp-quality` crate), simulating them
//! (`grasp-sim`), or point-cloud I/O and normals (the `cloud` crate, which this
//! one builds on).
//!
//! Units: metres and radians everywhere. Frames are right-handed; a grasp's
//! pose maps the hand frame into the frame of the cloud or mesh it was
//! proposed on.
//!
//! The main use, proposing grasps with GPG on an object's cloud standing on a
//! table, each filter's rejections counted ([`propose_gpg`]):
//!
//! ```
//! use cloud::procedural::{BoxParams, ObjectParams, generate_with};
//! use grasp_proposal::{Filter, GpgConfig, HandGeometry, SupportPlane, propose_gpg};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // 2000 points on a 6 × 4 × 10 cm box standing on the table z = 0.
//! let size = BoxParams { size_x: 0.06, size_y: 0.04, size_z: 0.10 };
//! let mesh = generate_with(&ObjectParams::Box(size))?;
//! let cloud = cloud::sampling::sample_points_uniformly(&mesh, 2000, 0)?;
//! let config = GpgConfig {
//!     // The hand keeps 2 mm above the table, also 20 cm back along its approach.
//!     support: Some(SupportPlane::table(0.0, 0.20)),
//!     seed: 0,
//!     ..GpgConfig::default()
//! };
//! let hand = HandGeometry::default(); // Robotiq 2F-85, 8.5 cm opening
//! let proposals = propose_gpg(&cloud, &hand, &config)?;
//! assert!(!proposals.grasps.is_empty());
//! // Every grasp fits the hand; none reaches below the table top.
//! for g in &proposals.grasps {
//!     assert!(g.width <= hand.max_width);
//!     assert!(config.support.unwrap().hand_clears(g, &hand));
//! }
//! // What each filter removed explains every candidate that is not a grasp.
//! let removed: usize = proposals.rejected.values().sum();
//! assert_eq!(proposals.candidates, proposals.grasps.len() + removed);
//! assert!(proposals.rejected_by(Filter::Collision) > 0);
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod antipodal;
pub mod collision;
pub mod error;
pub mod fingers;
pub mod frames;
pub mod gpg;
pub mod grasp;
pub mod hand;
pub mod json;
pub mod proposals;
pub mod ros2;
pub mod support;

pub use antipodal::{AntipodalConfig, propose_antipodal};
pub use collision::HandBoxes;
pub use error::{GraspError, Result};
pub use fingers::FingerSpans;
pub use frames::NormalOrientation;
pub use gpg::{GpgConfig, propose_gpg};
pub use grasp::Grasp;
pub use hand::HandGeometry;
pub use proposals::{Filter, GraspOrigin, GraspProposals};
pub use support::SupportPlane;
