//! The paper's experiments and their reports, as a library.
//!
//! For: running what the paper measures on our networks and grippers, and writing what a
//! reader looks at: completion scores against the partial input and the Oracle, the
//! ablations, the GraspIt!-style grasp errors, grasp success with and without completion,
//! and the demo that strings them together, with markdown tables, PNG figures and MCAP
//! recordings. `cargo xtask` calls these functions and prints what they return.
//!
//! Not for: the science they measure. Networks and their training are `completion`'s,
//! distances `metrics`', grasp proposal, scoring and trials the grasp crates'; this crate
//! joins them, which only a crate above all of them can. It prints nothing to stdout.
//!
//! ```
//! use eval::tally::{TrialTally, wilson_interval};
//!
//! // Eight of ten trials held: the rate and its 95 % Wilson interval, as every report
//! // prints them.
//! let mut tally = TrialTally::default();
//! tally.trials = 10;
//! tally.passed = 8;
//! let (lo, hi) = wilson_interval(tally.passed, tally.trials);
//! assert_eq!(tally.rate(), 0.8);
//! assert!(lo < 0.8 && 0.8 < hi && (lo - 0.490).abs() < 1e-3);
//! ```
//!
//! Units: metres and radians, except where a report's column says otherwise (EMD ×10²,
//! degrees, millimetres).

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod ablation;
pub mod completion_eval;
pub mod demo;
pub mod demo_pool;
pub mod demo_report;
pub mod error;
pub mod grasp_eval;
pub mod grasp_experiments;
pub mod grasp_report;
pub mod graspit_eval;
pub mod plot;
pub mod plot_grasps;
pub mod plot_runs;
pub mod progress;
pub mod shipped;
pub mod table;
pub mod tally;

pub use error::{Context, EvalError, Result};
pub use progress::{Progress, Silent};
