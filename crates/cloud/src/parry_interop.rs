//! Conversions between this crate's nalgebra types and parry3d's.
//!
//! parry3d 0.31 moved from nalgebra to glam (through `glamx`): its points and
//! vectors are `parry3d::math::Vector` (= glam `Vec3`, f32 with the default
//! features). These helpers convert one point or vector at a time, and whole meshes
//! to and from `parry3d::shape::TriMesh`, for collision queries, ray casts and mass
//! properties. Units are unchanged (metres both sides).

use nalgebra::{Point3, Vector3};
use parry3d::math::Vector as ParryVector;
use parry3d::shape::{TriMesh, TriMeshBuilderError};

use crate::error::{CloudError, Result};
use crate::mesh::TriangleMesh;

/// A nalgebra point as a parry (glam) vector.
pub fn point_to_parry(p: &Point3<f32>) -> ParryVector {
    ParryVector::new(p.x, p.y, p.z)
}

/// A parry (glam) vector as a nalgebra point.
pub fn point_from_parry(v: ParryVector) -> Point3<f32> {
    Point3::new(v.x, v.y, v.z)
}

/// A nalgebra vector as a parry (glam) vector.
pub fn vector_to_parry(v: &Vector3<f32>) -> ParryVector {
    ParryVector::new(v.x, v.y, v.z)
}

/// A parry (glam) vector as a nalgebra vector.
pub fn vector_from_parry(v: ParryVector) -> Vector3<f32> {
    Vector3::new(v.x, v.y, v.z)
}

impl TriangleMesh {
    /// The same mesh as a parry `TriMesh` (vertices and triangles copied as they
    /// are; no merging or topology checks).
    ///
    /// Errors: the mesh has no triangles (parry requires at least one).
    pub fn to_parry_trimesh(&self) -> Result<TriMesh> {
        let vertices = self.vertices().iter().map(point_to_parry).collect();
        TriMesh::new(vertices, self.triangles().to_vec()).map_err(|e| match e {
            TriMeshBuilderError::EmptyIndices => CloudError::Empty {
                operation: "to_parry_trimesh",
            },
            other => CloudError::invalid("mesh", format!("parry rejected the mesh: {other}")),
        })
    }
}

/// A parry `TriMesh` as a [`TriangleMesh`].
///
/// Errors: a non-finite vertex or an out-of-range index (parry does not check).
pub fn from_parry_trimesh(mesh: &TriMesh) -> Result<TriangleMesh> {
    let vertices = mesh
        .vertices()
        .iter()
        .copied()
        .map(point_from_parry)
        .collect();
    TriangleMesh::new(vertices, mesh.indices().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_mesh_is_a_typed_error() {
        assert!(matches!(
            TriangleMesh::default().to_parry_trimesh(),
            Err(CloudError::Empty { .. })
        ));
    }

    #[test]
    fn point_helpers_round_trip() {
        let p = Point3::new(1.5, -2.0, 3.25);
        assert_eq!(point_from_parry(point_to_parry(&p)), p);
        let v = Vector3::new(-0.5, 0.0, 7.0);
        assert_eq!(vector_from_parry(vector_to_parry(&v)), v);
    }
}
