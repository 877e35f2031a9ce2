//! Objects from meshes: mass against the analytic volume, hull vs
//! decomposition, and meshes that cannot be simulated.

mod common;

use common::box_mesh;
use grasp_sim::{ObjectCollision, ObjectOptions, SimError, SimObject};
use nalgebra::{Isometry3, Point3};

#[test]
fn a_box_is_one_hull_with_the_analytic_mass() {
    let o = SimObject::from_mesh(&box_mesh([0.05, 0.05, 0.10]), &ObjectOptions::default()).unwrap();
    assert_eq!(o.pieces, 1);
    // 500 kg/m³ × 2.5e-4 m³.
    assert!((o.mass_kg - 0.125).abs() < 1e-5, "{}", o.mass_kg);
    assert!(o.center_of_mass.coords.norm() < 1e-6);
    assert!((o.aabb_min.z + 0.05).abs() < 1e-6 && (o.aabb_max.x - 0.025).abs() < 1e-6);
}

#[test]
fn two_separate_boxes_are_decomposed_not_hulled() {
    let mut mesh = box_mesh([0.04, 0.04, 0.04]);
    mesh.append(&box_mesh([0.04, 0.04, 0.04]).transformed(&Isometry3::translation(0.1, 0.0, 0.0)));
    let o = SimObject::from_mesh(&mesh, &ObjectOptions::default()).unwrap();
    assert!(o.pieces >= 2, "{o:?}");
    // The hull would weigh (0.14 × 0.04 × 0.04) × 500 = 0.112 kg; the boxes 0.064 kg.
    assert!((o.mass_kg - 0.064).abs() < 0.064 * 0.15, "{o:?}");
    assert!((o.center_of_mass.x - 0.05).abs() < 0.005, "{o:?}");
    let hull = SimObject::from_mesh(
        &mesh,
        &ObjectOptions {
            collision: ObjectCollision::ConvexHull,
            ..ObjectOptions::default()
        },
    )
    .unwrap();
    assert!((hull.mass_kg - 0.112).abs() < 1e-4, "{hull:?}");
}

#[test]
fn empty_flat_and_bad_density_are_errors() {
    let e = SimObject::from_mesh(&cloud::TriangleMesh::default(), &ObjectOptions::default())
        .unwrap_err();
    assert!(
        matches!(e, SimError::InvalidObject(_)) && e.to_string().contains("no triangles"),
        "{e}"
    );
    let flat = cloud::TriangleMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.0, 0.1, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let e = SimObject::from_mesh(&flat, &ObjectOptions::default()).unwrap_err();
    assert!(e.to_string().contains("flat"), "{e}");
    let e = SimObject::from_mesh(
        &box_mesh([0.05; 3]),
        &ObjectOptions {
            density_kg_m3: -1.0,
            ..ObjectOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("density_kg_m3"), "{e}");
    // A box with its top face removed: open, named as such with an edge of the hole.
    let (v, mut t) = box_mesh([0.05; 3]).into_parts();
    let top: Vec<usize> = (0..t.len())
        .filter(|&i| t[i].iter().all(|&k| v[k as usize].z > 0.0))
        .collect();
    assert_eq!(top.len(), 2);
    for i in top.into_iter().rev() {
        t.remove(i);
    }
    let open = cloud::TriangleMesh::new(v, t).unwrap();
    assert_eq!(open.open_edges().len(), 4);
    let e = SimObject::from_mesh(&open, &ObjectOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("not watertight") && e.contains("4 edges"), "{e}");
    assert!(box_mesh([0.05; 3]).open_edges().is_empty());
}
