//! Helpers shared by the grasp-sim integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use grasp_proposal::Grasp;
use grasp_sim::{ObjectOptions, SimObject};
use nalgebra::{Point3, Vector3};

/// The gripper folder of the real third-party files:
/// `$TRANSSC_SHARED_DATA/grippers`, else `../shared/data/grippers` beside the
/// workspace. `None` (after saying so) when absent on a developer's machine;
/// a panic when `CI` is set, where a silent skip would hide a broken test.
pub fn shared_grippers_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("TRANSSC_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").into())
        .join("grippers");
    if dir.is_dir() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "shared gripper folder {} is missing but CI is set",
            dir.display()
        );
    } else {
        eprintln!(
            "skipping: shared gripper folder {} not found",
            dir.display()
        );
        None
    }
}

/// A closed box mesh of size `size` centred on the origin (outward normals).
pub fn box_mesh(size: [f32; 3]) -> cloud::TriangleMesh {
    cloud::TriangleMesh::cuboid(size).unwrap()
}

/// The 5 × 5 × 10 cm box standing upright, of `mass_kg`.
pub fn test_box(mass_kg: f32) -> SimObject {
    let size = [0.05, 0.05, 0.10];
    let density = mass_kg / (size[0] * size[1] * size[2]);
    SimObject::from_mesh(
        &box_mesh(size),
        &ObjectOptions {
            density_kg_m3: density,
            ..ObjectOptions::default()
        },
    )
    .unwrap()
}

/// A horizontal side grasp of the test box: palm 1 cm off its −x face,
/// approach +x, closing along y, hand z vertical; `dz` raises it from the
/// box centre, `dy` shifts it sideways (object frame, metres).
pub fn side_grasp(dy: f32, dz: f32) -> Grasp {
    Grasp::from_axes(
        Point3::new(-0.035, dy, dz),
        Vector3::x(),
        Vector3::y(),
        0.05,
    )
    .unwrap()
}
