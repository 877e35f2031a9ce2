//! Point clouds and triangle meshes for transsc-rs: the bottom of the workspace.
//!
//! This crate owns the data types every other crate passes around
//! ([`PointCloud`], [`TriangleMesh`]), reading and writing them in the formats other
//! tools produce ([`io`]), and the geometry that shape completion needs before any
//! learning happens: surface sampling, exact farthest point sampling, outlier
//! removal, voxel downsampling, normals, normalisation, nearest-neighbour search,
//! cutting one object out of a camera's view (plane RANSAC, Euclidean clusters),
//! and procedural YCB-like objects so the project has data on a machine without
//! downloads.
//!
//! It is not for metrics (the `metrics` crate), datasets of frames and poses (the
//! `dataset` crate), networks, grasps or physics. It depends on no other crate of
//! the workspace.
//!
//! Units: metres for lengths, radians for angles, everywhere. Points are `f32`.
//! Operation names follow Open3D where one exists (`voxel_down_sample`,
//! `remove_radius_outlier`, `estimate_normals`, `farthest_point_down_sample`); where
//! semantics differ, the function's documentation says so.

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod camera;
pub mod error;
pub mod filters;
pub mod fps;
pub mod io;
pub mod kdtree;
pub mod mesh;
pub mod normalize;
pub mod normals;
pub mod parry_interop;
pub mod partial_view;
pub mod point_cloud;
pub mod procedural;
pub mod raster;
pub mod reconstruction;
pub mod sampling;
pub mod segmentation;
pub mod validate;

pub use error::{CloudError, Location, Result};
pub use mesh::TriangleMesh;
pub use nalgebra;
pub use point_cloud::{Color, PointCloud};
pub use validate::{MAX_EXTENT_M, MIN_EXTENT_M, check_metric_extent};
