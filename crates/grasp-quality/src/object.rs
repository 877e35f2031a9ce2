//! An object prepared once for many grasp evaluations: its parry `TriMesh`
//! (with its BVH), centre of mass and radius.
//!
//! The centre of mass is that of a solid of uniform density bounded by the
//! mesh (signed tetrahedra from the origin, f64), which needs a closed,
//! consistently oriented mesh. When the enclosed volume is not clearly positive
//! (open scans, inward-facing triangles) it falls back to the area-weighted
//! centroid of the surface, and [`ObjectForQuality::outward_normals_trusted`]
//! is false so contact normals are oriented towards the approaching finger
//! instead of taken from the triangle winding. Metres throughout.

use cloud::TriangleMesh;
use nalgebra::{Point3, Vector3};
use parry3d::shape::TriMesh;

use crate::error::{QualityError, Result};

/// A mesh ready for contact and wrench computations (metres, object frame).
#[derive(Clone)]
pub struct ObjectForQuality {
    mesh: TriangleMesh,
    trimesh: TriMesh,
    center_of_mass: Point3<f64>,
    max_radius: f64,
    outward_normals_trusted: bool,
}

impl std::fmt::Debug for ObjectForQuality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectForQuality")
            .field("triangles", &self.mesh.triangles().len())
            .field("center_of_mass", &self.center_of_mass)
            .field("max_radius", &self.max_radius)
            .field("outward_normals_trusted", &self.outward_normals_trusted)
            .finish()
    }
}

impl ObjectForQuality {
    /// Builds the BVH and mass properties of `mesh`.
    ///
    /// Errors: a mesh without triangles, a non-finite vertex, or a mesh whose
    /// surface area is zero.
    pub fn new(mesh: &TriangleMesh) -> Result<ObjectForQuality> {
        let invalid = |message: String| QualityError::InvalidInput {
            what: "object mesh".into(),
            message,
        };
        if mesh.is_empty() {
            return Err(invalid("has no triangles".into()));
        }
        if let Some(i) = mesh
            .vertices()
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(invalid(format!("vertex {i} is not finite")));
        }
        let trimesh = mesh.to_parry_trimesh()?;
        let (mut volume6, mut moment) = (0.0f64, Vector3::<f64>::zeros());
        let (mut area, mut area_moment) = (0.0f64, Vector3::<f64>::zeros());
        for t in 0..mesh.triangles().len() {
            let [a, b, c] = mesh.triangle(t).map(|p| p.coords.cast::<f64>());
            let v6 = a.dot(&b.cross(&c));
            volume6 += v6;
            moment += (a + b + c) * (v6 / 4.0);
            let at = 0.5 * (b - a).cross(&(c - a)).norm();
            area += at;
            area_moment += (a + b + c) * (at / 3.0);
        }
        if !(area.is_finite() && area > 0.0) {
            return Err(invalid(format!("surface area is {area} m²")));
        }
        let area_centroid = Point3::from(area_moment / area);
        // A solid centroid is only meaningful when the mesh encloses a volume
        // that is not a rounding artefact of an open or flipped surface.
        let scale = mesh
            .vertices()
            .iter()
            .map(|p| (p.coords.cast::<f64>() - area_centroid.coords).norm())
            .fold(0.0f64, f64::max);
        let solid = volume6 > 1e-6 * scale.powi(3) * 6.0;
        let center_of_mass = if solid {
            Point3::from(moment / volume6)
        } else {
            area_centroid
        };
        let max_radius = mesh
            .vertices()
            .iter()
            .map(|p| (p.coords.cast::<f64>() - center_of_mass.coords).norm())
            .fold(0.0f64, f64::max);
        Ok(ObjectForQuality {
            mesh: mesh.clone(),
            trimesh,
            center_of_mass,
            max_radius,
            outward_normals_trusted: solid,
        })
    }

    /// The mesh as given.
    pub fn mesh(&self) -> &TriangleMesh {
        &self.mesh
    }

    /// parry's copy of the mesh, with its BVH.
    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    /// Centre of mass (uniform density), metres, object frame.
    pub fn center_of_mass(&self) -> Point3<f64> {
        self.center_of_mass
    }

    /// Largest distance from the centre of mass to a vertex, metres.
    pub fn max_radius(&self) -> f64 {
        self.max_radius
    }

    /// Whether the mesh encloses a positive volume, so its counter-clockwise
    /// triangle normals point outwards.
    pub fn outward_normals_trusted(&self) -> bool {
        self.outward_normals_trusted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cloud::procedural::{BoxParams, ObjectParams, generate_with};

    #[test]
    fn box_centre_of_mass_and_radius_are_analytic() {
        let mesh = generate_with(&ObjectParams::Box(BoxParams {
            size_x: 0.1,
            size_y: 0.06,
            size_z: 0.2,
        }))
        .unwrap();
        let o = ObjectForQuality::new(&mesh).unwrap();
        assert!((o.center_of_mass() - Point3::new(0.0, 0.0, 0.1)).norm() < 1e-6);
        let r = (0.05f64.powi(2) + 0.03f64.powi(2) + 0.1f64.powi(2)).sqrt();
        assert!((o.max_radius() - r).abs() < 1e-6);
        assert!(o.outward_normals_trusted());
    }

    #[test]
    fn empty_mesh_is_refused() {
        let e = ObjectForQuality::new(&TriangleMesh::default()).unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
    }
}
