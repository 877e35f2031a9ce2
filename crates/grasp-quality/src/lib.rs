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

pub mod pointnetgpd;
