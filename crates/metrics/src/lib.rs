//! Shape-completion metrics for transsc-rs: Chamfer distances, F-score and the
//! Earth Mover's Distance by an ε-scaling auction, with their gradients for use as
//! training losses.
//!
//! Not for: point-cloud I/O or geometry (the `cloud` crate), network layers (the
//! `nn` crate). Depends only on `cloud` for its types.
