//! Writing a BOP scene directory: the JSON files (image ids in numeric order,
//! floats in shortest round-trip form) and the depth / `mask_visib` PNGs, each
//! file atomically.

use std::collections::BTreeMap;
use std::path::Path;

use cloud::io::write_file_atomically;
use serde::Serialize;

use super::{
    BopFrame, MM_PER_M, SCENE_CAMERA, SCENE_GT, SCENE_GT_INFO, depth_path, mask_visib_path,
};
use crate::error::{DatasetError, Result};
use crate::ycb::{PoseMatrix, write_u8_png, write_u16_png};

#[derive(Serialize)]
struct CameraEntry {
    #[serde(rename = "cam_K")]
    cam_k: [f64; 9],
    depth_scale: f64,
    #[serde(rename = "cam_R_w2c", skip_serializing_if = "Option::is_none")]
    cam_r_w2c: Option<[f64; 9]>,
    #[serde(rename = "cam_t_w2c", skip_serializing_if = "Option::is_none")]
    cam_t_w2c: Option<[f64; 3]>,
}

#[derive(Serialize)]
struct GtEntry {
    #[serde(rename = "cam_R_m2c")]
    cam_r_m2c: [f64; 9],
    cam_t_m2c: [f64; 3],
    obj_id: u32,
}

#[derive(Serialize)]
struct GtInfoEntry {
    bbox_obj: [i64; 4],
    bbox_visib: [i64; 4],
    px_count_all: u64,
    px_count_valid: u64,
    px_count_visib: u64,
    visib_fract: f64,
}

/// Row-major R and t in mm of a pose in metres.
fn to_bop(m: &PoseMatrix) -> ([f64; 9], [f64; 3]) {
    let mut r = [0.0; 9];
    let mut t = [0.0; 3];
    for i in 0..3 {
        r[3 * i..3 * i + 3].copy_from_slice(&m[i][..3]);
        t[i] = m[i][3] * MM_PER_M;
    }
    (r, t)
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let json = serde_json::to_vec_pretty(value)
        .map_err(|e| DatasetError::invalid("BOP JSON", e.to_string()))?;
    write_file_atomically(path, |out| out.write_all(&json))?;
    Ok(())
}

/// Writes `frames` as the BOP scene `scene_dir` (created if needed):
/// `scene_camera.json`, `scene_gt.json`, `depth/`, and `mask_visib/` and
/// `scene_gt_info.json` when every instance of every frame has a mask / an
/// info. A mix of instances with and without masks (or infos) is refused, as
/// is a mask whose size differs from its depth image or a repeated image id.
pub fn write_scene(scene_dir: &Path, frames: &[BopFrame]) -> Result<()> {
    let all_instances = || frames.iter().flat_map(|f| &f.instances);
    let masks = all_instances().filter(|i| i.mask_visib.is_some()).count();
    let infos = all_instances().filter(|i| i.info.is_some()).count();
    let total = all_instances().count();
    if (masks != 0 && masks != total) || (infos != 0 && infos != total) {
        return Err(DatasetError::invalid(
            "frames",
            format!(
                "of {total} instances {masks} have a mask and {infos} an info: \
                 BOP needs all or none"
            ),
        ));
    }
    let mut cameras = BTreeMap::new();
    let mut gts = BTreeMap::new();
    let mut gt_infos = BTreeMap::new();
    for f in frames {
        let (cam_r_w2c, cam_t_w2c) = match &f.camera.camera_from_world {
            Some(m) => {
                let (r, t) = to_bop(m);
                (Some(r), Some(t))
            }
            None => (None, None),
        };
        let k = f.camera.cam_k;
        let entry = CameraEntry {
            cam_k: [
                k[0][0], k[0][1], k[0][2], k[1][0], k[1][1], k[1][2], k[2][0], k[2][1], k[2][2],
            ],
            depth_scale: f.camera.depth_scale,
            cam_r_w2c,
            cam_t_w2c,
        };
        if cameras.insert(f.image_id, entry).is_some() {
            return Err(DatasetError::invalid(
                "frames",
                format!("image id {} appears twice", f.image_id),
            ));
        }
        let list: Vec<GtEntry> = f
            .instances
            .iter()
            .map(|i| {
                let (r, t) = to_bop(&i.camera_from_object);
                GtEntry {
                    cam_r_m2c: r,
                    cam_t_m2c: t,
                    obj_id: i.obj_id,
                }
            })
            .collect();
        gts.insert(f.image_id, list);
        let info: Vec<GtInfoEntry> = f
            .instances
            .iter()
            .filter_map(|i| i.info.as_ref())
            .map(|i| GtInfoEntry {
                bbox_obj: i.bbox_obj,
                bbox_visib: i.bbox_visib,
                px_count_all: i.px_count_all,
                px_count_valid: i.px_count_valid,
                px_count_visib: i.px_count_visib,
                visib_fract: i.visib_fract,
            })
            .collect();
        gt_infos.insert(f.image_id, info);
    }
    let mkdir = |p: &Path| std::fs::create_dir_all(p).map_err(|e| DatasetError::io(p, e));
    mkdir(&scene_dir.join("depth"))?;
    if masks > 0 {
        mkdir(&scene_dir.join("mask_visib"))?;
    }
    for f in frames {
        write_u16_png(&depth_path(scene_dir, f.image_id), &f.depth)?;
        for (k, inst) in f.instances.iter().enumerate() {
            let Some(mask) = &inst.mask_visib else {
                continue;
            };
            let path = mask_visib_path(scene_dir, f.image_id, k);
            if (mask.width, mask.height) != (f.depth.width, f.depth.height) {
                return Err(DatasetError::bad_field(
                    &path,
                    "image size",
                    format!("{}×{} (as the depth image)", f.depth.width, f.depth.height),
                    format!("{}×{}", mask.width, mask.height),
                ));
            }
            write_u8_png(&path, mask)?;
        }
    }
    write_json(&scene_dir.join(SCENE_CAMERA), &cameras)?;
    write_json(&scene_dir.join(SCENE_GT), &gts)?;
    if infos > 0 {
        write_json(&scene_dir.join(SCENE_GT_INFO), &gt_infos)?;
    }
    Ok(())
}
