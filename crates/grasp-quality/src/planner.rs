//! One call per job: configure a [`GraspPlanner`] once (hand, table, scorer, threads), then
//! [`GraspPlanner::plan`] clouds in metres. It is `grasp_proposal::propose_gpg`,
//! [`Scorer::score`] and [`rank_order`] glued together, with the thread count set in one
//! place ([`GraspPlanner::with_threads`]) for the proposer, the scorer and the classifier.

use cloud::PointCloud;
use grasp_proposal::{GpgConfig, GraspProposals, HandGeometry, SupportPlane, propose_gpg};

use crate::error::{QualityError, Result};
use crate::scoring::{Scorer, rank_order};

/// GPG's proposals on one cloud, ranked best first.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedGrasps {
    /// What GPG returned with its grasps (and their origins) reordered best first, ties in
    /// GPG's order; `candidates` and `rejected` as GPG counted them.
    pub proposals: GraspProposals,
    /// The score of each grasp of `proposals.grasps`, same order; all `None` with
    /// [`Scorer::None`].
    pub scores: Vec<Option<f32>>,
}

/// A grasp planner for one hand: GPG on a cloud, then a [`Scorer`] ranks what it kept.
pub struct GraspPlanner {
    hand: HandGeometry,
    gpg: GpgConfig,
    scorer: Scorer,
    /// `None`: the current rayon pool of whoever calls [`GraspPlanner::plan`].
    pool: Option<rayon::ThreadPool>,
}

impl GraspPlanner {
    /// A planner for `hand` with GPG's defaults ([`GpgConfig::default`], no table) and the
    /// analytic cloud scorer ([`Scorer::Analytic`]), running on the caller's rayon pool
    /// (the global one unless the caller installed another).
    pub fn new(hand: HandGeometry) -> GraspPlanner {
        GraspPlanner {
            hand,
            gpg: GpgConfig::default(),
            scorer: Scorer::Analytic,
            pool: None,
        }
    }

    /// GPG's settings (seed points, normals, the table ...); [`GraspPlanner::plan`]
    /// replaces its `seed`.
    pub fn with_gpg(mut self, config: GpgConfig) -> GraspPlanner {
        self.gpg = config;
        self
    }

    /// The table the object stands on: GPG places and deepens the hand around it and
    /// approaches only from its free side (`grasp_proposal::support`).
    pub fn with_table(mut self, plane: SupportPlane) -> GraspPlanner {
        self.gpg.support = Some(plane);
        self
    }

    /// How the proposals are ranked.
    pub fn with_scorer(mut self, scorer: Scorer) -> GraspPlanner {
        self.scorer = scorer;
        self
    }

    /// The same planner on a pool of `threads` worker threads of its own. The grasps and
    /// scores do not depend on the count.
    ///
    /// Errors: `threads` is 0, or the threads cannot be started.
    pub fn with_threads(mut self, threads: usize) -> Result<GraspPlanner> {
        if threads == 0 {
            return Err(QualityError::InvalidParameter {
                field: "threads",
                expected: "at least 1",
                found: "0".into(),
            });
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| QualityError::InvalidInput {
                what: "threads".into(),
                message: e.to_string(),
            })?;
        self.pool = Some(pool);
        Ok(self)
    }

    /// Proposes grasps on `cloud` (the object, metres) with GPG and ranks every grasp it
    /// keeps best first. `seed` fixes GPG's sampling and the scorer's resampling: the same
    /// cloud, settings and seed give the same grasps in the same order. `&mut self`: the
    /// classifier keeps its buffers between calls.
    ///
    /// Errors: invalid hand or GPG settings, a non-finite cloud (GPG); what
    /// [`Scorer::score`] refuses. A cloud GPG finds no grasp on is no error: its
    /// `rejected` counts say why.
    pub fn plan(&mut self, cloud: &PointCloud, seed: u64) -> Result<PlannedGrasps> {
        let GraspPlanner {
            hand,
            gpg,
            scorer,
            pool,
        } = self;
        let mut job = || -> Result<PlannedGrasps> {
            let config = GpgConfig {
                seed,
                ..gpg.clone()
            };
            let proposals = propose_gpg(cloud, hand, &config)
                .map_err(|e| QualityError::step("proposing grasps", e))?;
            let scores = scorer.score(&proposals.grasps, cloud.points(), hand, seed)?;
            let order = rank_order(&scores);
            Ok(PlannedGrasps {
                proposals: GraspProposals {
                    grasps: order.iter().map(|&i| proposals.grasps[i]).collect(),
                    origins: order.iter().map(|&i| proposals.origins[i]).collect(),
                    candidates: proposals.candidates,
                    rejected: proposals.rejected,
                },
                scores: order.iter().map(|&i| scores[i]).collect(),
            })
        };
        match pool {
            Some(pool) => pool.install(job),
            None => job(),
        }
    }

    /// The hand planned for.
    pub fn hand(&self) -> &HandGeometry {
        &self.hand
    }

    /// GPG's settings (its seed is replaced by each [`GraspPlanner::plan`]'s).
    pub fn gpg(&self) -> &GpgConfig {
        &self.gpg
    }

    /// The scorer that ranks the proposals.
    pub fn scorer(&self) -> &Scorer {
        &self.scorer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_threads_are_refused() {
        let e = GraspPlanner::new(HandGeometry::default()).with_threads(0);
        assert!(
            matches!(
                e,
                Err(QualityError::InvalidParameter {
                    field: "threads",
                    ..
                })
            ),
            "{:?}",
            e.err()
        );
    }
}
