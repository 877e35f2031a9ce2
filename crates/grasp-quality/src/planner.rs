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
    /// Spacing of the columns the cloud is filled with down to the table, metres.
    fill_below_m: Option<f32>,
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
            fill_below_m: None,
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

    /// Plan and score on the cloud filled down to the table, columns `step_m` metres apart
    /// (`grasp_proposal::SupportPlane::fill_below`): the space under the object, which a
    /// camera above the table never sees, becomes an obstacle. The experiments plan so, at
    /// 4 mm. [`GraspPlanner::plan`] fails without a table.
    pub fn with_fill_below(mut self, step_m: f32) -> GraspPlanner {
        self.fill_below_m = Some(step_m);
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
            fill_below_m,
            pool,
        } = self;
        let filled = match (*fill_below_m, &gpg.support) {
            (None, _) => None,
            (Some(step), Some(table)) => Some(PointCloud::new(
                table
                    .fill_below(cloud.points(), step)
                    .map_err(|e| QualityError::step("filling the cloud down to the table", e))?,
            )),
            (Some(step), None) => {
                return Err(QualityError::InvalidParameter {
                    field: "fill_below",
                    expected: "a table to fill down to (with_table)",
                    found: format!("{step} m and no table"),
                });
            }
        };
        let cloud = filled.as_ref().unwrap_or(cloud);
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

    /// Filling is planning on the filled cloud: the same grasps and scores as filling by
    /// hand first; without a table it is refused.
    #[test]
    fn fill_below_plans_on_the_filled_cloud() {
        let cloud: Vec<nalgebra::Point3<f32>> = (0..400)
            .map(|i| {
                let (u, v) = ((i % 20) as f32 / 19.0, (i / 20) as f32 / 19.0);
                nalgebra::Point3::new(-0.03 + 0.06 * u, -0.03 + 0.06 * v, 0.05)
            })
            .collect();
        let table = SupportPlane::table(0.0, 0.2);
        let mut filling = GraspPlanner::new(HandGeometry::default())
            .with_table(table)
            .with_fill_below(0.004);
        let got = filling.plan(&PointCloud::new(cloud.clone()), 3).unwrap();
        let by_hand = PointCloud::new(table.fill_below(&cloud, 0.004).unwrap());
        let mut plain = GraspPlanner::new(HandGeometry::default()).with_table(table);
        assert_eq!(got, plain.plan(&by_hand, 3).unwrap());
        assert!(!got.proposals.grasps.is_empty());
        assert_ne!(got, plain.plan(&PointCloud::new(cloud.clone()), 3).unwrap());
        let e = GraspPlanner::new(HandGeometry::default())
            .with_fill_below(0.004)
            .plan(&PointCloud::new(cloud), 3)
            .unwrap_err();
        assert!(
            matches!(
                e,
                QualityError::InvalidParameter {
                    field: "fill_below",
                    ..
                }
            ),
            "{e}"
        );
    }
}
