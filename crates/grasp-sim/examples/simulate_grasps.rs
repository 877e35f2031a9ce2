//! Tries grasps on an object mesh in the simulator with the parallel-jaw gripper and prints
//! each trial's outcome:
//!
//! ```text
//! cargo run --release -p transsc-grasp-sim --example simulate_grasps -- object.obj [grasps.json]
//! ```
//!
//! The mesh (OBJ, STL or PLY; metres) stands on a table under its lowest point. The grasps
//! come from a grasps JSON file (`cargo xtask grasps --output`, the mesh's frame), or without
//! one five are sampled on the mesh for the gripper's hand.

use std::path::PathBuf;

use grasp_proposal::json::read_grasps_json;
use grasp_sim::{BuiltinGripper, GraspTrials, GripperModel};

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
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let (mesh_path, grasps_path) = match args.as_slice() {
        [mesh] => (mesh, None),
        [mesh, grasps] => (mesh, Some(grasps)),
        _ => return Err("usage: simulate_grasps MESH [GRASPS_JSON]".into()),
    };
    let mesh = cloud::io::read_triangle_mesh(mesh_path)?;
    let gripper = GripperModel::builtin(BuiltinGripper::ParallelJaw)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let trials = GraspTrials::new(gripper, &mesh)?.with_threads(threads)?;
    let grasps = match grasps_path {
        Some(path) => read_grasps_json(path)?.to_grasps(),
        None => trials.sample_grasps(5, 0)?,
    };
    if grasps.is_empty() {
        return Err(format!("no grasp to try on {}", mesh_path.display()).into());
    }
    let reports = trials.run(&grasps, 0)?;
    for (i, (g, r)) in grasps.iter().zip(&reports).enumerate() {
        let p = g.pose.translation.vector;
        println!(
            "trial {i}: palm ({:.3}, {:.3}, {:.3}) m: {} ({:?}, reached {:?}), \
             {}/{} fingers touching, slip {:.1} mm",
            p.x,
            p.y,
            p.z,
            if r.passed { "held" } else { "failed" },
            r.outcome,
            r.phase_reached,
            r.fingers_in_contact,
            r.contacts.len(),
            r.slip_m * 1e3
        );
    }
    let passed = reports.iter().filter(|r| r.passed).count();
    println!(
        "{}: {passed} of {} trials passed",
        mesh_path.display(),
        reports.len()
    );
    Ok(())
}
