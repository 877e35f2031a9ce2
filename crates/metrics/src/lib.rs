//! Shape-completion metrics for transsc-rs: Chamfer distances, F-score and the
//! Earth Mover's Distance by an ε-scaling auction, with their gradients for use as
//! training losses.
//!
//! Not for: point-cloud I/O or geometry (the `cloud` crate), network layers (the
//! `nn` crate). Depends only on `cloud` for its types.
//!
//! Units: metres. Inputs are `&[Point3<f32>]`; results are f64. Every entry
//! point validates its clouds (non-empty, finite, equal sizes where EMD needs
//! them) and returns [`MetricsError`] instead of a NaN. Everything runs on the
//! CPU, one thread per call; hot loops use AVX-512 or AVX2 when the CPU has
//! them, chosen at run time, with identical results on every path. Modules:
//! - [`chamfer`]: CD-L2 (TransSC/MSN: sum of mean squared distances) and CD-L1
//!   (PCN/PoinTr: average of mean distances), gradients.
//! - [`fscore`](mod@fscore): F-score at a distance threshold.
//! - [`emd`]: auction EMD with an accuracy guarantee, exact reference, gradients.
//! - [`batch`]: the same over many pairs with rayon, deterministic.
//!
//! ```
//! use metrics::{AuctionEmd, chamfer_distance, fscore};
//! use nalgebra::{Point3, Vector3};
//!
//! // A row of points 1 cm apart, and the same row shifted by 2 mm.
//! let gt: Vec<Point3<f32>> = (0..64).map(|i| Point3::new(0.01 * i as f32, 0.0, 0.0)).collect();
//! let pred: Vec<Point3<f32>> = gt.iter().map(|p| p + Vector3::new(0.0, 0.002, 0.0)).collect();
//! let cd = chamfer_distance(&pred, &gt)?;
//! assert!((cd.l1() - 0.002).abs() < 1e-6);
//! assert!((cd.l2() - 2.0 * 0.002 * 0.002).abs() < 1e-9);
//! assert_eq!(fscore(&pred, &gt, 0.005)?.fscore, 1.0);
//! let emd = AuctionEmd::default().solve(&pred, &gt)?;
//! assert!(emd.cost - emd.gap_bound <= 0.002 + 1e-6 && emd.cost >= 0.002 - 1e-6);
//! # Ok::<(), metrics::MetricsError>(())
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod batch;
pub mod chamfer;
pub mod emd;
pub mod error;
pub mod fscore;
mod validate;

pub use chamfer::{ChamferDistance, chamfer_distance};
pub use emd::{AuctionEmd, EmdPhase, EmdSolution, exact_emd};
pub use error::{MetricsError, Result};
pub use fscore::{FScore, fscore};
