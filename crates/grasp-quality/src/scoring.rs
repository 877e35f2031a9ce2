//! Scores for a list of grasps, one per grasp, by the [`Scorer`] a caller picks, and the
//! order that ranks them (best first, ties in the input's order). Every tool that ranks
//! grasps (`cargo xtask grasps`, the pipeline benchmark, the grasp experiments) ranks
//! through here, so they all rank the same way.

use grasp_proposal::{FingerSpans, Grasp, HandGeometry};
use nalgebra::Point3;
use rayon::prelude::*;

use crate::cloud_quality::{CloudForQuality, evaluate_finger_grasp_on_cloud};
use crate::error::{QualityError, Result};
use crate::object::ObjectForQuality;
use crate::pointnetgpd::{PointNetGpd, crop_closing_region};
use crate::quality::{GraspQuality, QualityConfig, evaluate_grasp};
use crate::ranking::RankTerms;

/// How to score grasp candidates (higher is better).
pub enum Scorer {
    /// A continuous score from force closure over PointNetGPD's friction steps,
    /// Ferrari–Canny ε, the object centre's distance from the grasp axis, the contacts'
    /// depth between the fingers and the contact count ([`crate::ranking`]), from contacts
    /// read off the cloud ([`analytic_scores_on_cloud`]).
    Analytic,
    /// [`Scorer::Analytic`] with each finger's contact read within the z span it covers
    /// ([`analytic_scores_on_cloud_per_finger`]): for a hand whose fingers do not all span
    /// its height, as the 3-finger gripper's pair at z = ±3 cm.
    AnalyticPerFinger(FingerSpans),
    /// [`Scorer::Analytic`] with the contacts found by ray casts on this mesh of the
    /// object (metres, the cloud's frame) instead of on the cloud
    /// ([`analytic_scores_on_mesh`]).
    AnalyticOnMesh(Box<ObjectForQuality>),
    /// A trained PointNetGPD classifier, fed the cloud points between the fingers of each
    /// grasp; a grasp with none there scores 0.
    PointNetGpd(Box<PointNetGpd>),
    /// No scoring: every score is `None`, and the ranking keeps the input's order.
    None,
}

impl Scorer {
    /// One score per grasp of `grasps` on the object `cloud` (metres, the grasps' frame);
    /// `None` for every grasp with [`Scorer::None`]. `seed` fixes the classifier's
    /// resampling of each grasp's points (grasp `i` with `seed + i`); the analytic scores
    /// do not depend on it. Runs on the current rayon pool (the classifier's matrix
    /// products too, which is why this takes `&mut self`).
    ///
    /// Errors: the analytic cloud scorer needs at least 3 finite points (even for no
    /// grasps); a grasp the quality evaluation refuses; a classifier failure.
    pub fn score(
        &mut self,
        grasps: &[Grasp],
        cloud: &[Point3<f32>],
        hand: &HandGeometry,
        seed: u64,
    ) -> Result<Vec<Option<f32>>> {
        let scores = match self {
            Scorer::None => return Ok(vec![None; grasps.len()]),
            Scorer::PointNetGpd(net) => {
                net.set_par(nn::Par::rayon(rayon::current_num_threads()));
                pointnetgpd_scores(net, grasps, cloud, hand, seed)?
            }
            Scorer::AnalyticOnMesh(object) => analytic_scores_on_mesh(grasps, object, hand)?,
            Scorer::Analytic => {
                analytic_scores_on_points(grasps, cloud, hand, &FingerSpans::whole(hand))?
            }
            Scorer::AnalyticPerFinger(fingers) => {
                analytic_scores_on_points(grasps, cloud, hand, fingers)?
            }
        };
        Ok(scores.into_iter().map(Some).collect())
    }
}

impl std::fmt::Debug for Scorer {
    /// The variant, the mesh's size or the classifier's configuration (not its weights).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scorer::Analytic => f.write_str("Analytic"),
            Scorer::AnalyticPerFinger(fingers) => {
                f.debug_tuple("AnalyticPerFinger").field(fingers).finish()
            }
            Scorer::AnalyticOnMesh(object) => {
                f.debug_tuple("AnalyticOnMesh").field(object).finish()
            }
            Scorer::PointNetGpd(net) => f.debug_tuple("PointNetGpd").field(net.config()).finish(),
            Scorer::None => f.write_str("None"),
        }
    }
}

/// The classifier's score of each grasp; a grasp with an empty closing region cannot be
/// classified and scores 0 (it ranks last).
fn pointnetgpd_scores(
    net: &mut PointNetGpd,
    grasps: &[Grasp],
    cloud: &[Point3<f32>],
    hand: &HandGeometry,
    seed: u64,
) -> Result<Vec<f32>> {
    let crops: Vec<Vec<Point3<f32>>> = grasps
        .iter()
        .map(|g| crop_closing_region(cloud, g, hand))
        .collect();
    let nonempty: Vec<usize> = (0..crops.len()).filter(|&i| !crops[i].is_empty()).collect();
    let batch: Vec<&[Point3<f32>]> = nonempty.iter().map(|&i| crops[i].as_slice()).collect();
    let scored = net.score_batch(&batch, seed)?;
    let mut out = vec![0.0; grasps.len()];
    for (&i, s) in nonempty.iter().zip(scored) {
        out[i] = s;
    }
    Ok(out)
}

/// The analytic ranking score ([`crate::ranking`]) of each grasp on a mesh: contacts by ray
/// casts ([`evaluate_grasp`] with the default [`QualityConfig`]), the centre of mass as the
/// object's centre. In parallel on the current rayon pool.
pub fn analytic_scores_on_mesh(
    grasps: &[Grasp],
    object: &ObjectForQuality,
    hand: &HandGeometry,
) -> Result<Vec<f32>> {
    rank_scores(grasps, hand, object.center_of_mass(), |g, config| {
        evaluate_grasp(object, g, hand, config)
    })
    .map_err(|e| QualityError::step("scoring grasps on the mesh", e))
}

/// The analytic ranking score ([`crate::ranking`]) of each grasp on a bare cloud: contacts
/// read off the points between the fingers ([`evaluate_grasp_on_cloud`] with the default
/// configurations), the centroid as the object's centre. In parallel on the current rayon
/// pool.
pub fn analytic_scores_on_cloud(
    grasps: &[Grasp],
    prepared: &CloudForQuality,
    hand: &HandGeometry,
) -> Result<Vec<f32>> {
    analytic_scores_on_cloud_per_finger(grasps, prepared, hand, &FingerSpans::whole(hand))
}

/// [`analytic_scores_on_cloud`] with each finger's contact read within its own z span
/// ([`crate::cloud_quality::find_finger_contacts_in_cloud`]). On the validation objects it
/// raised the 3-finger grasps that held, planned on the partial / the completion / the
/// truth: from 193 / 211 / 253 to 202 / 247 / 276 of 480 on `demo --seed` 7, 8 and 9 (72
/// views, where it was chosen) and from 383 / 396 / 515 to 424 / 433 / 532 of 930 on
/// `--seed` 11 … 16 (144 fresh views); the parallel jaw's pads span its height, so its
/// scores are unchanged.
pub fn analytic_scores_on_cloud_per_finger(
    grasps: &[Grasp],
    prepared: &CloudForQuality,
    hand: &HandGeometry,
    fingers: &FingerSpans,
) -> Result<Vec<f32>> {
    let contacts = Default::default();
    rank_scores(grasps, hand, prepared.centroid(), |g, config| {
        evaluate_finger_grasp_on_cloud(prepared, g, hand, fingers, &contacts, config)
    })
    .map_err(|e| QualityError::step("scoring grasps on the cloud", e))
}

/// [`analytic_scores_on_cloud_per_finger`] on a cloud prepared here.
fn analytic_scores_on_points(
    grasps: &[Grasp],
    cloud: &[Point3<f32>],
    hand: &HandGeometry,
    fingers: &FingerSpans,
) -> Result<Vec<f32>> {
    let prepared = CloudForQuality::new(cloud)
        .map_err(|e| QualityError::step("preparing the cloud for scoring", e))?;
    analytic_scores_on_cloud_per_finger(grasps, &prepared, hand, fingers)
}

/// [`RankTerms::score`] of each grasp's quality, `mu_max` the widest friction step tested.
fn rank_scores(
    grasps: &[Grasp],
    hand: &HandGeometry,
    centre: Point3<f64>,
    quality: impl Fn(&Grasp, &QualityConfig) -> Result<GraspQuality> + Sync,
) -> Result<Vec<f32>> {
    let config = QualityConfig::default();
    let mu_max = config.friction_steps.iter().copied().fold(0.0, f64::max);
    grasps
        .par_iter()
        .map(|g| quality(g, &config).map(|q| RankTerms::new(&q, g, hand, &centre, mu_max).score()))
        .collect()
}

/// Indices of `scores` best first; ties, and `None` (read as 0), keep the input's order,
/// so the ranking is deterministic.
pub fn rank_order(scores: &[Option<f32>]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        let (sa, sb) = (scores[a].unwrap_or(0.0), scores[b].unwrap_or(0.0));
        sb.total_cmp(&sa).then(a.cmp(&b))
    });
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_order_is_best_first_with_ties_in_input_order() {
        let scores = [Some(0.2), None, Some(0.7), Some(0.2), Some(0.0)];
        assert_eq!(rank_order(&scores), vec![2, 0, 3, 1, 4]);
        assert_eq!(rank_order(&[None, None]), vec![0, 1]);
        assert!(rank_order(&[]).is_empty());
    }

    #[test]
    fn no_scorer_scores_nothing_and_the_cloud_scorer_needs_three_points() {
        let hand = HandGeometry::default();
        let cloud = [Point3::origin(), Point3::new(0.01, 0.0, 0.0)];
        assert!(
            Scorer::None
                .score(&[], &cloud, &hand, 0)
                .unwrap()
                .is_empty()
        );
        let e = Scorer::Analytic.score(&[], &cloud, &hand, 0);
        assert!(
            matches!(
                &e,
                Err(QualityError::Step { step, source })
                    if *step == "preparing the cloud for scoring"
                        && matches!(**source, QualityError::InvalidInput { .. })
            ),
            "{e:?}"
        );
    }

    /// Per-finger scoring with one finger a side over the hand's height is the plain
    /// analytic score, grasp for grasp; with the 3-finger pair at z = ±3 cm, a post 2 cm
    /// wide (which only the lone finger meets) scores lower than a 9 cm slab.
    #[test]
    fn per_finger_scores_reduce_to_the_analytic_ones_and_see_the_pair() {
        use crate::cloud_quality::tests::{grasp_across_x, stepped_faces, three_fingers};
        use nalgebra::{UnitQuaternion, Vector3};
        let (hand, three) = three_fingers();
        // The grasp from above across the faces, turned about its approach by a few angles.
        let grasps: Vec<Grasp> = (0..5)
            .map(|k| {
                let mut g = grasp_across_x();
                let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f32);
                g.pose.rotation = turn * g.pose.rotation;
                g
            })
            .collect();
        let slab = stepped_faces(0.045);
        let plain = Scorer::Analytic.score(&grasps, &slab, &hand, 0).unwrap();
        let whole = Scorer::AnalyticPerFinger(FingerSpans::whole(&hand))
            .score(&grasps, &slab, &hand, 0)
            .unwrap();
        assert_eq!(plain, whole);
        let mut scorer = Scorer::AnalyticPerFinger(three);
        let on_slab = scorer.score(&grasps[..1], &slab, &hand, 0).unwrap()[0].unwrap();
        let post = stepped_faces(0.01);
        let on_post = scorer.score(&grasps[..1], &post, &hand, 0).unwrap()[0].unwrap();
        assert!(on_post < on_slab, "post {on_post} vs slab {on_slab}");
    }
}
