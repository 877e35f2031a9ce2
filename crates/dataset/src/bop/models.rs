//! BOP object models: `models/obj_XXXXXX.ply` meshes in millimetres and
//! `models/models_info.json` (per `obj_id`: `diameter`, `min_{x,y,z}`,
//! `size_{x,y,z}` in mm, optional symmetries, which are not interpreted).
//! Read into metres; written from metres (for fixtures).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cloud::TriangleMesh;
use cloud::io::{read_triangle_mesh, write_file_atomically, write_triangle_mesh};
use serde::Serialize;

use super::MM_PER_M;
use super::json::{Fields, image_map, read_json};
use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, sample_seed};
use crate::skips::{SkipPolicy, SkipRecord};

/// A model's `models_info.json` entry, converted to metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BopModelInfo {
    /// Largest distance between two model vertices, metres.
    pub diameter_m: f64,
    /// Corner of the axis-aligned bounding box, metres.
    pub min_m: [f64; 3],
    /// Extent of the bounding box, metres.
    pub size_m: [f64; 3],
}

/// `models/obj_XXXXXX.ply`.
pub fn model_path(models_dir: &Path, obj_id: u32) -> PathBuf {
    models_dir.join(format!("obj_{obj_id:06}.ply"))
}

/// Reads `models_dir/models_info.json` (keys are `obj_id`s).
pub fn read_models_info(models_dir: &Path) -> Result<BTreeMap<u32, BopModelInfo>> {
    let path = models_dir.join("models_info.json");
    let root = read_json(&path)?;
    let mut out = BTreeMap::new();
    for (id, v) in image_map(&path, &root)? {
        let f = Fields::new(&path, format!("\"{id}\""), v)?;
        let mm = |k: &str| -> Result<f64> { Ok(f.f64(k)? / MM_PER_M) };
        out.insert(
            id,
            BopModelInfo {
                diameter_m: mm("diameter")?,
                min_m: [mm("min_x")?, mm("min_y")?, mm("min_z")?],
                size_m: [mm("size_x")?, mm("size_y")?, mm("size_z")?],
            },
        );
    }
    Ok(out)
}

/// Reads `obj_XXXXXX.ply`, scaled from millimetres to metres.
pub fn read_bop_model(models_dir: &Path, obj_id: u32) -> Result<TriangleMesh> {
    let mut mesh = read_triangle_mesh(&model_path(models_dir, obj_id))?;
    mesh.scale((1.0 / MM_PER_M) as f32);
    Ok(mesh)
}

/// The ground truths of the models listed in `models_info.json` (class index
/// = `obj_id`, name `obj_XXXXXX`): `points` FPS points of uniform surface
/// samples of each mesh, seeded from `seed` and the `obj_id`. Any model that
/// fails to load is the error; see [`load_bop_models_skipping`].
pub fn load_bop_models(
    models_dir: &Path,
    points: usize,
    seed: u64,
) -> Result<(ModelLibrary, BTreeMap<u32, BopModelInfo>)> {
    load_bop_models_skipping(
        models_dir,
        points,
        seed,
        SkipPolicy::Strict,
        &mut Vec::new(),
    )
}

/// [`load_bop_models`], but under [`SkipPolicy::Skip`] a model whose
/// `obj_XXXXXX.ply` is missing or fails to load is left out of the library
/// and recorded in `skips` (its instances then yield no pair). An unreadable
/// `models_info.json` is always the error: without it no model is known.
pub fn load_bop_models_skipping(
    models_dir: &Path,
    points: usize,
    seed: u64,
    policy: SkipPolicy,
    skips: &mut Vec<SkipRecord>,
) -> Result<(ModelLibrary, BTreeMap<u32, BopModelInfo>)> {
    let info = read_models_info(models_dir)?;
    let mut library = ModelLibrary::new();
    for &obj_id in info.keys() {
        let loaded = read_bop_model(models_dir, obj_id).and_then(|mesh| {
            library.insert_mesh(
                obj_id,
                &format!("obj_{obj_id:06}"),
                &mesh,
                points,
                sample_seed(seed, "bop_model", 0, obj_id),
            )
        });
        if let Err(e) = loaded {
            if policy == SkipPolicy::Strict {
                return Err(e);
            }
            skips.push(SkipRecord::of_model_error(
                &e,
                &model_path(models_dir, obj_id),
            ));
        }
    }
    Ok((library, info))
}

#[derive(Serialize)]
struct InfoEntry {
    diameter: f64,
    min_x: f64,
    min_y: f64,
    min_z: f64,
    size_x: f64,
    size_y: f64,
    size_z: f64,
}

/// Writes meshes given in metres as `models_dir/obj_XXXXXX.ply` (mm, binary
/// PLY) plus `models_info.json`. The diameter is the exact largest vertex
/// distance (brute force, O(n²): meant for fixtures and small models).
pub fn write_bop_models(models_dir: &Path, models: &[(u32, &TriangleMesh)]) -> Result<()> {
    std::fs::create_dir_all(models_dir).map_err(|e| DatasetError::io(models_dir, e))?;
    let mut info = BTreeMap::new();
    for &(obj_id, mesh) in models {
        let (lo, hi) = mesh.aabb().ok_or_else(|| {
            DatasetError::invalid("models", format!("model {obj_id} has no vertices"))
        })?;
        let v = mesh.vertices();
        let mut d2 = 0.0f64;
        for (i, a) in v.iter().enumerate() {
            for b in &v[i + 1..] {
                d2 = d2.max((a - b).cast::<f64>().norm_squared());
            }
        }
        let mm = |x: f32| x as f64 * MM_PER_M;
        info.insert(
            obj_id,
            InfoEntry {
                diameter: d2.sqrt() * MM_PER_M,
                min_x: mm(lo.x),
                min_y: mm(lo.y),
                min_z: mm(lo.z),
                size_x: mm(hi.x - lo.x),
                size_y: mm(hi.y - lo.y),
                size_z: mm(hi.z - lo.z),
            },
        );
        let mut scaled = mesh.clone();
        scaled.scale(MM_PER_M as f32);
        write_triangle_mesh(&model_path(models_dir, obj_id), &scaled)?;
    }
    let json = serde_json::to_vec_pretty(&info)
        .map_err(|e| DatasetError::invalid("models_info", e.to_string()))?;
    write_file_atomically(&models_dir.join("models_info.json"), |out| {
        out.write_all(&json)
    })?;
    Ok(())
}
