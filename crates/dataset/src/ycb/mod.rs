//! The YCB-Video layout: `data/NNNN/XXXXXX-{color,depth,label}.png` and
//! `XXXXXX-meta.mat` per frame, object models in `models/<class name>/`.
//!
//! Only depth, label and meta are read; colour is not needed for shape
//! completion. Depth is camera-frame z in metres = PNG value / `factor_depth`,
//! 0 = no measurement. Labels are the class index of the object seen at each
//! pixel (0 = background), the same numbers as the meta file's `cls_indexes`.
//! Conventions are those of [`cloud::camera`] (OpenCV camera frame).

mod meta;
mod png_io;

use std::path::{Path, PathBuf};

use cloud::PointCloud;
use cloud::camera::PinholeCamera;
use nalgebra::Point3;

use crate::error::{DatasetError, Result};

pub use meta::{
    FrameMeta, PoseMatrix, ROTATION_TOLERANCE, isometry_to_pose, parse_meta, pose_to_isometry,
    read_meta, write_meta,
};
pub use png_io::{GrayImage, read_u8_png, read_u16_png, write_u8_png, write_u16_png};

/// YCB-Video's 21 classes, in `classes.txt` order: class index `i` (1-based,
/// as in `cls_indexes` and the label images) is `YCB_VIDEO_CLASSES[i - 1]`.
pub const YCB_VIDEO_CLASSES: [&str; 21] = [
    "002_master_chef_can",
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "007_tuna_fish_can",
    "008_pudding_box",
    "009_gelatin_box",
    "010_potted_meat_can",
    "011_banana",
    "019_pitcher_base",
    "021_bleach_cleanser",
    "024_bowl",
    "025_mug",
    "035_power_drill",
    "036_wood_block",
    "037_scissors",
    "040_large_marker",
    "051_large_clamp",
    "052_extra_large_clamp",
    "061_foam_brick",
];

/// Paths of frame `index` (`XXXXXX`, six digits) in a scene directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramePaths {
    /// `XXXXXX-color.png`.
    pub color: PathBuf,
    /// `XXXXXX-depth.png`.
    pub depth: PathBuf,
    /// `XXXXXX-label.png`.
    pub label: PathBuf,
    /// `XXXXXX-meta.mat`.
    pub meta: PathBuf,
}

impl FramePaths {
    /// The paths of frame `index` in `scene_dir`.
    pub fn new(scene_dir: &Path, index: u32) -> Self {
        let file = |suffix: &str| scene_dir.join(format!("{index:06}-{suffix}"));
        FramePaths {
            color: file("color.png"),
            depth: file("depth.png"),
            label: file("label.png"),
            meta: file("meta.mat"),
        }
    }
}

/// One frame: raw depth, labels and meta, checked for consistent sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct YcbFrame {
    /// Raw depth PNG values; metres = value / `meta.factor_depth`.
    pub depth: GrayImage<u16>,
    /// Class index per pixel, 0 = background.
    pub label: GrayImage<u8>,
    /// Intrinsics, poses and depth factor from `meta.mat`.
    pub meta: FrameMeta,
}

impl YcbFrame {
    /// Reads frame `index` of `scene_dir` (its depth, label and meta files).
    pub fn read(scene_dir: &Path, index: u32) -> Result<Self> {
        let paths = FramePaths::new(scene_dir, index);
        let depth = read_u16_png(&paths.depth)?;
        let label = read_u8_png(&paths.label)?;
        if (label.width, label.height) != (depth.width, depth.height) {
            return Err(DatasetError::bad_field(
                &paths.label,
                "image size",
                format!("{}×{} (as the depth image)", depth.width, depth.height),
                format!("{}×{}", label.width, label.height),
            ));
        }
        let meta = read_meta(&paths.meta)?;
        Ok(YcbFrame { depth, label, meta })
    }

    /// Writes the frame's depth, label and meta files (each atomically) into
    /// `scene_dir`, which must exist.
    pub fn write(&self, scene_dir: &Path, index: u32) -> Result<()> {
        let paths = FramePaths::new(scene_dir, index);
        write_u16_png(&paths.depth, &self.depth)?;
        write_u8_png(&paths.label, &self.label)?;
        write_meta(&paths.meta, &self.meta)
    }

    /// The camera: intrinsics from the meta file, size from the depth image.
    pub fn camera(&self) -> PinholeCamera {
        let k = &self.meta.intrinsic_matrix;
        PinholeCamera {
            fx: k[0][0] as f32,
            fy: k[1][1] as f32,
            cx: k[0][2] as f32,
            cy: k[1][2] as f32,
            width: self.depth.width,
            height: self.depth.height,
        }
    }

    /// Depth at pixel `(u, v)` in metres ([`GrayImage::depth_m`] with
    /// `factor_depth`), `None` outside the image or where the sensor returned
    /// nothing (value 0).
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f32> {
        self.depth.depth_m(u, v, self.meta.factor_depth)
    }

    /// Number of pixels labelled `class_index` on the image's outermost rows and columns:
    /// more than none means the object runs off the image, and the view shows only part of
    /// it however little is hidden by other objects.
    pub fn mask_border_pixels(&self, class_index: u32) -> usize {
        let (w, h) = (self.label.width as usize, self.label.height as usize);
        if w == 0 || h == 0 {
            return 0;
        }
        let at = |u: usize, v: usize| {
            self.label
                .data
                .get(v * w + u)
                .is_some_and(|&l| l as u32 == class_index)
        };
        // Walk the edges only: the top and bottom rows whole, then the two side columns
        // between them, each pixel once however thin the image.
        let rows = if h > 1 { vec![0, h - 1] } else { vec![0] };
        let columns = if w > 1 { vec![0, w - 1] } else { vec![0] };
        let on_rows: usize = rows
            .iter()
            .map(|&v| (0..w).filter(|&u| at(u, v)).count())
            .sum();
        let on_columns: usize = (1..h.saturating_sub(1))
            .map(|v| columns.iter().filter(|&&u| at(u, v)).count())
            .sum();
        on_rows + on_columns
    }

    /// Number of pixels labelled `class_index`.
    pub fn mask_pixel_count(&self, class_index: u32) -> usize {
        self.label
            .data
            .iter()
            .filter(|&&l| l as u32 == class_index)
            .count()
    }

    /// The camera-frame points of the pixels labelled `class_index` that have a
    /// depth measurement, in row-major pixel order (metres, OpenCV frame).
    pub fn back_project_mask(&self, class_index: u32) -> PointCloud {
        let camera = self.camera();
        let width = self.depth.width as usize;
        let points: Vec<Point3<f32>> = self
            .label
            .data
            .iter()
            .enumerate()
            .filter(|&(_, &l)| l as u32 == class_index)
            .filter_map(|(i, _)| {
                let (u, v) = ((i % width) as u32, (i / width) as u32);
                let d = self.depth_m(u, v)?;
                Some(camera.back_project(u as f32, v as f32, d))
            })
            .collect();
        PointCloud::new(points)
    }
}

/// YCB-Video's class name for a 1-based class index.
pub fn class_name(class_index: u32) -> Option<&'static str> {
    let i = (class_index as usize).checked_sub(1)?;
    YCB_VIDEO_CLASSES.get(i).copied()
}
