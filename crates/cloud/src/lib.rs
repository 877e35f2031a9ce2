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
//!
//! ```
//! use cloud::TriangleMesh;
//! use cloud::fps::farthest_point_down_sample;
//! use cloud::kdtree::KdTree;
//! use cloud::sampling::sample_points_uniformly;
//!
//! // A 10 × 20 × 30 cm box, 2048 points on its surface, 256 of them spread out by
//! // farthest point sampling.
//! let mesh = TriangleMesh::cuboid([0.1, 0.2, 0.3])?;
//! assert!((mesh.surface_area() - 2.0 * (0.02 + 0.03 + 0.06)).abs() < 1e-6);
//! let cloud = sample_points_uniformly(&mesh, 2048, 7)?;
//! let keep = farthest_point_down_sample(cloud.points(), 256)?;
//! assert_eq!(keep.len(), 256);
//! // Nearest neighbours, squared distances in m²: a point of the tree finds itself.
//! let tree = KdTree::build(cloud.points());
//! let q = cloud.points()[keep[1]];
//! assert_eq!(tree.nearest(&q).map(|(_, d2)| d2), Some(0.0));
//! # Ok::<(), cloud::CloudError>(())
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

/// Asserts that `result` is an `Err` matching `pattern`, and says what it was otherwise
/// (unit tests).
#[cfg(test)]
macro_rules! assert_err {
    ($result:expr, $pattern:pat $(,)?) => {
        match $result {
            Err($pattern) => {}
            Err(other) => panic!("expected {}, got {other:?}", stringify!($pattern)),
            Ok(_) => panic!("expected {}, got Ok", stringify!($pattern)),
        }
    };
}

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
pub use mesh::{FaceDiagonal, TriangleMesh};
pub use nalgebra;
pub use point_cloud::{Color, PointCloud};
pub use validate::{MAX_EXTENT_M, MIN_EXTENT_M, check_metric_extent};
