//! Earth Mover's Distance between two equal-size clouds: the minimum over
//! bijections σ of the mean *unsquared* distance `(1/n) Σ_i |a_i − b_σ(i)|`
//! (TransSC's definition, Fan et al. 2017), in metres.
//!
//! [`AuctionEmd`] solves it approximately with one accuracy knob, `epsilon`
//! (metres), and a guarantee: the returned matching is a true permutation and
//! its mean cost is at most the optimal mean cost + `epsilon`. Each solution
//! also carries [`EmdSolution::gap_bound`], a proven a-posteriori bound on how
//! far above the optimum it is, usually well below `epsilon`.
//! [`exact_emd`] is the exact O(n³) reference for small clouds.
//!
//! Unlike the CUDA "EMD" of MSN, whose auction stops after a fixed number of
//! iterations and can leave points unmatched or matched twice, every solution
//! here is a bijection; and everything runs on the CPU.

mod auction;
mod exact;
mod gradient;
mod targets;

use nalgebra::Point3;

use crate::error::Result;
use crate::validate;

pub use auction::EmdPhase;
pub use exact::{EXACT_EMD_MAX_POINTS, exact_emd};
pub use gradient::{emd_gradient, emd_squared_gradient};

/// An EMD matching and what is known about its optimality.
#[derive(Debug, Clone, PartialEq)]
pub struct EmdSolution {
    /// `a[i]` is matched to `b[assignment[i]]`; always a permutation of `0..n`.
    pub assignment: Vec<u32>,
    /// Mean unsquared Euclidean distance of the matching (m), evaluated in f64.
    pub cost: f64,
    /// Proven upper bound on `cost − optimal cost` (m): the primal–dual gap
    /// `(primal − dual)/n` of the final auction prices `p`, where by weak duality
    /// the optimal total cost is at least `Σ_i min_j (c_ij + p_j) − Σ_j p_j`
    /// (evaluated in f64 with the f32 rounding of the costs allowed for). So
    /// `cost − gap_bound ≤ optimal cost ≤ cost`. It is at most `epsilon`; 0 for
    /// [`exact_emd`].
    pub gap_bound: f64,
    /// The ε (m) the solution was asked for; 0 for [`exact_emd`].
    pub epsilon: f32,
    /// Number of bids the auction made (work done; 0 for [`exact_emd`]).
    pub bids: u64,
    /// Number of ε-scaling phases run (0 for [`exact_emd`] and trivial inputs).
    pub phases: u32,
}

impl EmdSolution {
    /// Upper bound on the relative excess `(cost − optimal) / optimal`, from
    /// [`gap_bound`](Self::gap_bound); +∞ when the lower bound is not positive.
    pub fn relative_gap_bound(&self) -> f64 {
        let lower = self.cost - self.gap_bound;
        if self.gap_bound == 0.0 {
            0.0
        } else if lower > 0.0 {
            self.gap_bound / lower
        } else {
            f64::INFINITY
        }
    }
}

/// ε-scaling forward auction (Bertsekas) for EMD on the CPU, one thread per
/// call (use [`crate::batch::emd_batch`] for many pairs).
///
/// `epsilon` (m) bounds the error of the mean matched distance:
/// `cost ≤ optimal + epsilon`, from ε-complementary slackness (the total is
/// within `n·ε`), and the solver proves it: it only returns once
/// [`EmdSolution::gap_bound`] ≤ epsilon. Work grows slowly as epsilon shrinks
/// (a few more ε-scaling phases per factor 8); memory is O(n), no n² matrix.
///
/// Choosing epsilon: the EMD of two different 2048-point samplings of one
/// unit-sphere surface is about 0.087 m, and good completions of unit-scale
/// objects score a few 10⁻² m. To be *guaranteed* within 1 % pick
/// `epsilon ≤ 0.01 × the smallest EMD you care about`, or check
/// [`EmdSolution::relative_gap_bound`] after the fact. The achieved error is
/// far below epsilon: on the sphere pair above, epsilon 10⁻³ m gave 0.02 %
/// and 10⁻⁴ m 0.0003 % above the exact optimum (the `emd_auction_2048`
/// benchmark prints it). epsilon must be at least 2⁻¹⁸ (3.8·10⁻⁶) of the
/// diagonal of the two clouds' joint bounding box, the finest step f32 costs
/// resolve; finer requests return [`MetricsError::InvalidParameter`](crate::MetricsError).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuctionEmd {
    epsilon: f32,
}

impl AuctionEmd {
    /// Default ε: 10⁻⁴ m. For unit-scale clouds (EMD of a few 10⁻² m) the
    /// guaranteed error is a fraction of a percent and the achieved one far
    /// smaller; usable for clouds whose joint bounding-box diagonal is under
    /// 26 m (see the epsilon floor above).
    pub const DEFAULT_EPSILON_M: f32 = 1e-4;

    /// An auction solving to within `epsilon_m` metres (finite, > 0) of the
    /// optimal mean distance.
    pub fn new(epsilon_m: f32) -> Result<Self> {
        validate::positive_length(epsilon_m, "epsilon")?;
        Ok(AuctionEmd { epsilon: epsilon_m })
    }

    /// The default solver, with ε raised to [`AuctionEmd::finest_epsilon`] where
    /// the clouds are so large (e.g. millimetre files read as metres) that f32
    /// prices cannot resolve the default. The solution's `epsilon` and
    /// `gap_bound` say what was achieved.
    pub fn default_for(a: &[Point3<f32>], b: &[Point3<f32>]) -> Result<Self> {
        Self::new(Self::DEFAULT_EPSILON_M.max(Self::finest_epsilon(a, b)?))
    }

    /// The finest ε that [`AuctionEmd::solve`] accepts for these clouds, metres:
    /// 2⁻¹⁸ of the largest distance between their points, below which f32 costs
    /// and prices can no longer register a price rise of ε.
    pub fn finest_epsilon(a: &[Point3<f32>], b: &[Point3<f32>]) -> Result<f32> {
        validate::equal_pair(a, "a", b, "b")?;
        Ok(targets::max_distance(a, b) as f32 * auction::RESOLUTION)
    }

    /// The accuracy bound, metres.
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// EMD matching of `a` onto `b`: equal sizes, non-empty, finite.
    pub fn solve(&self, a: &[Point3<f32>], b: &[Point3<f32>]) -> Result<EmdSolution> {
        self.solve_with_progress(a, b, &mut |_| {})
    }

    /// [`AuctionEmd::solve`], calling `progress` after each ε phase: the work grows about as
    /// `n²`, so a caller solving a large pair can show how far it got.
    pub fn solve_with_progress(
        &self,
        a: &[Point3<f32>],
        b: &[Point3<f32>],
        progress: &mut dyn FnMut(&EmdPhase),
    ) -> Result<EmdSolution> {
        validate::positive_length(self.epsilon, "epsilon")?;
        validate::equal_pair(a, "a", b, "b")?;
        auction::solve(a, b, self.epsilon, progress)
    }
}

impl Default for AuctionEmd {
    fn default() -> Self {
        AuctionEmd {
            epsilon: Self::DEFAULT_EPSILON_M,
        }
    }
}
