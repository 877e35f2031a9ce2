//! The catalogue of objects a synthetic scene draws from: the procedural
//! families ([`ObjectCatalog::procedural`]) or mesh models read from a
//! directory ([`ObjectCatalog::load_dir`]).
//!
//! A models directory holds one subdirectory per object, named after it
//! (e.g. YCB's `002_master_chef_can/`). Its render mesh is
//! `textured.obj` when present, else the first `*.obj`, `*.ply` or `*.stl`
//! in name order (read by [`cloud::io::read_triangle_mesh`]; metres, any
//! origin: YCB's Google 16k scans have theirs near the base, not at the
//! centre). Its collision shape for settling is the convex decomposition in
//! `textured_vhacd.stl` (or `collision.stl`) when present (one convex hull per
//! piece, the pieces found where the triangles written so far close up, as
//! V-HACD writes them one after another), else the convex hull of the render
//! mesh. Rapier computes mass and centre of mass from that
//! shape, so the object's own frame may be anywhere. A render mesh whose
//! largest bounding-box side is over 2 m or under 5 mm is refused as a model
//! in the wrong unit ([`MAX_MODEL_EXTENT_M`], [`MIN_MODEL_EXTENT_M`]); a
//! build skips it and records it in the manifest's `skipped`.
//!
//! Class index = 1 + the subdirectory's position among all subdirectories of
//! the models directory sorted by name (YCB-Video's `classes.txt` is in name
//! order too, so for a directory holding all 21 YCB-Video objects the indices
//! agree with YCB-Video's). Indices are assigned before any subdirectory is
//! skipped or filtered out, so they stay the same for every subset.
//! Procedural family `f` has index `1 + position in ProceduralObject::ALL`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cloud::TriangleMesh;
use cloud::parry_interop::point_to_parry;
use cloud::procedural::ProceduralObject;
use parry3d::math::{Pose, Vector};
use parry3d::shape::SharedShape;

use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, sample_seed};

/// Render mesh file preferred in an object directory.
pub const PREFERRED_MESH: &str = "textured.obj";
/// The largest side of a model's bounding box that reads as metres: a table-top
/// object over 2 m across is a scan in millimetres or centimetres.
pub const MAX_MODEL_EXTENT_M: f32 = 2.0;
/// The smallest: under 5 mm across, a YCB-sized object was read from metres it
/// was not in (or is too small to give a depth camera any points).
pub const MIN_MODEL_EXTENT_M: f32 = 0.005;
/// Convex decomposition used for collision when present (YCB's V-HACD file).
pub const COLLISION_MESH: &str = "textured_vhacd.stl";
/// The same for the simplified scans this repository ships (`datasets/ycb-val`), read when
/// [`COLLISION_MESH`] is absent.
pub const SIMPLIFIED_COLLISION_MESH: &str = "collision.stl";

/// A mesh model: render mesh and collision shape, both in the object frame.
#[derive(Debug, Clone)]
pub struct MeshModel {
    /// The render mesh's file.
    pub mesh_path: PathBuf,
    /// The render mesh, object frame, metres.
    pub mesh: Arc<TriangleMesh>,
    /// Convex hull(s) for rigid-body settling.
    pub collider: SharedShape,
    /// Holes and pinches in the render mesh (a scan that is not closed).
    pub defects: SurfaceDefects,
}

/// Edges of a triangle mesh that a closed surface does not have.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SurfaceDefects {
    /// Edges of one triangle only: the rims of holes (an open scan).
    pub boundary_edges: usize,
    /// Edges of three or more triangles (non-manifold).
    pub non_manifold_edges: usize,
}

impl SurfaceDefects {
    /// Counts the edges of `triangles` (by vertex index) by how many triangles share them.
    pub fn of(triangles: &[[u32; 3]]) -> SurfaceDefects {
        let mut uses: std::collections::HashMap<(u32, u32), u32> = Default::default();
        for t in triangles {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        SurfaceDefects {
            boundary_edges: uses.values().filter(|&&n| n == 1).count(),
            non_manifold_edges: uses.values().filter(|&&n| n > 2).count(),
        }
    }

    /// Whether the surface is closed and manifold.
    pub fn is_closed(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0
    }
}

/// Where a catalogue entry's geometry comes from.
#[derive(Debug, Clone)]
pub enum ObjectSource {
    /// A procedural family; each scene draws a new shape seed.
    Procedural(ProceduralObject),
    /// A fixed mesh model.
    Mesh(Arc<MeshModel>),
}

/// One object that scenes may contain.
#[derive(Debug, Clone)]
pub struct CatalogEntry {
    /// Object name (the model's name in samples).
    pub name: String,
    /// Label value and meta `cls_indexes` entry (≥ 1, at most 255).
    pub class_index: u32,
    /// Where its mesh comes from.
    pub source: ObjectSource,
}

/// The objects scenes draw from, each at most once per scene.
#[derive(Debug, Clone)]
pub struct ObjectCatalog {
    entries: Vec<CatalogEntry>,
}

/// The collision shape of `mesh`: its convex hull.
pub fn convex_hull_collider(mesh: &TriangleMesh, path: &Path) -> Result<SharedShape> {
    let points: Vec<_> = mesh.vertices().iter().map(point_to_parry).collect();
    clean_convex_hull(&points).ok_or_else(|| {
        DatasetError::bad_field(
            path,
            "vertices",
            "a mesh with volume (its convex hull is used for collision)",
            format!("{} vertices with a degenerate hull", points.len()),
        )
    })
}

/// Normals closer than this (1 − cos) count as one plane, as parry merges
/// coplanar hull triangles into one polygonal face.
const COPLANAR_EPS: f32 = 3.4e-4;

/// The convex hull of `points` without the hull vertices that lie inside a
/// flat face (e.g. the centre of a lathed object's base disc): they add
/// nothing to the shape, and parry would keep them inside the merged
/// polygonal face. Returns `None` for a degenerate (flat) hull.
fn clean_convex_hull(points: &[Vector]) -> Option<SharedShape> {
    let (vertices, triangles) = parry3d::transformation::try_convex_hull(points).ok()?;
    let normals: Vec<Option<Vector>> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            (b - a).cross(c - a).try_normalize()
        })
        .collect();
    let mut first: Vec<Option<Vector>> = vec![None; vertices.len()];
    let mut flat = vec![true; vertices.len()];
    for (t, n) in triangles.iter().zip(&normals) {
        for &i in t {
            let i = i as usize;
            match (n, first[i]) {
                (None, _) => flat[i] = false,
                (Some(n), None) => first[i] = Some(*n),
                (Some(n), Some(f)) => {
                    if n.dot(f) < 1.0 - COPLANAR_EPS {
                        flat[i] = false;
                    }
                }
            }
        }
    }
    let kept: Vec<Vector> = vertices
        .iter()
        .zip(&flat)
        .zip(&first)
        .filter(|((_, f), n)| !**f || n.is_none())
        .map(|((v, _), _)| *v)
        .collect();
    SharedShape::convex_hull(&kept)
}

/// One convex hull per piece of a convex decomposition, as a compound.
///
/// V-HACD writes its pieces one after another, each a closed surface, and they touch: pieces
/// share vertices (the STL reader merges identical ones) and even edges, so grouping by
/// connectivity fuses them (a hammer's 54 pieces into one hull, a cup's 64 into a solid
/// block). A piece therefore ends where the triangles read so far close up: every edge used
/// by exactly two of them ([`closed_pieces`]). Triangles after the last closed piece (a file
/// not written piece by piece) are grouped by shared vertices instead.
fn decomposition_collider(mesh: &TriangleMesh, path: &Path) -> Result<SharedShape> {
    let (mut groups, rest) = closed_pieces(mesh.triangles());
    groups.extend(vertex_components(&mesh.triangles()[rest..]));
    let mut parts: Vec<(Pose, SharedShape)> = groups
        .iter()
        .filter_map(|vertices| {
            let pts: Vec<Vector> = vertices
                .iter()
                .map(|&i| point_to_parry(&mesh.vertices()[i as usize]))
                .collect();
            clean_convex_hull(&pts)
        })
        .map(|s| (Pose::IDENTITY, s))
        .collect();
    if parts.len() > 1 {
        return Ok(SharedShape::compound(parts));
    }
    parts.pop().map(|(_, s)| s).ok_or_else(|| {
        DatasetError::bad_field(
            path,
            "convex pieces",
            "at least one piece with volume",
            "none",
        )
    })
}

/// The vertex sets of the consecutive runs of `triangles` that each form a closed surface
/// (every edge in two of the run's triangles), and where the unclosed remainder begins.
pub fn closed_pieces(triangles: &[[u32; 3]]) -> (Vec<Vec<u32>>, usize) {
    let mut pieces = Vec::new();
    let mut open: std::collections::HashSet<(u32, u32)> = Default::default();
    let mut start = 0;
    for (k, t) in triangles.iter().enumerate() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let edge = (a.min(b), a.max(b));
            if !open.remove(&edge) {
                open.insert(edge);
            }
        }
        if open.is_empty() {
            let mut vertices: Vec<u32> = triangles[start..=k].iter().flatten().copied().collect();
            vertices.sort_unstable();
            vertices.dedup();
            pieces.push(vertices);
            start = k + 1;
        }
    }
    (pieces, start)
}

/// The vertex sets of the components of `triangles` joined by shared vertices.
fn vertex_components(triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut parent: std::collections::BTreeMap<u32, u32> = Default::default();
    fn root(parent: &mut std::collections::BTreeMap<u32, u32>, mut i: u32) -> u32 {
        loop {
            let p = *parent.entry(i).or_insert(i);
            if p == i {
                return i;
            }
            let grand = *parent.entry(p).or_insert(p);
            parent.insert(i, grand);
            i = grand;
        }
    }
    for t in triangles {
        let a = root(&mut parent, t[0]);
        for &v in &t[1..] {
            let b = root(&mut parent, v);
            parent.insert(b, a);
        }
    }
    let mut groups: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    let vertices: Vec<u32> = parent.keys().copied().collect();
    for v in vertices {
        let r = root(&mut parent, v);
        groups.entry(r).or_default().push(v);
    }
    groups.into_values().collect()
}

/// Refuses a mesh whose bounding box's largest side is outside
/// [`MIN_MODEL_EXTENT_M`]..=[`MAX_MODEL_EXTENT_M`]: a scan in the wrong unit would give
/// pairs of a 100 m or a 0.1 mm object, each silently broken.
fn check_extent(mesh: &TriangleMesh, path: &Path) -> Result<()> {
    let (lo, hi) = mesh.vertices().iter().fold(
        ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
        |(mut lo, mut hi), p| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            (lo, hi)
        },
    );
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    if (MIN_MODEL_EXTENT_M..=MAX_MODEL_EXTENT_M).contains(&extent) {
        return Ok(());
    }
    let hint = if extent > MAX_MODEL_EXTENT_M {
        format!(
            "; in millimetres it would be {:.0} mm, in centimetres {:.1} cm: scale it to metres",
            extent, extent
        )
    } else {
        String::new()
    };
    Err(DatasetError::bad_field(
        path,
        "extent",
        format!(
            "a largest bounding-box side between {} mm and {} m (models are in metres)",
            MIN_MODEL_EXTENT_M * 1e3,
            MAX_MODEL_EXTENT_M
        ),
        format!("{extent} m{hint}"),
    ))
}

fn is_mesh_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "obj" | "ply" | "stl"))
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))? {
        paths.push(entry.map_err(|e| DatasetError::io(dir, e))?.path());
    }
    paths.sort();
    Ok(paths)
}

impl MeshModel {
    /// Loads the object in `object_dir` (see the module doc for which files).
    /// Errors name the file that is missing, unreadable or degenerate.
    pub fn load(object_dir: &Path) -> Result<MeshModel> {
        let preferred = object_dir.join(PREFERRED_MESH);
        let mesh_path = if preferred.is_file() {
            preferred
        } else {
            sorted_entries(object_dir)?
                .into_iter()
                .filter(|p| p.is_file() && is_mesh_file(p))
                .find(|p| {
                    let name = p.file_name().and_then(|n| n.to_str());
                    name != Some(COLLISION_MESH) && name != Some(SIMPLIFIED_COLLISION_MESH)
                })
                .ok_or_else(|| DatasetError::MissingField {
                    path: object_dir.to_path_buf(),
                    field: format!("{PREFERRED_MESH} or a *.obj/*.ply/*.stl mesh"),
                })?
        };
        let mesh = cloud::io::read_triangle_mesh(&mesh_path)?;
        if mesh.triangles().is_empty() {
            return Err(DatasetError::bad_field(
                &mesh_path,
                "faces",
                "at least one triangle",
                "none",
            ));
        }
        check_extent(&mesh, &mesh_path)?;
        let collision_path = [COLLISION_MESH, SIMPLIFIED_COLLISION_MESH]
            .map(|name| object_dir.join(name))
            .into_iter()
            .find(|p| p.is_file());
        let collider = if let Some(collision_path) = collision_path {
            let pieces = cloud::io::read_triangle_mesh(&collision_path)?;
            decomposition_collider(&pieces, &collision_path)?
        } else {
            convex_hull_collider(&mesh, &mesh_path)?
        };
        Ok(MeshModel {
            defects: SurfaceDefects::of(mesh.triangles()),
            mesh_path,
            mesh: Arc::new(mesh),
            collider,
        })
    }
}

impl ObjectCatalog {
    /// The eight procedural families.
    pub fn procedural() -> Self {
        ObjectCatalog {
            entries: ProceduralObject::ALL
                .iter()
                .enumerate()
                .map(|(i, &f)| CatalogEntry {
                    name: f.name().to_string(),
                    class_index: i as u32 + 1,
                    source: ObjectSource::Procedural(f),
                })
                .collect(),
        }
    }

    /// Loads every object subdirectory of `dir`; the first mesh that fails
    /// to load is the error (it names the file).
    pub fn load_dir(dir: &Path) -> Result<Self> {
        let (catalog, failures) = Self::load_dir_with(dir, true)?;
        match failures.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(catalog),
        }
    }

    /// Loads the object subdirectories of `dir` that load, and returns the
    /// errors of those that do not (for a caller that skips and reports
    /// them). Errors when `dir` cannot be read or no object loads.
    pub fn load_dir_skipping_failures(dir: &Path) -> Result<(Self, Vec<DatasetError>)> {
        let (catalog, failures) = Self::load_dir_with(dir, false)?;
        if catalog.entries.is_empty() {
            return Err(failures
                .into_iter()
                .next()
                .unwrap_or_else(|| no_objects(dir)));
        }
        Ok((catalog, failures))
    }

    fn load_dir_with(dir: &Path, stop_at_failure: bool) -> Result<(Self, Vec<DatasetError>)> {
        let subdirs: Vec<PathBuf> = sorted_entries(dir)?
            .into_iter()
            .filter(|p| p.is_dir())
            .collect();
        if subdirs.len() > u8::MAX as usize {
            return Err(DatasetError::bad_field(
                dir,
                "object directories",
                "at most 255 (labels are 8-bit)",
                subdirs.len().to_string(),
            ));
        }
        let mut entries = Vec::new();
        let mut failures = Vec::new();
        for (i, sub) in subdirs.iter().enumerate() {
            let name = sub
                .file_name()
                .and_then(|n| n.to_str())
                .ok_or_else(|| {
                    DatasetError::bad_field(sub, "directory name", "UTF-8", "other bytes")
                })?
                .to_string();
            match MeshModel::load(sub) {
                Ok(model) => entries.push(CatalogEntry {
                    name,
                    class_index: i as u32 + 1,
                    source: ObjectSource::Mesh(Arc::new(model)),
                }),
                Err(e) => {
                    failures.push(e);
                    if stop_at_failure {
                        break;
                    }
                }
            }
        }
        if entries.is_empty() && failures.is_empty() {
            return Err(no_objects(dir));
        }
        Ok((ObjectCatalog { entries }, failures))
    }

    /// The entries named in `names` (in catalogue order); an unknown name is
    /// an error listing the known ones.
    pub fn select(&self, names: &[String]) -> Result<Self> {
        for n in names {
            if !self.entries.iter().any(|e| &e.name == n) {
                let known: Vec<&str> = self.entries.iter().map(|e| e.name.as_str()).collect();
                return Err(DatasetError::invalid(
                    "objects",
                    format!("{n:?} is not one of {}", known.join(", ")),
                ));
            }
        }
        Ok(ObjectCatalog {
            entries: self
                .entries
                .iter()
                .filter(|e| names.contains(&e.name))
                .cloned()
                .collect(),
        })
    }

    /// The objects, in catalogue order.
    pub fn entries(&self) -> &[CatalogEntry] {
        &self.entries
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the catalogue holds no object.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Ground truth of every mesh entry, computed once for all scenes
    /// ([`ModelLibrary::insert_mesh`] with a seed derived from `seed` and the
    /// class index). Procedural entries are absent: their shape changes per
    /// scene.
    pub fn model_library(&self, points: usize, seed: u64) -> Result<ModelLibrary> {
        let mut library = ModelLibrary::new();
        for e in &self.entries {
            if let ObjectSource::Mesh(model) = &e.source {
                library.insert_mesh(
                    e.class_index,
                    &e.name,
                    &model.mesh,
                    points,
                    model_seed(seed, e.class_index),
                )?;
            }
        }
        Ok(library)
    }
}

/// Seed of mesh model `class_index`'s ground-truth surface sampling.
pub fn model_seed(seed: u64, class_index: u32) -> u64 {
    sample_seed(seed, "model", 0, class_index)
}

fn no_objects(dir: &Path) -> DatasetError {
    DatasetError::MissingField {
        path: dir.to_path_buf(),
        field: "object subdirectories with a mesh".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tetrahedron's four faces on vertices `v`.
    fn tetra(v: [u32; 4]) -> Vec<[u32; 3]> {
        let [a, b, c, d] = v;
        vec![[a, b, c], [a, d, b], [b, d, c], [c, d, a]]
    }

    #[test]
    fn touching_pieces_stay_apart_and_an_open_tail_falls_back_to_connectivity() {
        // Two tetrahedra sharing the edge (1, 2), a third sharing vertex 5 with the second:
        // connectivity would fuse all three.
        let mut triangles = tetra([0, 1, 2, 3]);
        triangles.extend(tetra([1, 2, 4, 5]));
        triangles.extend(tetra([5, 6, 7, 8]));
        let (pieces, rest) = closed_pieces(&triangles);
        assert_eq!(rest, triangles.len());
        assert_eq!(
            pieces,
            vec![vec![0, 1, 2, 3], vec![1, 2, 4, 5], vec![5, 6, 7, 8]]
        );
        assert_eq!(vertex_components(&triangles).len(), 1);
        // A surface that never closes is left to the fallback.
        let open = vec![[0, 1, 2], [0, 2, 3]];
        let (pieces, rest) = closed_pieces(&open);
        assert!(pieces.is_empty());
        assert_eq!(rest, 0);
        assert_eq!(vertex_components(&open), vec![vec![0, 1, 2, 3]]);
    }
}
