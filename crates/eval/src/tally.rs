//! How grasp trials add up: per view, per object, per source and gripper.
//!
//! Two rates, because "the planner found nothing" and "the grasp failed" are
//! different failures: the rate over *trials tried* (a view without a grasp
//! adds no trial), and the rate over *views* — a view passes when its
//! top-ranked grasp held, as a robot that executes its best grasp sees it, and
//! a view without any grasp is a failed view. Slip (how far the object moved
//! in the hand, metres) is summarised over the trials that held. Scores and
//! outcomes are kept so the ranking's AUC can be measured.

use grasp_sim::TrialReport;
use serde::Serialize;
use serde_json::{Value, json};

/// Trials of one source's ranked grasps with one gripper, over one view or many.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrialTally {
    /// Views tried (the object fitted the gripper as it rested).
    pub views: usize,
    /// Views not tried because the object, as it rested, could not fit the gripper.
    pub views_unfit: usize,
    /// Why, one entry per unfit view.
    pub unfit_reasons: Vec<String>,
    /// Views on which the planner found no grasp.
    pub views_without_grasp: usize,
    /// Views whose top-ranked grasp held.
    pub views_top_held: usize,
    /// Trials run (grasps found and tried).
    pub trials: usize,
    /// Trials that passed.
    pub passed: usize,
    /// Sum of the final slip over the trials that passed, metres.
    pub held_slip_sum_m: f64,
    /// (ranking score, passed) of every trial, best-ranked first per view.
    #[serde(skip)]
    pub scored: Vec<(f32, bool)>,
}

impl TrialTally {
    /// One view's tally: `scores[i]` ranked `reports[i]`'s grasp, best first.
    pub fn of_view(scores: &[f32], reports: &[TrialReport]) -> TrialTally {
        let passed = reports.iter().filter(|r| r.passed).count();
        TrialTally {
            views: 1,
            views_unfit: 0,
            unfit_reasons: Vec::new(),
            views_without_grasp: usize::from(reports.is_empty()),
            views_top_held: usize::from(reports.first().is_some_and(|r| r.passed)),
            trials: reports.len(),
            passed,
            held_slip_sum_m: reports
                .iter()
                .filter(|r| r.passed)
                .map(|r| r.slip_m as f64)
                .sum(),
            scored: scores
                .iter()
                .zip(reports)
                .map(|(&s, r)| (s, r.passed))
                .collect(),
        }
    }

    /// A view not tried: the object did not fit the gripper, for `reason`.
    pub fn unfit(reason: String) -> TrialTally {
        TrialTally {
            views_unfit: 1,
            unfit_reasons: vec![reason],
            ..TrialTally::default()
        }
    }

    /// Adds `other`'s views and trials to this tally.
    pub fn add(&mut self, other: &TrialTally) {
        self.views += other.views;
        self.views_unfit += other.views_unfit;
        self.unfit_reasons.extend_from_slice(&other.unfit_reasons);
        self.views_without_grasp += other.views_without_grasp;
        self.views_top_held += other.views_top_held;
        self.trials += other.trials;
        self.passed += other.passed;
        self.held_slip_sum_m += other.held_slip_sum_m;
        self.scored.extend_from_slice(&other.scored);
    }

    /// Passed / tried; NaN without trials.
    pub fn rate(&self) -> f64 {
        ratio(self.passed, self.trials)
    }

    /// Views whose top grasp held / views; NaN without views.
    pub fn view_rate(&self) -> f64 {
        ratio(self.views_top_held, self.views)
    }

    /// Mean final slip of the trials that held, millimetres; NaN without any.
    pub fn mean_held_slip_mm(&self) -> f64 {
        if self.passed == 0 {
            f64::NAN
        } else {
            1e3 * self.held_slip_sum_m / self.passed as f64
        }
    }

    /// The JSON of `eval.json`'s and `demo.json`'s success cells: both rates with their
    /// 95 % Wilson intervals, the view counts and the mean slip (null where undefined).
    pub fn to_json(&self) -> Value {
        let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        let (lo, hi) = wilson_interval(self.passed, self.trials);
        let (vlo, vhi) = wilson_interval(self.views_top_held, self.views);
        json!({
            "trials": self.trials,
            "passed": self.passed,
            "success_rate": num(self.rate()),
            "ci95": [lo, hi],
            "grasps_found": self.trials,
            "views": self.views,
            "views_unfit": self.views_unfit,
            "unfit_reasons": self.unfit_reasons,
            "views_without_grasp": self.views_without_grasp,
            "views_top_held": self.views_top_held,
            "view_success_rate": num(self.view_rate()),
            "view_ci95": [vlo, vhi],
            "mean_held_slip_mm": num(self.mean_held_slip_mm()),
        })
    }

    /// AUC of the ranking score against the outcome ([`auc`]).
    pub fn auc(&self) -> Option<f64> {
        auc(&self.scored)
    }
}

/// Wilson score interval for `passed` of `trials` at 95 % (z = 1.96).
pub fn wilson_interval(passed: usize, trials: usize) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z) = (trials as f64, passed as f64 / trials as f64, 1.959_964);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * ((p * (1.0 - p) / n) + z * z / (4.0 * n * n)).sqrt() / denom;
    // The interval always holds p̂; at 0/n and n/n rounding alone would put p̂ a hair outside.
    ((centre - half).clamp(0.0, p), (centre + half).clamp(p, 1.0))
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// Area under the ROC curve of `score` predicting `passed`: the chance that a
/// passing trial outscores a failing one, ties counted half (Mann–Whitney U
/// over n₊·n₋). `None` unless both outcomes occur.
pub fn auc(scored: &[(f32, bool)]) -> Option<f64> {
    let mut sorted: Vec<(f32, bool)> = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let positives = sorted.iter().filter(|s| s.1).count();
    let negatives = sorted.len() - positives;
    if positives == 0 || negatives == 0 {
        return None;
    }
    // Walk groups of equal scores: each positive beats the negatives below
    // its group and ties half of the negatives in it.
    let (mut below, mut wins, mut i) = (0usize, 0.0f64, 0usize);
    while i < sorted.len() {
        let j = i + sorted[i..]
            .iter()
            .take_while(|s| s.0.total_cmp(&sorted[i].0).is_eq())
            .count();
        let pos = sorted[i..j].iter().filter(|s| s.1).count();
        let neg = (j - i) - pos;
        wins += pos as f64 * (below as f64 + 0.5 * neg as f64);
        below += neg;
        i = j;
    }
    Some(wins / (positives as f64 * negatives as f64))
}

/// One view tried by two sources on the same true object: `(passed, trials)` of each.
pub type PairedView = [(usize, usize); 2];

/// Each view of `second` with the same view (by key) of `first`, in `second`'s order (the
/// bootstrap's draws follow it); a view only one source was tried on is left out.
pub fn pair_views<K: Ord>(
    first: impl IntoIterator<Item = (K, (usize, usize))>,
    second: impl IntoIterator<Item = (K, (usize, usize))>,
) -> Vec<PairedView> {
    let first: std::collections::BTreeMap<K, (usize, usize)> = first.into_iter().collect();
    second
        .into_iter()
        .filter_map(|(key, b)| first.get(&key).map(|&a| [a, b]))
        .collect()
}

/// The second source's pooled success rate (Σ passed / Σ trials) minus the first's over
/// `views`; `None` when either has no trial.
pub fn rate_difference<'a>(views: impl IntoIterator<Item = &'a PairedView>) -> Option<f64> {
    let mut sums = [0usize; 4];
    for [(pa, na), (pb, nb)] in views {
        sums[0] += pa;
        sums[1] += na;
        sums[2] += pb;
        sums[3] += nb;
    }
    (sums[1] > 0 && sums[3] > 0)
        .then(|| sums[2] as f64 / sums[3] as f64 - sums[0] as f64 / sums[1] as f64)
}

/// How much the second source's pooled success rate beats the first's over the same views
/// (Σ passed / Σ trials, second minus first), with a 95 % percentile bootstrap interval:
/// the views resampled with replacement `resamples` times (ChaCha8 of `seed`), so trials of
/// one view, which share its object pose, move together. Separate Wilson intervals ignore
/// that pairing and overlap even where the same views clearly favour one source. `None`
/// when either source has no trial or `resamples` is 0.
pub fn paired_rate_difference(
    views: &[PairedView],
    resamples: usize,
    seed: u64,
) -> Option<(f64, (f64, f64))> {
    use rand::{Rng, SeedableRng};
    let point = rate_difference(views)?;
    if resamples == 0 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..resamples)
        .filter_map(|_| {
            rate_difference((0..views.len()).map(|_| &views[rng.random_range(0..views.len())]))
        })
        .collect();
    draws.sort_by(f64::total_cmp);
    let at = |q: f64| draws[((draws.len() - 1) as f64 * q).round() as usize];
    Some((point, (at(0.025), at(0.975))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the cases with a known answer, and against the normal approximation: with one
    /// trial per source and view, the difference is the mean of per-view differences, whose
    /// 95 % interval is ±1.96·sd/√n; the interval's width shrinks as 1/√n.
    #[test]
    fn paired_difference_matches_known_cases_and_the_normal_approximation() {
        let same: Vec<PairedView> = (0..30).map(|i| [(i % 4, 10), (i % 4, 10)]).collect();
        assert_eq!(
            paired_rate_difference(&same, 500, 1),
            Some((0.0, (0.0, 0.0)))
        );
        let better: Vec<PairedView> = (0..30).map(|_| [(0, 10), (10, 10)]).collect();
        assert_eq!(
            paired_rate_difference(&better, 500, 1),
            Some((1.0, (1.0, 1.0)))
        );
        assert_eq!(paired_rate_difference(&[[(0, 0), (3, 10)]], 500, 1), None);
        assert_eq!(paired_rate_difference(&better, 0, 1), None);

        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let views: Vec<PairedView> = (0..400)
            .map(|_| {
                [
                    (rng.random_bool(0.4) as usize, 1),
                    (rng.random_bool(0.55) as usize, 1),
                ]
            })
            .collect();
        let d: Vec<f64> = views.iter().map(|[a, b]| b.0 as f64 - a.0 as f64).collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let (point, (lo, hi)) = paired_rate_difference(&views, 4000, 3).unwrap();
        assert!((point - mean).abs() < 1e-12);
        let half = 1.959_964 * sd / n.sqrt();
        assert!(
            ((hi - lo) / (2.0 * half) - 1.0).abs() < 0.1,
            "{lo} {hi} ±{half}"
        );
        assert!(lo < point && point < hi);
        // A quarter of the views: twice the width, give or take the bootstrap's scatter.
        let (_, (lo4, hi4)) = paired_rate_difference(&views[..100], 4000, 3).unwrap();
        let ratio = (hi4 - lo4) / (hi - lo);
        assert!((1.7..2.3).contains(&ratio), "{ratio}");
        // Same seed, same bytes.
        assert_eq!(
            paired_rate_difference(&views, 500, 5),
            paired_rate_difference(&views, 500, 5)
        );
    }

    #[test]
    fn wilson_interval_matches_published_values() {
        // Newcombe (1998), table I: 81/263 → 0.2553–0.3662; 15/148 → 0.0624–0.1605.
        let (lo, hi) = wilson_interval(81, 263);
        assert!(
            (lo - 0.2553).abs() < 5e-4 && (hi - 0.3662).abs() < 5e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_interval(15, 148);
        assert!(
            (lo - 0.0624).abs() < 5e-4 && (hi - 0.1605).abs() < 5e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_interval(0, 10);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.2775).abs() < 5e-4, "{hi}");
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
        for n in 1..=200 {
            assert_eq!(wilson_interval(n, n).1, 1.0, "{n}/{n}");
            assert_eq!(wilson_interval(0, n).0, 0.0, "0/{n}");
            for k in 0..=n {
                let (lo, hi) = wilson_interval(k, n);
                let p = k as f64 / n as f64;
                assert!(lo <= p && p <= hi, "{k}/{n}: {lo} {p} {hi}");
            }
        }
    }

    /// The definition, pair by pair.
    fn auc_brute_force(scored: &[(f32, bool)]) -> Option<f64> {
        let (mut wins, mut pairs) = (0.0, 0usize);
        for p in scored.iter().filter(|s| s.1) {
            for n in scored.iter().filter(|s| !s.1) {
                pairs += 1;
                wins += if p.0 > n.0 {
                    1.0
                } else if p.0 == n.0 {
                    0.5
                } else {
                    0.0
                };
            }
        }
        (pairs > 0).then(|| wins / pairs as f64)
    }

    #[test]
    fn auc_equals_the_pairwise_definition() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for n in [2usize, 5, 17, 200] {
            let scored: Vec<(f32, bool)> = (0..n)
                .map(|_| {
                    // Few distinct values, so ties are common.
                    let s = (rng.random_range(0..6) as f32) / 5.0;
                    (s, rng.random_bool(0.2 + 0.6 * s as f64))
                })
                .collect();
            let (a, b) = (auc(&scored), auc_brute_force(&scored));
            match (a, b) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-12, "{a} {b} {scored:?}"),
                (a, b) => assert_eq!(a, b),
            }
        }
        assert_eq!(auc(&[(0.1, false), (0.9, true)]), Some(1.0));
        assert_eq!(auc(&[(0.1, true), (0.9, false)]), Some(0.0));
        assert_eq!(auc(&[(0.5, true), (0.5, false)]), Some(0.5));
        assert_eq!(auc(&[(0.5, true), (0.7, true)]), None);
    }

    #[test]
    fn views_without_grasps_fail_the_view_rate_not_the_trial_rate() {
        let mut all = TrialTally::default();
        all.add(&TrialTally::of_view(&[], &[]));
        assert_eq!((all.views, all.views_without_grasp, all.trials), (1, 1, 0));
        assert!(all.rate().is_nan());
        assert_eq!(all.view_rate(), 0.0);
    }
}
