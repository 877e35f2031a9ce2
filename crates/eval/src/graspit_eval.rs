//! The GraspIt!-style experiment of the paper's Table V, per held-out view: each method's
//! cloud is meshed (α-hull, `cloud::reconstruction`), antipodal grasps are planned on that
//! mesh above the table it rests on and ranked by the analytic score, and each planned grasp
//! is closed in the simulator twice with approach-and-close only ([`close_only`]): on the
//! method's mesh (the *planned* grasp) and on the true mesh (the *executed* one). Frames and
//! units are [`crate::grasp_eval`]'s: the view's rest frame, metres.

use cloud::reconstruction::{AlphaHullConfig, alpha_hull_mesh};
use grasp_proposal::{AntipodalConfig, Grasp, propose_antipodal};
use grasp_quality::{ObjectForQuality, analytic_scores_on_mesh};
use grasp_sim::gripper::JointDrive;
use grasp_sim::urdf::JointKind;
use grasp_sim::{
    GripperModel, ObjectOptions, SimObject, TrialConfig, TrialReport, simulate_grasps,
};
use nalgebra::Point3;
use serde::Serialize;

use crate::error::{Context, Result};
use crate::grasp_eval::{APPROACH_BACK_M, Protocol, RestView, planning_hand, table_plane};

/// Trials of the GraspIt! protocol: approach and close on a static object, nothing after.
/// Static because GraspIt! closes on a fixed body: a dynamic α-hull shell of a partial view
/// weighs a few grams, and the first finger to touch it knocked it away before a second could
/// (most partial and mirror plans then touched with one finger and were dropped).
pub fn close_only(config: &TrialConfig) -> TrialConfig {
    TrialConfig {
        lift_m: 0.0,
        lift_s: 0.0,
        shake_count: 0,
        hold_s: 0.0,
        fix_object: true,
        ..*config
    }
}

/// Indices of the `k` best scores, best first (ties keep the proposal order).
fn top_k_order(scores: &[f32], k: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    order.truncate(k);
    order
}

/// One planned-and-executed grasp of the GraspIt!-style experiment.
#[derive(Debug, Clone, Serialize)]
pub struct GraspItRecord {
    /// Mean |Δq| of the driven revolute joints, degrees (`None`: the gripper has none).
    pub joint_error_deg: Option<f64>,
    /// Mean |Δq| of the driven prismatic joints, millimetres (`None`: the gripper has none).
    pub joint_error_mm: Option<f64>,
    /// |Δ| of where the approach stopped, planned vs executed, millimetres.
    pub pose_error_mm: f64,
    /// The full trial of the executed grasp on the true object passed.
    pub held: bool,
}

/// What one method gave on one view.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GraspItView {
    /// The method's cloud could not be meshed or gave no grasp.
    pub failed: Option<String>,
    /// Grasps closed on the method's mesh (ranked, above the table) over all
    /// sampling rounds; `records` holds those that touched it with two fingers.
    pub planned: usize,
    /// The planned grasps that touched the method's mesh with two fingers, executed.
    pub records: Vec<GraspItRecord>,
}

/// Mean |Δq| of the driven revolute joints in degrees, and of the driven
/// prismatic joints in millimetres (`None` when the gripper has none).
pub fn joint_errors(
    gripper: &GripperModel,
    planned: &TrialReport,
    executed: &TrialReport,
) -> (Option<f64>, Option<f64>) {
    let (mut rev, mut n_rev, mut pri, mut n_pri) = (0.0, 0, 0.0, 0);
    for j in &gripper.joints {
        if matches!(j.drive, JointDrive::Held(_)) {
            continue;
        }
        let value = |r: &TrialReport| {
            r.final_joint_values
                .iter()
                .find(|v| v.joint == j.name)
                .map(|v| v.value as f64)
        };
        let (Some(a), Some(b)) = (value(planned), value(executed)) else {
            continue;
        };
        match j.kind {
            JointKind::Revolute => {
                rev += (a - b).abs().to_degrees();
                n_rev += 1;
            }
            JointKind::Prismatic => {
                pri += (a - b).abs() * 1e3;
                n_pri += 1;
            }
            _ => {}
        }
    }
    (
        (n_rev > 0).then(|| rev / n_rev as f64),
        (n_pri > 0).then(|| pri / n_pri as f64),
    )
}

/// Antipodal sampling rounds [`graspit_view`] runs at most to keep the grasps it wants.
pub const GRASPIT_SAMPLING_ROUNDS: usize = 4;

/// The GraspIt!-style experiment of one method on one view (module doc).
pub fn graspit_view(
    rest: &RestView,
    points: &[Point3<f32>],
    protocol: &Protocol,
    gripper: &GripperModel,
    grasps: usize,
) -> Result<GraspItView> {
    let (trial, seed) = (&protocol.trial, protocol.seed);
    let hand = &planning_hand(gripper, protocol.hand);
    let mesh = match alpha_hull_mesh(points, &AlphaHullConfig::default()) {
        Ok((mesh, _)) => mesh,
        Err(e) => {
            return Ok(GraspItView {
                failed: Some(format!("meshing: {e}")),
                ..GraspItView::default()
            });
        }
    };
    let planned_object = match SimObject::from_mesh(&mesh, &ObjectOptions::default()) {
        Ok(o) => o,
        Err(e) => {
            return Ok(GraspItView {
                failed: Some(format!("collider: {e}")),
                ..GraspItView::default()
            });
        }
    };
    // Most contact pairs of a mesh admit no collision-free hand (contacts deep inside a long
    // object, hand through the table, α-hull normals outside the cone of the ray's exit), so
    // ten surface points and four contact axes in each cone per grasp wanted: at 2 points per
    // grasp and the normal alone, views of a mug planned no grasp at all.
    // The planner's table is where the method's mesh rests; the sampler keeps the hand
    // above it while it searches approaches and depths (as GraspIt! plans with the table
    // in the world), instead of most grasps being dropped afterwards.
    let table_z = planned_object.aabb_min.z;
    let quality =
        ObjectForQuality::new(&mesh).context("preparing the method's mesh for scoring")?;
    let short = close_only(trial);
    // GraspIt!'s planner searches until it has the grasps it was asked for; so does this:
    // sampling rounds with fresh seeds, each round's candidates closed on the method's mesh
    // best first, until `grasps` of them touch it with two fingers or the rounds run out.
    let mut kept = Vec::new();
    let mut kept_plans = Vec::new();
    let (mut sampled, mut closed) = (0usize, 0usize);
    for round in 0..GRASPIT_SAMPLING_ROUNDS {
        let config = AntipodalConfig {
            num_samples: (10 * grasps).max(200),
            num_cone_samples: 4,
            seed: seed ^ (round as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            support: Some(table_plane(table_z, APPROACH_BACK_M)),
            ..AntipodalConfig::default()
        };
        // Every grasp the sampler returns clears the support plane.
        let candidates = propose_antipodal(&mesh, hand, &config)?.grasps;
        sampled += candidates.len();
        if candidates.is_empty() {
            continue;
        }
        let scores = analytic_scores_on_mesh(&candidates, &quality, hand)?;
        let order = top_k_order(&scores, candidates.len());
        // Close in batches of what is still missing, so a round that finds enough early
        // simulates no more than it needs.
        let mut next = 0;
        while kept.len() < grasps && next < order.len() {
            let take = (grasps - kept.len()).min(order.len() - next);
            let batch: Vec<Grasp> = order[next..next + take]
                .iter()
                .map(|&i| candidates[i])
                .collect();
            next += take;
            closed += take;
            let plans = simulate_grasps(&planned_object, &batch, gripper, &short, &|| {});
            for (g, p) in batch.iter().zip(plans) {
                let p = p?;
                if p.fingers_in_contact >= 2 {
                    kept.push(*g);
                    kept_plans.push(p);
                }
            }
        }
        if kept.len() >= grasps {
            break;
        }
    }
    if sampled == 0 {
        return Ok(GraspItView {
            failed: Some("no antipodal grasp above the table".into()),
            ..GraspItView::default()
        });
    }
    let planned = closed;
    let executed = simulate_grasps(&rest.truth, &kept, gripper, &short, &|| {});
    let full = simulate_grasps(&rest.truth, &kept, gripper, trial, &|| {});
    let mut records = Vec::with_capacity(kept.len());
    for ((p, e), f) in kept_plans.iter().zip(executed).zip(full) {
        let (e, f) = (e?, f?);
        let (deg, mm) = joint_errors(gripper, p, &e);
        records.push(GraspItRecord {
            joint_error_deg: deg,
            joint_error_mm: mm,
            pose_error_mm: ((p.approach_travel_m - e.approach_travel_m).abs() as f64) * 1e3,
            held: f.passed,
        });
    }
    Ok(GraspItView {
        failed: None,
        planned,
        records,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_keeps_the_best_in_proposal_order_on_ties() {
        assert_eq!(top_k_order(&[0.5, 0.9, 0.5, 0.1], 3), vec![1, 0, 2]);
        assert_eq!(top_k_order(&[0.5, 0.9], 5), vec![1, 0]);
    }
}
