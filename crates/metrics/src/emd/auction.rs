//! Bertsekas' forward auction (Gauss–Seidel) with ε-scaling, for the
//! assignment between two equal-size clouds with cost `c_ij = |a_i − b_j|`.
//!
//! Persons are the points of `a`, objects the points of `b`. An unassigned
//! person `i` finds the object `j*` minimising `c_ij + p_j` (value `w1`) and the
//! second-best value `w2`, raises `p_j*` by `w2 − w1 + ε` and takes `j*`,
//! evicting its previous owner. Every assigned pair then satisfies
//! ε-complementary slackness, `c_iσ(i) + p_σ(i) ≤ min_j (c_ij + p_j) + ε`, so a
//! complete assignment costs at most `n·ε` above the optimum.
//!
//! ε-scaling: the first phase runs at a coarse ε (a fraction of the clouds'
//! bounding-box diagonal); each later phase divides ε by [`SCALING`] until it
//! reaches the requested one. Prices are carried across phases and only the
//! persons that violate ε-CS at the new ε are unassigned, so late phases re-bid
//! for a fraction of the points. After every phase the gap between the
//! assignment's cost and the dual lower bound of the prices is estimated; once
//! it is at most the requested ε the solver stops (often phases early), after
//! proving it in f64 (see [`super::EmdSolution::gap_bound`]).
//!
//! Candidate lists make most bids cheap. A full scan (see [`targets::scan`])
//! leaves, per SIMD lane, the best object and the lane's second-best value;
//! the lane winners become the person's candidates and the lowest second-best
//! value its threshold `t_i`, a lower bound on every other object's value.
//! Prices only rise, so that stays true: while the best candidate is below
//! `t_i` it is the true best, and `min(second candidate, t_i)` a lower bound
//! on the true second best. Bidding with that bound raises the price by less
//! than `w2 − w1 + ε` but by at least ε, which is all ε-CS and termination need.
//!
//! Persons are queued, and objects laid out, in a spatial order that depends
//! only on the coordinates, so permuting either cloud permutes the assignment
//! and changes nothing else (up to swaps among identical points).

use std::collections::VecDeque;

use nalgebra::Point3;

use super::EmdSolution;
use super::targets::{self, LANES, Targets};
use crate::chamfer::squared_distance_f64;
use crate::error::{MetricsError, Result};

/// ε is divided by this between phases.
const SCALING: f32 = 8.0;
/// The first phase runs at `max_cost / START_DIVISOR`.
const START_DIVISOR: f32 = 16.0;
/// The finest ε a caller may ask for is `max_cost × 2⁻¹⁸`: f32 values `c + p`
/// (up to a few `max_cost`) then round by under a sixteenth of ε, and price
/// rises of ε still register.
pub(crate) const RESOLUTION: f32 = 1.0 / (1u32 << 18) as f32;
/// A phase finer than the requested ε (run only if rounding left the proven
/// gap above ε) may go down to `max_cost × 2⁻²⁰`.
const RESCUE_RESOLUTION: f32 = 1.0 / (1u32 << 20) as f32;

const UNASSIGNED: u32 = u32::MAX;

/// Solves the assignment of `a` to `b` (validated: equal, non-zero sizes,
/// finite) to within `epsilon` metres of the optimal mean cost.
/// `progress` is called after each ε phase.
pub(crate) fn solve(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    epsilon: f32,
    progress: &mut dyn FnMut(&EmdPhase),
) -> Result<EmdSolution> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { solve_avx512(a, b, epsilon, progress) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { solve_avx2(a, b, epsilon, progress) };
        }
    }
    solve_generic(a, b, epsilon, progress)
}

/// What the auction has done after one of its ε phases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmdPhase {
    /// 1-based phase number.
    pub phase: u32,
    /// Phases to reach the requested ε by scaling alone (the run may stop sooner, or take
    /// one more when rounding needs it).
    pub planned_phases: u32,
    /// The ε of the phase just run, metres.
    pub epsilon_m: f32,
    /// Bids so far.
    pub bids: u64,
}

/// Phases from `start` down to `epsilon`, dividing by [`SCALING`].
fn planned_phases(start: f32, epsilon: f32) -> u32 {
    let mut eps = start;
    let mut phases = 1;
    while eps > epsilon {
        eps = (eps / SCALING).max(epsilon);
        phases += 1;
    }
    phases
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn solve_avx512(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    epsilon: f32,
    progress: &mut dyn FnMut(&EmdPhase),
) -> Result<EmdSolution> {
    solve_generic(a, b, epsilon, progress)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_avx2(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    epsilon: f32,
    progress: &mut dyn FnMut(&EmdPhase),
) -> Result<EmdSolution> {
    solve_generic(a, b, epsilon, progress)
}

#[inline(always)]
fn solve_generic(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    epsilon: f32,
    progress: &mut dyn FnMut(&EmdPhase),
) -> Result<EmdSolution> {
    let n = a.len();
    if n == 1 {
        return Ok(finish(a, b, vec![0], 0.0, epsilon, 0, 0));
    }
    let max_cost = targets::max_distance(a, b) as f32;
    if max_cost == 0.0 {
        // All points coincide: every bijection is optimal and costs 0.
        return Ok(finish(a, b, (0..n as u32).collect(), 0.0, epsilon, 0, 0));
    }
    let floor = max_cost * RESOLUTION;
    if epsilon < floor {
        return Err(too_fine(epsilon, floor));
    }

    let objects = Targets::new(b);
    let mut state = Auction::new(a, &objects, epsilon);
    let mut eps = (max_cost / START_DIVISOR).max(epsilon);
    let planned = planned_phases(eps, epsilon);
    let mut phases = 0u32;
    loop {
        phases += 1;
        state.run_phase(eps)?;
        progress(&EmdPhase {
            phase: phases,
            planned_phases: planned,
            epsilon_m: eps,
            bids: state.bids,
        });
        let slack = state.slack_estimate();
        let estimate = slack.iter().map(|&s| f64::from(s)).sum::<f64>() / n as f64;
        if estimate <= f64::from(epsilon) {
            let gap_bound = state.proven_gap();
            if gap_bound <= f64::from(epsilon) {
                let assignment = state
                    .person_object
                    .iter()
                    .map(|&j| objects.original(j as usize))
                    .collect();
                return Ok(finish(
                    a, b, assignment, gap_bound, epsilon, state.bids, phases,
                ));
            }
        }
        // At the requested ε the gap is ≤ ε up to f32 rounding; if rounding
        // pushed it over, one finer phase restores the guarantee.
        eps = if eps > epsilon {
            (eps / SCALING).max(epsilon)
        } else {
            eps / SCALING
        };
        if eps < max_cost * RESCUE_RESOLUTION {
            return Err(too_fine(epsilon, floor));
        }
        state.unassign_violators(&slack, eps);
    }
}

fn too_fine(epsilon: f32, floor: f32) -> MetricsError {
    MetricsError::invalid(
        "epsilon",
        format!(
            "{epsilon} m is too fine for f32 costs and prices at these clouds' scale; \
             use epsilon >= {floor:.3e} m (2^-18 of their joint bounding-box diagonal) \
             or the exact solver (exact_emd)"
        ),
    )
}

/// Assembles the solution, evaluating the matching's mean cost in f64.
fn finish(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    assignment: Vec<u32>,
    gap_bound: f64,
    epsilon: f32,
    bids: u64,
    phases: u32,
) -> EmdSolution {
    let cost = matched_mean_distance(a, b, &assignment);
    EmdSolution {
        assignment,
        cost,
        gap_bound,
        epsilon,
        bids,
        phases,
    }
}

/// Mean of `|a_i − b_assignment[i]|` in f64; the assignment is a valid permutation.
pub(crate) fn matched_mean_distance(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    assignment: &[u32],
) -> f64 {
    let sum: f64 = a
        .iter()
        .zip(assignment)
        .map(|(p, &j)| squared_distance_f64(p, &b[j as usize]).sqrt())
        .sum();
    sum / a.len() as f64
}

/// A person's best object, its value and a lower bound on the second-best value.
struct Bid {
    object: u32,
    best: f32,
    second: f32,
}

/// The lowest value among `objects` (lowest index on ties) and the lowest
/// value among the others.
#[inline(always)]
fn best_of(objects: &[u32; LANES], values: &[f32; LANES]) -> Bid {
    let mut win = 0;
    for k in 1..LANES {
        let better =
            values[k] < values[win] || (values[k] == values[win] && objects[k] < objects[win]);
        win = if better { k } else { win };
    }
    let mut second = f32::INFINITY;
    for (k, &v) in values.iter().enumerate() {
        second = if k != win && v < second { v } else { second };
    }
    Bid {
        object: objects[win],
        best: values[win],
        second,
    }
}

/// Auction state; objects are in [`Targets`]' internal order.
struct Auction<'a> {
    persons: &'a [Point3<f32>],
    /// Persons in spatial order: the initial queue and the order violators
    /// are re-queued in.
    person_order: Vec<u32>,
    objects: &'a Targets,
    /// Object prices in metres; padding objects stay at 0 (their cost is +∞).
    prices: Vec<f32>,
    /// Per chunk of objects, the lowest price of its real objects.
    floors: Vec<f32>,
    person_object: Vec<u32>,
    object_owner: Vec<u32>,
    queue: VecDeque<u32>,
    /// Per person, the lane winners of its last full scan.
    candidates: Vec<[u32; LANES]>,
    /// Per person, a lower bound on the value of every non-candidate object;
    /// −∞ before the first scan.
    threshold: Vec<f32>,
    /// Scratch for chunk bounds.
    bounds: Vec<f32>,
    bids: u64,
    /// The caller's ε, for error messages.
    requested: f32,
}

impl<'a> Auction<'a> {
    fn new(persons: &'a [Point3<f32>], objects: &'a Targets, requested: f32) -> Self {
        let n = objects.n();
        let person_order = targets::chunked_order(persons);
        // Until its first scan, a person's candidates are the objects of its
        // nearest chunk, where that scan starts.
        let mut bounds = vec![0.0; objects.chunk_slots()];
        let floors = vec![0.0; objects.chunk_slots()];
        let candidates = persons
            .iter()
            .map(|p| {
                let c = targets::nearest_chunk(p, objects, &floors, &mut bounds);
                std::array::from_fn(|l| {
                    let j = c * LANES + l;
                    (if j < n { j } else { c * LANES }) as u32
                })
            })
            .collect();
        Auction {
            persons,
            queue: person_order.iter().copied().collect(),
            person_order,
            objects,
            prices: vec![0.0; objects.padded()],
            floors,
            person_object: vec![UNASSIGNED; n],
            object_owner: vec![UNASSIGNED; n],
            candidates,
            threshold: vec![f32::NEG_INFINITY; n],
            bounds,
            bids: 0,
            requested,
        }
    }

    /// Bids until every person is assigned.
    #[inline(always)]
    fn run_phase(&mut self, eps: f32) -> Result<()> {
        while let Some(person) = self.queue.pop_front() {
            let i = person as usize;
            let bid = self.best_two(i);
            let j = bid.object as usize;
            let old_price = self.prices[j];
            let new_price = old_price + (bid.second - bid.best + eps);
            if new_price <= old_price {
                // Prices grew so large that ε no longer registers in f32.
                return Err(too_fine(self.requested, old_price * RESOLUTION));
            }
            self.prices[j] = new_price;
            self.raise_floor(j, old_price);
            let evicted = self.object_owner[j];
            if evicted != UNASSIGNED {
                self.person_object[evicted as usize] = UNASSIGNED;
                self.queue.push_back(evicted);
            }
            self.object_owner[j] = person;
            self.person_object[i] = bid.object;
            self.bids += 1;
        }
        Ok(())
    }

    /// Keeps `floors` exact after object `j`'s price rose from `old_price`.
    #[inline(always)]
    fn raise_floor(&mut self, j: usize, old_price: f32) {
        let c = j / LANES;
        if old_price == self.floors[c] {
            let end = ((c + 1) * LANES).min(self.objects.n());
            let chunk = &self.prices[c * LANES..end];
            self.floors[c] = chunk.iter().fold(f32::INFINITY, |m, &p| m.min(p));
        }
    }

    /// Best object of person `i` (lowest index on ties) and a lower bound on
    /// its second-best value, from the candidate list when it still decides.
    #[inline(always)]
    fn best_two(&mut self, i: usize) -> Bid {
        let list = &self.candidates[i];
        let values = targets::listed_values(&self.persons[i], self.objects, &self.prices, list);
        let mut bid = best_of(list, &values);
        let threshold = self.threshold[i];
        if bid.best < threshold {
            bid.second = bid.second.min(threshold);
            return bid;
        }
        self.full_scan(i)
    }

    /// Scans the objects for person `i`, refreshing its candidates.
    #[inline(always)]
    fn full_scan(&mut self, i: usize) -> Bid {
        let scan = targets::scan(
            &self.persons[i],
            self.objects,
            &self.prices,
            &self.floors,
            &self.candidates[i],
            &mut self.bounds,
        );
        let mut bid = best_of(&scan.best_object, &scan.best_value);
        let threshold = scan.threshold();
        bid.second = bid.second.min(threshold);
        // Lanes no visited object filled (short clouds) hold u32::MAX at +∞;
        // point them at the best object, a harmless repeat.
        let mut list = scan.best_object;
        for j in &mut list {
            if *j == u32::MAX {
                *j = bid.object;
            }
        }
        self.candidates[i] = list;
        self.threshold[i] = threshold;
        bid
    }

    /// Per person, `c_iσ(i) + p_σ(i) − min_j (c_ij + p_j)` in f32: how far from
    /// exact complementary slackness its assignment is.
    #[inline(always)]
    fn slack_estimate(&mut self) -> Vec<f32> {
        let n = self.objects.n();
        let mut slack = vec![0.0; n];
        for (i, s) in slack.iter_mut().enumerate() {
            let j = self.person_object[i] as usize;
            let own = targets::value(&self.persons[i], self.objects, &self.prices, j);
            let best = self.best_two(i).best;
            *s = (own - best).max(0.0);
        }
        slack
    }

    /// The proven mean primal–dual gap in f64: `(1/n) Σ_i (|a_i − b_σ(i)| +
    /// p_σ(i) − LB_i)` with `LB_i ≤ min_j (|a_i − b_j| + p_j)`. Because σ is a
    /// permutation, `Σ_i p_σ(i) = Σ_j p_j`, so this is exactly
    /// (primal − dual)/n of weak duality.
    #[inline(always)]
    fn proven_gap(&self) -> f64 {
        let prices: Vec<f64> = self.prices.iter().map(|&p| f64::from(p)).collect();
        let mut sum = 0.0;
        for (a, &j) in self.persons.iter().zip(&self.person_object) {
            let j = j as usize;
            let matched = squared_distance_f64(a, &self.objects.point(j)).sqrt() + prices[j];
            let lower = targets::row_min_lower_bound(a, self.objects, &prices);
            sum += (matched - lower).max(0.0);
        }
        sum / self.persons.len() as f64
    }

    /// Starts the next phase: persons whose slack exceeds `eps` lose their object.
    fn unassign_violators(&mut self, slack: &[f32], eps: f32) {
        for &person in &self.person_order {
            let i = person as usize;
            if slack[i] > eps {
                let j = self.person_object[i] as usize;
                self.object_owner[j] = UNASSIGNED;
                self.person_object[i] = UNASSIGNED;
                self.queue.push_back(person);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatched_solver_matches_the_portable_one_bit_for_bit() {
        let cloud = |n: u32, salt: u32| -> Vec<Point3<f32>> {
            (0..n)
                .map(|i| {
                    let h = i.wrapping_mul(2654435761) ^ salt.wrapping_mul(40503);
                    let c = |s: u32| ((h >> s) % 1000) as f32 * 1e-3;
                    Point3::new(c(0), c(7), c(14))
                })
                .collect()
        };
        for n in [2, 15, 16, 17, 300] {
            let (a, b) = (cloud(n, 3), cloud(n, 4));
            let mut seen = Vec::new();
            let fast = solve(&a, &b, 1e-3, &mut |p| seen.push(*p)).unwrap();
            let portable = solve_generic(&a, &b, 1e-3, &mut |_| {}).unwrap();
            assert_eq!(fast, portable, "n = {n}");
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 support checked just above.
                let avx2 = unsafe { solve_avx2(&a, &b, 1e-3, &mut |_| {}) }.unwrap();
                assert_eq!(avx2, portable);
            }
            // One report per phase, numbered, ε falling by SCALING to the requested one,
            // bids growing to the solution's count.
            assert_eq!(seen.len() as u32, fast.phases, "n = {n}");
            for (k, p) in seen.iter().enumerate() {
                assert_eq!(p.phase, k as u32 + 1);
                assert!(p.phase <= p.planned_phases + 1);
                if k > 0 {
                    let prev = seen[k - 1];
                    assert!(p.epsilon_m < prev.epsilon_m && p.bids >= prev.bids);
                }
            }
            if let Some(last) = seen.last() {
                assert_eq!(last.bids, fast.bids);
                assert!(last.epsilon_m <= 1e-3 * SCALING);
            }
        }
    }

    #[test]
    fn planned_phases_count_the_scaling_steps() {
        assert_eq!(planned_phases(1e-3, 1e-3), 1);
        assert_eq!(planned_phases(8e-3, 1e-3), 2);
        // 1 → 1/8 → 1/64 → 1/512 → 1e-3 (clamped): five phases.
        assert_eq!(planned_phases(1.0, 1e-3), 5);
    }
}
