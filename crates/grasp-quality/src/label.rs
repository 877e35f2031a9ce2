//! PointNetGPD's grasp labels, exactly as its code computes them.
//!
//! `dex-net/apps/generate-dataset-canny.py` tests force closure (dex-net's
//! antipodal test) at the friction coefficients [`FRICTION_STEPS`]
//! (`arange(2.0, 0.75, -0.4)` then `arange(0.5, 0.36, -0.05)`, rounded) from
//! high to low and keeps the last μ that still holds (see
//! [`crate::closure::lowest_force_closure_mu`]), with the Ferrari–Canny ε at
//! that μ. Grasps never in closure are not written there at all; here they
//! get no score and class 0. `PointNetGPD/model/dataset.py` then forms
//!
//! `score = μ + 0.01 · ε`
//!
//! (lower is better: μ is the friction the grasp needs; note the ε term makes
//! a larger ε *raise* the score, as the original does) and classifies it with
//! two thresholds, testing `score ≥ thresh_bad` first:
//! - two classes (`main_1v.py`: `thresh_good = thresh_bad = 0.6`):
//!   `score ≥ 0.6` → 0 (bad), else 1 (good);
//! - three classes (`main_1v_mc.py`: `thresh_good = 0.5`, `thresh_bad = 1.2`):
//!   `score ≥ 1.2` → 0 (bad), `score ≤ 0.5` → 2 (good), else 1. Its comment
//!   puts μ = 0.5 in the good class, but with ε > 0 the score exceeds 0.5, so
//!   the code (followed here) puts such grasps in the middle class.

/// PointNetGPD's friction coefficients, tested from first to last.
pub const FRICTION_STEPS: [f64; 7] = [2.0, 1.6, 1.2, 0.8, 0.5, 0.45, 0.4];

/// The weight of ε in the score.
pub const EPSILON_WEIGHT: f64 = 0.01;

/// `μ + 0.01 · ε`.
pub fn pointnetgpd_score(force_closure_mu: f64, ferrari_canny: f64) -> f64 {
    force_closure_mu + EPSILON_WEIGHT * ferrari_canny
}

/// PointNetGPD's class thresholds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ClassThresholds {
    /// `score ≥ threshold` → 0 (bad), else 1 (good). PointNetGPD: 0.6.
    TwoClass {
        /// Score at or above which a grasp is bad.
        threshold: f64,
    },
    /// `score ≥ bad` → 0, `score ≤ good` → 2, else 1. PointNetGPD: 0.5, 1.2.
    ThreeClass {
        /// Score at or below which a grasp is class 2 (good).
        good: f64,
        /// Score at or above which a grasp is class 0 (bad).
        bad: f64,
    },
}

impl ClassThresholds {
    /// `main_1v.py`'s two classes.
    pub const POINTNETGPD_TWO_CLASS: ClassThresholds = ClassThresholds::TwoClass { threshold: 0.6 };
    /// `main_1v_mc.py`'s three classes.
    pub const POINTNETGPD_THREE_CLASS: ClassThresholds = ClassThresholds::ThreeClass {
        good: 0.5,
        bad: 1.2,
    };

    /// Number of classes (2 or 3).
    pub fn class_count(&self) -> usize {
        match self {
            ClassThresholds::TwoClass { .. } => 2,
            ClassThresholds::ThreeClass { .. } => 3,
        }
    }

    /// The class of a score; a grasp with no score (never in closure) is 0.
    pub fn classify(&self, score: Option<f64>) -> u8 {
        let Some(score) = score else { return 0 };
        match *self {
            ClassThresholds::TwoClass { threshold } => u8::from(score < threshold),
            ClassThresholds::ThreeClass { good, bad } => {
                if score >= bad {
                    0
                } else if score <= good {
                    2
                } else {
                    1
                }
            }
        }
    }
}

impl Default for ClassThresholds {
    fn default() -> Self {
        Self::POINTNETGPD_TWO_CLASS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_follow_the_original_comparisons() {
        let two = ClassThresholds::POINTNETGPD_TWO_CLASS;
        assert_eq!(two.classify(Some(0.6)), 0);
        assert_eq!(two.classify(Some(0.5 + 0.01 * 0.3)), 1);
        assert_eq!(two.classify(None), 0);
        let three = ClassThresholds::POINTNETGPD_THREE_CLASS;
        assert_eq!(three.classify(Some(pointnetgpd_score(0.4, 0.2))), 2);
        assert_eq!(three.classify(Some(pointnetgpd_score(0.5, 0.0))), 2);
        assert_eq!(three.classify(Some(pointnetgpd_score(0.5, 0.1))), 1);
        assert_eq!(three.classify(Some(pointnetgpd_score(0.8, 0.1))), 1);
        assert_eq!(three.classify(Some(pointnetgpd_score(1.2, 0.0))), 0);
        assert_eq!(three.classify(Some(2.0)), 0);
    }

    #[test]
    fn steps_match_numpy_arange() {
        let mut steps: Vec<f64> = (0..4).map(|i| 2.0 - 0.4 * i as f64).collect();
        steps.extend((0..3).map(|i| 0.5 - 0.05 * i as f64));
        for (a, b) in steps.iter().zip(FRICTION_STEPS) {
            assert!((a - b).abs() < 1e-9);
        }
    }
}
