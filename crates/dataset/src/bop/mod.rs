//! The BOP layout (<https://github.com/thodan/bop_toolkit/blob/master/docs/bop_datasets_format.md>),
//! scene-wise: per scene directory
//!
//! - `scene_camera.json`: per image id `cam_K` (3×3 row-major, pixels),
//!   `depth_scale` (depth PNG value × `depth_scale` = **millimetres**) and,
//!   optionally, `cam_R_w2c` / `cam_t_w2c` (world → camera, t in mm);
//! - `scene_gt.json`: per image id a list of `{obj_id, cam_R_m2c, cam_t_m2c}`
//!   (model → camera; R row-major, t in mm);
//! - `scene_gt_info.json` (optional): per instance `bbox_obj`, `bbox_visib`
//!   (`[x, y, w, h]` pixels), `px_count_{all,valid,visib}`, `visib_fract`;
//! - `depth/XXXXXX.png` (16-bit), `mask_visib/XXXXXX_YYYYYY.png` (8-bit,
//!   non-zero = visible; `YYYYYY` = the instance's index in scene_gt's list).
//!   `rgb/`, `gray/` and the amodal `mask/` are not read (shape completion
//!   needs none of them).
//!
//! Models live in `models/obj_XXXXXX.ply` (millimetres) with
//! `models_info.json` ([`models`]).
//!
//! Everything is converted on reading to the crate's conventions: metres,
//! OpenCV camera frame (BOP's too), poses as `camera_from_object` `[R | t]`
//! matrices ([`PoseMatrix`]). Unlike YCB-Video, a BOP frame may hold several
//! instances of one object; they are kept apart by their index in
//! `scene_gt.json`. [`convert`] turns a frame into the inputs of
//! [`crate::pairs::extract_pairs`].
//!
//! [`write_scene`] writes the same layout (for fixtures and for exporting
//! synthetic scenes); reading back what it wrote gives the same frames, with
//! translations exact up to the m → mm → m rounding (≤ 1 ulp).

pub mod convert;
mod json;
pub mod models;
mod write;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cloud::camera::PinholeCamera;
use serde_json::Value;

use crate::error::{DatasetError, Result};
use crate::ycb::{GrayImage, PoseMatrix, pose_to_isometry, read_u8_png, read_u16_png};
use json::{Fields, image_map, read_json};

pub use convert::{BopExtraction, BopPairSample, BopSkip, InstanceLabels, extract_bop_pairs};
pub use models::{
    BopModelInfo, load_bop_models, load_bop_models_skipping, read_models_info, write_bop_models,
};
pub use write::write_scene;

/// Millimetres per metre: BOP stores lengths in mm, this crate in metres.
pub const MM_PER_M: f64 = 1000.0;

/// One image's camera (`scene_camera.json` entry), converted to metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BopCamera {
    /// Row-major 3×3 camera matrix, pixels.
    pub cam_k: [[f64; 3]; 3],
    /// Millimetres per depth PNG unit, as in the file (BOP's `depth_scale`).
    pub depth_scale: f64,
    /// `camera_from_world` (BOP's `cam_R_w2c`, `cam_t_w2c`), metres; absent in
    /// many datasets.
    pub camera_from_world: Option<PoseMatrix>,
}

impl BopCamera {
    /// Depth PNG units per metre (YCB-Video's `factor_depth`).
    pub fn factor_depth(&self) -> f64 {
        MM_PER_M / self.depth_scale
    }
}

/// One ground-truth instance (`scene_gt.json` entry), converted to metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BopGroundTruth {
    /// BOP object id (the model `obj_XXXXXX.ply`).
    pub obj_id: u32,
    /// `camera_from_object` (BOP's `cam_R_m2c`, `cam_t_m2c`), metres.
    pub camera_from_object: PoseMatrix,
}

/// One instance's `scene_gt_info.json` entry (pixel counts and boxes).
#[derive(Debug, Clone, PartialEq)]
pub struct BopGtInfo {
    /// `[x, y, width, height]` of the whole projected object, pixels.
    pub bbox_obj: [i64; 4],
    /// `[x, y, width, height]` of the visible part, pixels (−1s when invisible).
    pub bbox_visib: [i64; 4],
    /// Pixels of the whole projected object.
    pub px_count_all: u64,
    /// Pixels of the projection with a valid depth.
    pub px_count_valid: u64,
    /// Visible pixels of the object.
    pub px_count_visib: u64,
    /// `px_count_visib / px_count_all`.
    pub visib_fract: f64,
}

/// A scene directory's annotations (the JSON files; images are read per frame).
#[derive(Debug, Clone, PartialEq)]
pub struct BopScene {
    /// The scene directory.
    pub dir: PathBuf,
    /// `scene_camera.json`: the camera of each image id.
    pub cameras: BTreeMap<u32, BopCamera>,
    /// `scene_gt.json`: the instances of each image id.
    pub gt: BTreeMap<u32, Vec<BopGroundTruth>>,
    /// Parallel to `gt` when `scene_gt_info.json` exists.
    pub gt_info: Option<BTreeMap<u32, Vec<BopGtInfo>>>,
}

/// One ground-truth instance of a frame with its info and visible mask.
#[derive(Debug, Clone, PartialEq)]
pub struct BopInstance {
    /// BOP object id.
    pub obj_id: u32,
    /// `camera_from_object`, metres.
    pub camera_from_object: PoseMatrix,
    /// Its `scene_gt_info.json` entry, if the file exists.
    pub info: Option<BopGtInfo>,
    /// `mask_visib` image: non-zero = visible pixel of this instance.
    pub mask_visib: Option<GrayImage<u8>>,
}

/// One image of a scene: camera, raw depth and every annotated instance in
/// `scene_gt.json` order (so `instances[k]` is mask `XXXXXX_{k:06}`).
#[derive(Debug, Clone, PartialEq)]
pub struct BopFrame {
    /// Image id within the scene.
    pub image_id: u32,
    /// The image's `scene_camera.json` entry.
    pub camera: BopCamera,
    /// Raw depth PNG values; millimetres = value × `camera.depth_scale`.
    pub depth: GrayImage<u16>,
    /// Every annotated instance, in `scene_gt.json` order.
    pub instances: Vec<BopInstance>,
}

impl BopFrame {
    /// The camera: intrinsics from `cam_K`, size from the depth image.
    pub fn camera(&self) -> PinholeCamera {
        let k = &self.camera.cam_k;
        PinholeCamera {
            fx: k[0][0] as f32,
            fy: k[1][1] as f32,
            cx: k[0][2] as f32,
            cy: k[1][2] as f32,
            width: self.depth.width,
            height: self.depth.height,
        }
    }

    /// Depth at pixel `(u, v)` in metres ([`GrayImage::depth_m`] with the
    /// camera's [`factor_depth`](BopCamera::factor_depth), so the same value
    /// as the frame converted to the YCB-Video form), `None` outside the image
    /// or where the sensor returned nothing (value 0).
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f32> {
        self.depth.depth_m(u, v, self.camera.factor_depth())
    }
}

/// File names of the scene layout.
pub const SCENE_CAMERA: &str = "scene_camera.json";
/// Ground-truth poses of a scene.
pub const SCENE_GT: &str = "scene_gt.json";
/// Pixel counts and boxes of a scene's ground truth.
pub const SCENE_GT_INFO: &str = "scene_gt_info.json";

/// `depth/XXXXXX.png` of a scene directory.
pub fn depth_path(scene_dir: &Path, image_id: u32) -> PathBuf {
    scene_dir.join("depth").join(format!("{image_id:06}.png"))
}

/// `mask_visib/XXXXXX_YYYYYY.png` of a scene directory.
pub fn mask_visib_path(scene_dir: &Path, image_id: u32, gt_index: usize) -> PathBuf {
    scene_dir
        .join("mask_visib")
        .join(format!("{image_id:06}_{gt_index:06}.png"))
}

/// Scene directories (`NNNNNN` or any name) of a split directory such as
/// `ycbv/test`, those holding a `scene_gt.json`, in name order.
pub fn list_scenes(split_dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(split_dir).map_err(|e| DatasetError::io(split_dir, e))? {
        let entry = entry.map_err(|e| DatasetError::io(split_dir, e))?;
        let path = entry.path();
        if path.join(SCENE_GT).is_file() {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

/// `[R | t]` from BOP's row-major `R` and `t` in mm, checked to be rigid.
fn pose_from_bop(path: &Path, field: &str, r: [f64; 9], t_mm: [f64; 3]) -> Result<PoseMatrix> {
    let mut m = [[0.0; 4]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        row[..3].copy_from_slice(&r[3 * i..3 * i + 3]);
        row[3] = t_mm[i] / MM_PER_M;
    }
    if pose_to_isometry(&m).is_none() {
        return Err(DatasetError::bad_field(
            path,
            field,
            "a rotation matrix (orthonormal within 1e-4, determinant +1)",
            format!("{r:?}"),
        ));
    }
    Ok(m)
}

fn parse_camera(path: &Path, id: u32, v: &Value) -> Result<BopCamera> {
    let f = Fields::new(path, format!("\"{id}\""), v)?;
    let k = f.f64s::<9>("cam_K")?;
    let depth_scale = f.f64("depth_scale")?;
    if depth_scale <= 0.0 {
        return Err(DatasetError::bad_field(
            path,
            &format!("\"{id}\".depth_scale"),
            "a positive number (mm per depth unit)",
            depth_scale.to_string(),
        ));
    }
    let r = f.opt_f64s::<9>("cam_R_w2c")?;
    let t = f.opt_f64s::<3>("cam_t_w2c")?;
    let camera_from_world = match (r, t) {
        (Some(r), Some(t)) => Some(pose_from_bop(path, &format!("\"{id}\".cam_R_w2c"), r, t)?),
        (None, None) => None,
        (Some(_), None) => {
            return Err(DatasetError::MissingField {
                path: path.to_path_buf(),
                field: format!("\"{id}\".cam_t_w2c (cam_R_w2c is given)"),
            });
        }
        (None, Some(_)) => {
            return Err(DatasetError::MissingField {
                path: path.to_path_buf(),
                field: format!("\"{id}\".cam_R_w2c (cam_t_w2c is given)"),
            });
        }
    };
    Ok(BopCamera {
        cam_k: [[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]],
        depth_scale,
        camera_from_world,
    })
}

/// The list of image `id` of a per-instance file.
fn instance_list<'a>(path: &Path, id: u32, v: &'a Value) -> Result<&'a Vec<Value>> {
    v.as_array().ok_or_else(|| {
        DatasetError::bad_field(
            path,
            &format!("\"{id}\""),
            "a list of instances",
            json::kind(v),
        )
    })
}

fn parse_gt(path: &Path, id: u32, v: &Value) -> Result<Vec<BopGroundTruth>> {
    let mut out = Vec::new();
    for (k, inst) in instance_list(path, id, v)?.iter().enumerate() {
        let f = Fields::new(path, format!("\"{id}\"[{k}]"), inst)?;
        let obj_id = f.u32("obj_id")?;
        let r = f.f64s::<9>("cam_R_m2c")?;
        let t = f.f64s::<3>("cam_t_m2c")?;
        let camera_from_object = pose_from_bop(path, &format!("\"{id}\"[{k}].cam_R_m2c"), r, t)?;
        out.push(BopGroundTruth {
            obj_id,
            camera_from_object,
        });
    }
    Ok(out)
}

fn parse_gt_info(path: &Path, id: u32, v: &Value) -> Result<Vec<BopGtInfo>> {
    let mut out = Vec::new();
    for (k, inst) in instance_list(path, id, v)?.iter().enumerate() {
        let f = Fields::new(path, format!("\"{id}\"[{k}]"), inst)?;
        out.push(BopGtInfo {
            bbox_obj: f.i64s::<4>("bbox_obj")?,
            bbox_visib: f.i64s::<4>("bbox_visib")?,
            px_count_all: f.u64("px_count_all")?,
            px_count_valid: f.u64("px_count_valid")?,
            px_count_visib: f.u64("px_count_visib")?,
            visib_fract: f.f64("visib_fract")?,
        });
    }
    Ok(out)
}

impl BopScene {
    /// Reads and cross-checks a scene directory's JSON files: every image of
    /// `scene_gt.json` must have a camera, and `scene_gt_info.json` (when
    /// present) must list the same number of instances per image.
    pub fn open(scene_dir: &Path) -> Result<Self> {
        let camera_path = scene_dir.join(SCENE_CAMERA);
        let gt_path = scene_dir.join(SCENE_GT);
        let gt_root = read_json(&gt_path)?;
        let camera_root = read_json(&camera_path)?;
        let mut cameras = BTreeMap::new();
        for (id, v) in image_map(&camera_path, &camera_root)? {
            cameras.insert(id, parse_camera(&camera_path, id, v)?);
        }
        let mut gt = BTreeMap::new();
        for (id, v) in image_map(&gt_path, &gt_root)? {
            if !cameras.contains_key(&id) {
                return Err(DatasetError::MissingField {
                    path: camera_path,
                    field: format!("\"{id}\" (image {id} is annotated in {SCENE_GT})"),
                });
            }
            gt.insert(id, parse_gt(&gt_path, id, v)?);
        }
        let info_path = scene_dir.join(SCENE_GT_INFO);
        let gt_info = if info_path.exists() {
            let root = read_json(&info_path)?;
            let entries = image_map(&info_path, &root)?;
            let mut infos = BTreeMap::new();
            for (&id, instances) in &gt {
                let v = entries.get(&id).ok_or_else(|| DatasetError::MissingField {
                    path: info_path.clone(),
                    field: format!("\"{id}\" (image {id} is annotated in {SCENE_GT})"),
                })?;
                let list = parse_gt_info(&info_path, id, v)?;
                if list.len() != instances.len() {
                    return Err(DatasetError::bad_field(
                        &info_path,
                        &format!("\"{id}\""),
                        format!("{} instances (as {SCENE_GT})", instances.len()),
                        list.len().to_string(),
                    ));
                }
                infos.insert(id, list);
            }
            Some(infos)
        } else {
            None
        };
        Ok(BopScene {
            dir: scene_dir.to_path_buf(),
            cameras,
            gt,
            gt_info,
        })
    }

    /// Annotated image ids, ascending.
    pub fn image_ids(&self) -> Vec<u32> {
        self.gt.keys().copied().collect()
    }

    /// Reads image `image_id`: its depth and, when the scene has a
    /// `mask_visib/` directory, every instance's visible mask (each must have
    /// the depth image's size).
    pub fn read_frame(&self, image_id: u32) -> Result<BopFrame> {
        let gt = self
            .gt
            .get(&image_id)
            .ok_or_else(|| DatasetError::MissingField {
                path: self.dir.join(SCENE_GT),
                field: format!("\"{image_id}\""),
            })?;
        let camera = self
            .cameras
            .get(&image_id)
            .ok_or_else(|| DatasetError::MissingField {
                path: self.dir.join(SCENE_CAMERA),
                field: format!("\"{image_id}\""),
            })?
            .clone();
        let depth = read_u16_png(&depth_path(&self.dir, image_id))?;
        let with_masks = self.dir.join("mask_visib").is_dir();
        let infos = self.gt_info.as_ref().and_then(|m| m.get(&image_id));
        let mut instances = Vec::with_capacity(gt.len());
        for (k, g) in gt.iter().enumerate() {
            let mask_visib = if with_masks {
                let path = mask_visib_path(&self.dir, image_id, k);
                let mask = read_u8_png(&path)?;
                if (mask.width, mask.height) != (depth.width, depth.height) {
                    return Err(DatasetError::bad_field(
                        &path,
                        "image size",
                        format!("{}×{} (as the depth image)", depth.width, depth.height),
                        format!("{}×{}", mask.width, mask.height),
                    ));
                }
                Some(mask)
            } else {
                None
            };
            instances.push(BopInstance {
                obj_id: g.obj_id,
                camera_from_object: g.camera_from_object,
                info: infos.and_then(|l| l.get(k)).cloned(),
                mask_visib,
            });
        }
        Ok(BopFrame {
            image_id,
            camera,
            depth,
            instances,
        })
    }
}
