//! Scores a list of grasps with the scorer `cargo xtask grasps --scorer` names. Shared by the
//! commands that rank grasps (grasps, demo), so every one ranks the same way.

use std::path::Path;

use anyhow::Context;
use grasp_proposal::{Grasp, HandGeometry};
use grasp_quality::pointnetgpd::{PointNetGpd, crop_closing_region};
use nalgebra::Point3;

use crate::cmd_grasps::Scorer;

/// One score per grasp (higher is better); `None` for every grasp with `Scorer::None`.
pub fn score(
    scorer: Scorer,
    grasps: &[Grasp],
    cloud: &[Point3<f32>],
    hand: &HandGeometry,
    mesh: Option<&Path>,
    checkpoint: Option<&Path>,
    seed: u64,
) -> anyhow::Result<Vec<Option<f32>>> {
    match scorer {
        Scorer::None => Ok(vec![None; grasps.len()]),
        Scorer::Pointnetgpd => {
            let path = checkpoint.context("--scorer pointnetgpd needs --checkpoint")?;
            let mut net = PointNetGpd::load(path)
                .with_context(|| format!("loading PointNetGPD checkpoint {}", path.display()))?;
            net.set_par(nn::Par::rayon(rayon::current_num_threads()));
            let crops: Vec<Vec<Point3<f32>>> = grasps
                .iter()
                .map(|g| crop_closing_region(cloud, g, hand))
                .collect();
            // A grasp with an empty closing region cannot be classified; it ranks last.
            let nonempty: Vec<usize> = (0..crops.len()).filter(|&i| !crops[i].is_empty()).collect();
            let batch: Vec<&[Point3<f32>]> =
                nonempty.iter().map(|&i| crops[i].as_slice()).collect();
            let scored = net.score_batch(&batch, seed)?;
            let mut out = vec![Some(0.0); grasps.len()];
            for (&i, s) in nonempty.iter().zip(scored) {
                out[i] = Some(s);
            }
            Ok(out)
        }
        Scorer::Analytic => analytic(grasps, cloud, hand, mesh),
    }
}

fn analytic(
    grasps: &[Grasp],
    cloud: &[Point3<f32>],
    hand: &HandGeometry,
    mesh: Option<&Path>,
) -> anyhow::Result<Vec<Option<f32>>> {
    use grasp_quality::{CloudForQuality, ObjectForQuality};
    let scores = match mesh {
        Some(path) => {
            let mesh = cloud::io::read_triangle_mesh(path)
                .with_context(|| format!("reading mesh {}", path.display()))?;
            let object = ObjectForQuality::new(&mesh)
                .with_context(|| format!("preparing mesh {}", path.display()))?;
            analytic_scores_on_mesh(grasps, &object, hand)?
        }
        None => {
            let prepared =
                CloudForQuality::new(cloud).context("preparing the cloud for scoring")?;
            analytic_scores_on_cloud(grasps, &prepared, hand)?
        }
    };
    Ok(scores.into_iter().map(Some).collect())
}

/// The analytic ranking score (`grasp_quality::ranking`) of each grasp on a mesh: contacts by ray casts.
pub fn analytic_scores_on_mesh(
    grasps: &[Grasp],
    object: &grasp_quality::ObjectForQuality,
    hand: &HandGeometry,
) -> anyhow::Result<Vec<f32>> {
    use rayon::prelude::*;
    let config = grasp_quality::QualityConfig::default();
    let mu_max = config.friction_steps.iter().copied().fold(0.0, f64::max);
    grasps
        .par_iter()
        .map(|g| {
            grasp_quality::evaluate_grasp(object, g, hand, &config).map(|q| {
                grasp_quality::RankTerms::new(&q, g, hand, &object.center_of_mass(), mu_max).score()
            })
        })
        .collect::<Result<_, _>>()
        .context("scoring grasps on the mesh")
}

/// The analytic ranking score (`grasp_quality::ranking`) of each grasp on a bare cloud: contacts read off the
/// points between the fingers.
pub fn analytic_scores_on_cloud(
    grasps: &[Grasp],
    prepared: &grasp_quality::CloudForQuality,
    hand: &HandGeometry,
) -> anyhow::Result<Vec<f32>> {
    use rayon::prelude::*;
    let config = grasp_quality::QualityConfig::default();
    let mu_max = config.friction_steps.iter().copied().fold(0.0, f64::max);
    let contacts = Default::default();
    grasps
        .par_iter()
        .map(|g| {
            grasp_quality::evaluate_grasp_on_cloud(prepared, g, hand, &contacts, &config).map(|q| {
                grasp_quality::RankTerms::new(&q, g, hand, &prepared.centroid(), mu_max).score()
            })
        })
        .collect::<Result<_, _>>()
        .context("scoring grasps on the cloud")
}
