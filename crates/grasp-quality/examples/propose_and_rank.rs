//! Proposes grasps with GPG on an object's cloud file and prints the best few, ranked by the
//! analytic score:
//!
//! ```text
//! cargo run --release -p transsc-grasp-quality --example propose_and_rank -- object.ply [TABLE_Z] [TOP]
//! ```
//!
//! Any format `cloud::io` reads (PLY, PCD, NPY, XYZ, ...), metres. With `TABLE_Z` the object
//! stands on the horizontal table z = TABLE_Z and the hand stays above it; `TOP` (default 5)
//! grasps are printed: palm centre, approach direction, opening, score.

use std::path::PathBuf;

use grasp_proposal::{HandGeometry, SupportPlane};
use grasp_quality::{GraspPlanner, Scorer};

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: propose_and_rank CLOUD [TABLE_Z] [TOP]";
    let input = PathBuf::from(args.first().ok_or(usage)?);
    let table_z: Option<f32> = match args.get(1) {
        Some(z) => Some(
            z.parse()
                .map_err(|e| format!("TABLE_Z {z:?}: expected metres: {e}"))?,
        ),
        None => None,
    };
    let top: usize = match args.get(2) {
        Some(k) => k
            .parse()
            .map_err(|e| format!("TOP {k:?}: expected a count: {e}"))?,
        None => 5,
    };

    let cloud = cloud::io::read_point_cloud(&input)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut planner = GraspPlanner::new(HandGeometry::default())
        .with_scorer(Scorer::Analytic)
        .with_threads(threads)?;
    if let Some(z) = table_z {
        planner = planner.with_table(SupportPlane::table(z, 0.20));
    }
    let planned = planner.plan(&cloud, 0)?;
    let proposals = &planned.proposals;
    println!(
        "{}: {} points, {} candidates, {} grasps kept; removed: {:?}",
        input.display(),
        cloud.len(),
        proposals.candidates,
        proposals.grasps.len(),
        proposals.rejected
    );
    for (rank, (g, score)) in proposals
        .grasps
        .iter()
        .zip(&planned.scores)
        .take(top)
        .enumerate()
    {
        let p = g.pose.translation.vector;
        let a = g.approach();
        println!(
            "{:>2}. palm ({:.4}, {:.4}, {:.4}) m, approach ({:.2}, {:.2}, {:.2}), \
             opening {:.4} m, score {:.4}",
            rank + 1,
            p.x,
            p.y,
            p.z,
            a.x,
            a.y,
            a.z,
            g.width,
            score.unwrap_or(0.0)
        );
    }
    Ok(())
}
