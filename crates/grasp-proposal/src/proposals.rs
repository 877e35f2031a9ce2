//! What a proposer returns: the grasps it kept and, for every candidate it
//! dropped, the filter that dropped it, so an empty result is always explained.
//!
//! Counting convention, shared by both proposers: a *candidate* is one hand
//! pose the proposer set out to evaluate (GPG: a seed point × a hand
//! orientation; antipodal: a surface point × a cone direction × an approach
//! direction). A filter that acts before the candidates of a seed are told
//! apart (no normal at the seed, no opposite contact, ...) removes all of that
//! seed's candidates at once and counts each of them. Hence always
//! `candidates == grasps.len() + rejected.values().sum()`.

use std::collections::BTreeMap;

use nalgebra::Point3;

use crate::grasp::Grasp;

/// Every reason a proposer drops a candidate. [`Filter::name`] is the key used
/// in [`GraspProposals::rejected`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Filter {
    /// The (voxelised) cloud has fewer points than the configured minimum.
    TooFewPointsInCloud,
    /// Every point of the cloud lies on one line (or at one spot): no surface.
    DegenerateCloud,
    /// GPG: the seed's neighbourhood gives no surface normal (fewer than three
    /// neighbours within the normal radius, or they lie on a line).
    NoNormal,
    /// The hand's fingers or palm would intersect the object at every
    /// placement tried.
    Collision,
    /// GPG: fewer points between the fingers than the configured minimum.
    TooFewPointsBetweenFingers,
    /// The object is narrower than the hand's smallest opening.
    TooNarrow,
    /// The object is wider than the hand's largest opening.
    TooWide,
    /// Antipodal: the ray through the object found no opposite surface.
    NoOppositeContact,
    /// Antipodal: a contact normal lies outside the friction cone.
    OutsideFrictionCone,
    /// The support plane: the hand would reach into it at every depth and
    /// placement tried, the approach comes from outside the approach cone,
    /// or the seed lies below the plane ([`crate::support`]).
    Table,
    /// GPG: the points between the fingers do not reach
    /// [`crate::GpgConfig::min_closing_height`] along the hand's z axis.
    TooShort,
}

impl Filter {
    /// Every filter, in declaration order.
    pub const ALL: [Filter; 11] = [
        Filter::TooFewPointsInCloud,
        Filter::DegenerateCloud,
        Filter::NoNormal,
        Filter::Collision,
        Filter::TooFewPointsBetweenFingers,
        Filter::TooNarrow,
        Filter::TooWide,
        Filter::NoOppositeContact,
        Filter::OutsideFrictionCone,
        Filter::Table,
        Filter::TooShort,
    ];

    /// The snake_case key of this filter in [`GraspProposals::rejected`].
    pub fn name(self) -> &'static str {
        match self {
            Filter::TooFewPointsInCloud => "too_few_points_in_cloud",
            Filter::DegenerateCloud => "degenerate_cloud",
            Filter::NoNormal => "no_normal",
            Filter::Collision => "collision",
            Filter::TooFewPointsBetweenFingers => "too_few_points_between_fingers",
            Filter::TooNarrow => "too_narrow",
            Filter::TooWide => "too_wide",
            Filter::NoOppositeContact => "no_opposite_contact",
            Filter::OutsideFrictionCone => "outside_friction_cone",
            Filter::Table => "table",
            Filter::TooShort => "too_short",
        }
    }
}

impl std::fmt::Display for Filter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a kept grasp came from (metres, the input's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspOrigin {
    /// GPG: the seed point the hand was searched around; antipodal: the first
    /// sampled contact.
    pub sample: Point3<f32>,
    /// Antipodal: the two contacts (sampled point, opposite point). GPG: `None`.
    pub contacts: Option<[Point3<f32>; 2]>,
    /// Cloud points inside the closing region of the final hand (GPG; 0 for
    /// the antipodal sampler, which works on a mesh).
    pub points_between_fingers: usize,
}

/// The outcome of one proposer run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraspProposals {
    /// Kept grasps, in a deterministic order (seed by seed, orientation by
    /// orientation).
    pub grasps: Vec<Grasp>,
    /// One entry per grasp, same order.
    pub origins: Vec<GraspOrigin>,
    /// How many candidates were evaluated (see the module doc).
    pub candidates: usize,
    /// Filter name → candidates it removed; filters that removed none are
    /// absent. Serialises as `{"collision": 12, ...}`.
    pub rejected: BTreeMap<String, usize>,
}

impl GraspProposals {
    /// Candidates removed by `filter` (0 when it removed none).
    pub fn rejected_by(&self, filter: Filter) -> usize {
        self.rejected.get(filter.name()).copied().unwrap_or(0)
    }

    pub(crate) fn reject(&mut self, filter: Filter, count: usize) {
        if count > 0 {
            *self.rejected.entry(filter.name().to_string()).or_insert(0) += count;
            self.candidates += count;
        }
    }

    pub(crate) fn keep(&mut self, grasp: Grasp, origin: GraspOrigin) {
        self.grasps.push(grasp);
        self.origins.push(origin);
        self.candidates += 1;
    }

    /// Appends another run's results (used to merge per-seed results in seed order).
    pub(crate) fn absorb(&mut self, other: GraspProposals) {
        self.grasps.extend(other.grasps);
        self.origins.extend(other.origins);
        self.candidates += other.candidates;
        for (k, v) in other.rejected {
            *self.rejected.entry(k).or_insert(0) += v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_counts_add_up() {
        let mut names: Vec<&str> = Filter::ALL.iter().map(|f| f.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Filter::ALL.len());

        let mut a = GraspProposals::default();
        a.reject(Filter::Collision, 3);
        a.reject(Filter::NoNormal, 0);
        let mut b = GraspProposals::default();
        b.reject(Filter::Collision, 2);
        b.reject(Filter::TooWide, 1);
        a.absorb(b);
        assert_eq!(a.rejected_by(Filter::Collision), 5);
        assert_eq!(a.rejected_by(Filter::NoNormal), 0);
        assert!(!a.rejected.contains_key("no_normal"));
        assert_eq!(a.candidates, 6);
        let json = serde_json::to_string(&a.rejected).unwrap();
        assert_eq!(json, r#"{"collision":5,"too_wide":1}"#);
    }
}
