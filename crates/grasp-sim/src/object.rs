//! The object to grasp, as rapier will collide and weigh it.
//!
//! Built from a [`cloud::TriangleMesh`] in its own frame (metres). Its
//! collider is the mesh's convex hull when the mesh is convex (its volume
//! within [`CONVEX_VOLUME_RATIO`] of the hull's), else a V-HACD convex
//! decomposition (parry's), unless [`ObjectOptions::collision`] says which.
//! Mass, centre of mass and inertia come from that collider at a uniform
//! density, [`DEFAULT_OBJECT_DENSITY_KG_M3`] by default (the middle of
//! household objects: cardboard boxes of food ~300, plastic bottles of
//! liquid ~1000). In a trial the object stands on the table in its own
//! orientation (its frame's z up), its lowest point on the table top.
//!
//! Why this choice, measured (2026-12-23) on three YCB Google-16k meshes
//! with the parallel jaw and 12 grasps each built from the mesh's bounds
//! (side grasps from −x and −y at 30, 50 and 70 % of the height, top-down
//! grasps closing along x and along y at the centre and ±1 cm), passes
//! under [`crate::PassRule::Lifted`] (under the old 2 cm slip rule in
//! brackets):
//!
//! | mesh | convex hull | V-HACD 32 | V-HACD 64 | exact TriMesh |
//! |---|---|---|---|---|
//! | 005 tomato soup can | 6 (6) | 6 (6), 11 pieces | 6 (6), 13 pieces | 6 (6) |
//! | 004 sugar box | 6 (5) | 6 (6), 9 pieces | 6 (6), 6 pieces | 6 (6) |
//! | 006 mustard bottle | 9 (9) | 9 (6), 12 pieces | 8 (5), 10 pieces | 10 (9) |
//!
//! Judged by a lift that holds, the colliders agree within a grasp; the
//! wide gaps between hull and decomposition were the slip rule's (contact
//! patches of different sizes pivot differently, not drop). A dynamic
//! TriMesh collider works in rapier (parry gives a closed mesh's mass
//! properties, and finger boxes collide with it) but a trial took 30–60×
//! longer (0.3–0.75 s against 10–25 ms, dev build) for the same verdicts,
//! so it is not offered; the hull stays for convex meshes (one piece, the
//! exact shape up to the mesh's own facets) and V-HACD at 64 otherwise,
//! which keeps the mustard bottle's waist and the mug's handle.

use nalgebra::Point3;
use parry3d::math::{Pose, Vector};
use parry3d::shape::SharedShape;
use parry3d::transformation::vhacd::{VHACD, VHACDParameters};

use crate::error::{Result, SimError};

/// Default uniform object density, kg/m³.
pub const DEFAULT_OBJECT_DENSITY_KG_M3: f32 = 500.0;

/// Smallest bounding-box diagonal (m) of an object a hand can be tried on: a scan in
/// micrometres reads as a speck.
pub const MIN_OBJECT_DIAGONAL_M: f64 = 0.005;

/// Largest bounding-box diagonal (m) of an object a hand can be tried on: a scan in
/// millimetres reads as a kilometre-wide object.
pub const MAX_OBJECT_DIAGONAL_M: f64 = 2.0;

/// The diagonal of `mesh`'s bounding box, metres (0 for an empty mesh); callers check it
/// against [`MIN_OBJECT_DIAGONAL_M`]..=[`MAX_OBJECT_DIAGONAL_M`] before any trial.
pub fn object_diagonal_m(mesh: &cloud::TriangleMesh) -> f64 {
    mesh.aabb()
        .map_or(0.0, |(lo, hi)| f64::from((hi - lo).norm()))
}

/// A mesh whose enclosed volume is at least this fraction of its convex
/// hull's counts as convex.
pub const CONVEX_VOLUME_RATIO: f64 = 0.98;

/// Which collider to build for the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ObjectCollision {
    /// Convex hull for convex meshes, decomposition otherwise.
    Auto,
    /// Always the convex hull of the mesh.
    ConvexHull,
    /// V-HACD at this voxel resolution (parry's default is 64; 32 is faster).
    Decomposition {
        /// Voxel resolution.
        resolution: u32,
    },
}

/// How to turn a mesh into a [`SimObject`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectOptions {
    /// Density of the object, kg/m³.
    pub density_kg_m3: f32,
    /// Which collider to build.
    pub collision: ObjectCollision,
}

impl Default for ObjectOptions {
    fn default() -> Self {
        ObjectOptions {
            density_kg_m3: DEFAULT_OBJECT_DENSITY_KG_M3,
            collision: ObjectCollision::Auto,
        }
    }
}

/// An object ready for trials (object frame, metres, kilograms).
#[derive(Clone)]
pub struct SimObject {
    /// The collider in the object frame (a convex hull or a compound of them).
    pub shape: SharedShape,
    /// How many convex pieces the collider has.
    pub pieces: usize,
    /// Density used for the mass, kg/m³.
    pub density_kg_m3: f32,
    /// Mass of the collider's volume at that density, kilograms.
    pub mass_kg: f32,
    /// Centre of mass, object frame.
    pub center_of_mass: Point3<f32>,
    /// Axis-aligned bounds of the collider, object frame.
    pub aabb_min: Point3<f32>,
    /// Upper corner of those bounds; `aabb_min` is the lower.
    pub aabb_max: Point3<f32>,
}

impl std::fmt::Debug for SimObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimObject")
            .field("pieces", &self.pieces)
            .field("mass_kg", &self.mass_kg)
            .field("center_of_mass", &self.center_of_mass)
            .field("aabb_min", &self.aabb_min)
            .field("aabb_max", &self.aabb_max)
            .finish()
    }
}

impl SimObject {
    /// The object of `mesh` (see the module doc for the collider).
    pub fn from_mesh(mesh: &cloud::TriangleMesh, options: &ObjectOptions) -> Result<SimObject> {
        if mesh.triangles().is_empty() {
            return Err(SimError::InvalidObject("the mesh has no triangles".into()));
        }
        if !mesh
            .vertices()
            .iter()
            .all(|p| p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(SimError::InvalidObject("a vertex is not finite".into()));
        }
        let points: Vec<Vector> = mesh
            .vertices()
            .iter()
            .map(|p| Vector::new(p.x, p.y, p.z))
            .collect();
        let hull = SharedShape::convex_hull(&points).ok_or_else(|| {
            SimError::InvalidObject(format!(
                "the convex hull of its {} vertices is flat: the mesh has no volume",
                points.len()
            ))
        })?;
        let hull_volume = hull.mass_properties(1.0).mass() as f64;
        if !(hull_volume.is_finite() && hull_volume > 0.0) {
            return Err(SimError::InvalidObject(format!(
                "the convex hull of its {} vertices is flat: the mesh has no volume",
                points.len()
            )));
        }
        // A surface with holes encloses no definite volume, so neither the convexity test
        // nor the mass below would mean anything.
        let open = mesh.open_edges();
        if let Some(&[a, b]) = open.first() {
            let (pa, pb) = (mesh.vertices()[a as usize], mesh.vertices()[b as usize]);
            return Err(SimError::InvalidObject(format!(
                "the mesh is not watertight: {} edges belong to one triangle only, e.g. the \
                 edge between vertices {a} ({:.4}, {:.4}, {:.4}) and {b} ({:.4}, {:.4}, {:.4}) m; \
                 a simulated object needs a closed surface",
                open.len(),
                pa.x,
                pa.y,
                pa.z,
                pb.x,
                pb.y,
                pb.z
            )));
        }
        let collision = match options.collision {
            ObjectCollision::Auto => {
                if mesh.signed_volume().abs() >= CONVEX_VOLUME_RATIO * hull_volume {
                    ObjectCollision::ConvexHull
                } else {
                    ObjectCollision::Decomposition { resolution: 64 }
                }
            }
            other => other,
        };
        let (shape, pieces) = match collision {
            ObjectCollision::Decomposition { resolution } => {
                decompose(&points, mesh.triangles(), resolution)?
            }
            _ => (hull, 1),
        };
        SimObject::from_shape(shape, pieces, options.density_kg_m3)
    }

    /// An object from a collider already built (object frame).
    pub fn from_shape(shape: SharedShape, pieces: usize, density_kg_m3: f32) -> Result<SimObject> {
        if !(density_kg_m3.is_finite() && density_kg_m3 > 0.0) {
            return Err(SimError::invalid(
                "density_kg_m3",
                format!("{density_kg_m3} is not a positive density"),
            ));
        }
        let props = shape.mass_properties(density_kg_m3);
        let mass_kg = props.mass();
        if !(mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(SimError::InvalidObject(format!(
                "its collider has no mass ({mass_kg} kg)"
            )));
        }
        let aabb = shape.compute_aabb(&Pose::IDENTITY);
        let c = props.local_com;
        Ok(SimObject {
            shape,
            pieces,
            density_kg_m3,
            mass_kg,
            center_of_mass: Point3::new(c.x, c.y, c.z),
            aabb_min: Point3::new(aabb.mins.x, aabb.mins.y, aabb.mins.z),
            aabb_max: Point3::new(aabb.maxs.x, aabb.maxs.y, aabb.maxs.z),
        })
    }
}

fn decompose(
    points: &[Vector],
    triangles: &[[u32; 3]],
    resolution: u32,
) -> Result<(SharedShape, usize)> {
    if resolution < 8 {
        return Err(SimError::invalid(
            "collision.resolution",
            format!("{resolution} voxels is too coarse (at least 8)"),
        ));
    }
    let params = VHACDParameters {
        resolution,
        ..VHACDParameters::default()
    };
    let decomposition = VHACD::decompose(&params, points, triangles, true);
    let parts: Vec<(Pose, SharedShape)> = decomposition
        .compute_exact_convex_hulls(points, triangles)
        .into_iter()
        .filter_map(|(v, i)| SharedShape::convex_mesh(v, &i))
        .map(|s| (Pose::IDENTITY, s))
        .collect();
    match parts.len() {
        0 => Err(SimError::InvalidObject(
            "the convex decomposition found no piece with volume".into(),
        )),
        1 => {
            let n = 1;
            let shape = parts.into_iter().next().map(|(_, s)| s);
            shape
                .map(|s| (s, n))
                .ok_or_else(|| SimError::InvalidObject("no convex piece".into()))
        }
        n => Ok((SharedShape::compound(parts), n)),
    }
}
