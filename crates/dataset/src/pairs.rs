//! Partial/complete training pairs from a frame and object models, as the
//! TransSC paper cuts them from YCB-Video.
//!
//! For each annotated object of a frame ([`extract_pairs`]):
//!
//! 1. **Partial**: the object's label mask is back-projected with the frame's
//!    intrinsics (camera frame, metres), then radius outliers are removed
//!    (Open3D's rule, [`cloud::filters::remove_radius_outlier`]): a point stays
//!    iff at least [`PairConfig::outlier_nb_points`] other points lie within
//!    [`PairConfig::outlier_radius_m`]. Defaults: 10 points within 1 cm. At
//!    1 m a YCB-Video pixel spans about 0.94 mm, so a surface point has some
//!    300 neighbours within 1 cm (some 75 at 2 m) while isolated flying pixels
//!    and small speckles, which the paper removes "with a certain radius", have
//!    few. The paper gives no values; these are ours.
//! 2. Objects with fewer than [`PairConfig::min_visible_points`] points left
//!    (default 100) are skipped, with the reason recorded: below that a
//!    2048-point partial would be more than 95 % replicated points.
//! 3. The partial is brought to [`PairConfig::points`] (2048) points by
//!    [`cloud::fps::resample_to_count`]: exact FPS when larger, seeded
//!    replication when smaller (the paper's "FPS or replicating points").
//! 4. **Complete** (ground truth): 2048 FPS points of the object model in the
//!    object frame, computed once per model ([`ModelLibrary`]).
//! 5. Frames ([`PairFrame`]): *canonical* moves the partial into the object
//!    frame by the inverse pose (the paper's "canonical centre" alignment);
//!    *camera* moves the ground truth into the camera frame by the pose.
//! 6. A [`UnitSphereNormalization`] is fitted on the sample's ground truth and
//!    applied to both clouds, so the complete shape fills the unit ball and the
//!    partial sits where it belongs relative to it. Fitting on the partial
//!    instead would leak how much is visible into the scale. The stored clouds
//!    are normalised; metres are `p · scale + center`.
//!
//! Every random step (only the replication in step 3) is seeded by
//! [`sample_seed`] from the dataset seed, scene, frame and class, so a sample
//! does not depend on which other samples were extracted or in which order.

use std::collections::BTreeMap;
use std::path::Path;

use cloud::TriangleMesh;
use cloud::filters::remove_radius_outlier;
use cloud::fps::{farthest_point_down_sample, resample_to_count};
use cloud::normalize::UnitSphereNormalization;
use cloud::sampling::sample_points_uniformly;
use nalgebra::Point3;

use crate::error::{DatasetError, Result};
use crate::skips::{SkipPolicy, SkipRecord};
use crate::ycb::{PoseMatrix, YCB_VIDEO_CLASSES, YcbFrame};

/// Version of the sample schema (fields of [`PairSample`] and the manifest).
pub const SCHEMA_VERSION: u32 = 1;

/// Points per partial and per complete cloud, as in the paper.
pub const POINTS_PER_CLOUD: usize = 2048;

/// Surface points drawn from a mesh model before FPS picks the ground truth:
/// 8× the output, so FPS has a dense surface to spread its points over.
pub const MESH_SURFACE_SAMPLES: usize = 8 * POINTS_PER_CLOUD;

/// Parameters of pair extraction; [`Default`] gives the documented values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairConfig {
    /// Points per partial and complete cloud.
    pub points: usize,
    /// Radius outlier removal: neighbours required within the radius.
    pub outlier_nb_points: usize,
    /// Radius outlier removal: radius, metres.
    pub outlier_radius_m: f32,
    /// Objects with fewer points after outlier removal are skipped.
    pub min_visible_points: usize,
    /// Skip objects whose mask touches the image border ([`SkipReason::OffImage`]): the
    /// camera saw a piece cut by its frame, whose rest no completion can know. Off by
    /// default, so that datasets built before it are rebuilt byte for byte.
    pub skip_off_image: bool,
}

impl Default for PairConfig {
    fn default() -> Self {
        PairConfig {
            points: POINTS_PER_CLOUD,
            outlier_nb_points: 10,
            outlier_radius_m: 0.01,
            min_visible_points: 100,
            skip_off_image: false,
        }
    }
}

/// The frame a sample's clouds are expressed in (before normalisation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PairFrame {
    /// Object frame: the partial is moved by `object_from_camera`.
    Canonical,
    /// Camera frame: the ground truth is moved by `camera_from_object`.
    Camera,
}

impl PairFrame {
    /// `canonical` or `camera` (the manifest's and CLI's name).
    pub fn name(self) -> &'static str {
        match self {
            PairFrame::Canonical => "canonical",
            PairFrame::Camera => "camera",
        }
    }
}

/// Ground-truth clouds per class index, in the object frame (metres).
#[derive(Debug, Clone, Default)]
pub struct ModelLibrary {
    models: BTreeMap<u32, Model>,
}

#[derive(Debug, Clone)]
struct Model {
    name: String,
    ground_truth: Vec<Point3<f32>>,
}

impl ModelLibrary {
    /// An empty library.
    pub fn new() -> Self {
        ModelLibrary::default()
    }

    /// Adds a model given as points (e.g. YCB-Video's `points.xyz`): the
    /// ground truth is `points` FPS points of it (exact FPS from index 0).
    /// Errors when the model has fewer points than asked for.
    pub fn insert_points(
        &mut self,
        class_index: u32,
        name: &str,
        model: &[Point3<f32>],
        points: usize,
    ) -> Result<()> {
        if model.len() < points {
            return Err(DatasetError::invalid(
                "model",
                format!(
                    "{name} has {} points, fewer than the {points} of the ground truth",
                    model.len()
                ),
            ));
        }
        let idx = farthest_point_down_sample(model, points)?;
        let ground_truth = idx.iter().map(|&i| model[i]).collect();
        self.models.insert(
            class_index,
            Model {
                name: name.to_string(),
                ground_truth,
            },
        );
        Ok(())
    }

    /// Adds a mesh model: [`MESH_SURFACE_SAMPLES`] uniform surface points
    /// (seeded), then `points` FPS points of those.
    pub fn insert_mesh(
        &mut self,
        class_index: u32,
        name: &str,
        mesh: &TriangleMesh,
        points: usize,
        seed: u64,
    ) -> Result<()> {
        let surface = sample_points_uniformly(mesh, MESH_SURFACE_SAMPLES.max(points), seed)?;
        self.insert_points(class_index, name, surface.points(), points)
    }

    /// Loads the YCB-Video models present under `models_dir`
    /// (`<class name>/points.xyz`, object frame, metres), skipping classes
    /// whose directory is absent. Errors when none is found, or when one
    /// fails to load.
    pub fn load_ycb_video(models_dir: &Path, points: usize) -> Result<Self> {
        Self::load_ycb_video_skipping(models_dir, points, SkipPolicy::Strict, &mut Vec::new())
    }

    /// As [`ModelLibrary::load_ycb_video`], but under [`SkipPolicy::Skip`] a
    /// model file that fails to load (unreadable, malformed, fewer points
    /// than the ground truth needs) is left out and recorded in `skips`
    /// (kind [`crate::skips::SkipKind::Model`]), in class order. Errors when
    /// no class has a model file at all.
    pub fn load_ycb_video_skipping(
        models_dir: &Path,
        points: usize,
        policy: SkipPolicy,
        skips: &mut Vec<SkipRecord>,
    ) -> Result<Self> {
        let mut library = ModelLibrary::new();
        let mut found = false;
        for (i, name) in YCB_VIDEO_CLASSES.iter().enumerate() {
            let path = models_dir.join(name).join("points.xyz");
            if !path.exists() {
                continue;
            }
            found = true;
            let loaded = cloud::io::read_point_cloud(&path)
                .map_err(DatasetError::from)
                .and_then(|cloud| {
                    library.insert_points(i as u32 + 1, name, cloud.points(), points)
                });
            if let Err(e) = loaded {
                if policy == SkipPolicy::Strict {
                    return Err(e);
                }
                skips.push(SkipRecord::of_model_error(&e, &path));
            }
        }
        if !found {
            return Err(DatasetError::MissingField {
                path: models_dir.to_path_buf(),
                field: "<class name>/points.xyz for any YCB-Video class".into(),
            });
        }
        Ok(library)
    }

    /// The model's name and ground truth (object frame, metres).
    pub fn get(&self, class_index: u32) -> Option<(&str, &[Point3<f32>])> {
        self.models
            .get(&class_index)
            .map(|m| (m.name.as_str(), m.ground_truth.as_slice()))
    }

    /// Number of models.
    pub fn len(&self) -> usize {
        self.models.len()
    }

    /// Whether the library holds no model.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }
}

/// One training pair with its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct PairSample {
    /// Model name (YCB-Video class name, or the procedural object's name).
    pub object: String,
    /// Class index of the object (its label-image value; BOP's `obj_id`).
    pub class_index: u32,
    /// The frame the clouds are in before normalisation.
    pub frame: PairFrame,
    /// Normalised partial, [`PairConfig::points`] points.
    pub partial: Vec<Point3<f32>>,
    /// Normalised ground truth, [`PairConfig::points`] points.
    pub complete: Vec<Point3<f32>>,
    /// Maps metres of `frame` to the stored coordinates: `(p − center) / scale`.
    pub normalization: UnitSphereNormalization,
    /// The frame's `camera_from_object` of this object.
    pub camera_from_object: PoseMatrix,
    /// Pixels labelled with the object.
    pub mask_pixels: usize,
    /// Of those, pixels with a depth measurement.
    pub depth_points: usize,
    /// Points left after radius outlier removal (before resampling).
    pub kept_points: usize,
    /// Seed of the resampling step.
    pub seed: u64,
}

/// Why an annotated object gave no pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SkipReason {
    /// No model for the class in the library.
    NoModel,
    /// Fewer points than [`PairConfig::min_visible_points`] after filtering.
    TooFewPoints {
        /// Points left after filtering.
        kept: usize,
        /// The minimum required.
        required: usize,
    },
    /// The object runs off the image ([`PairConfig::skip_off_image`]).
    OffImage {
        /// Its label pixels on the image's outermost rows and columns.
        border_pixels: usize,
    },
}

/// The pairs of one frame and the objects skipped (class index, reason).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Extraction {
    /// The pairs cut.
    pub samples: Vec<PairSample>,
    /// The objects that gave none: class index and reason.
    pub skipped: Vec<(u32, SkipReason)>,
}

/// A per-sample seed from the dataset seed and the sample's identity
/// (SplitMix64 over an FNV-1a hash of the scene name, frame and class).
pub fn sample_seed(seed: u64, scene: &str, frame: u32, class_index: u32) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in scene
        .bytes()
        .chain(frame.to_le_bytes())
        .chain(class_index.to_le_bytes())
    {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix64(seed ^ h)
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The pairs of every annotated object of `frame` that has a model, in the
/// meta file's object order, one sample per requested frame variant.
pub fn extract_pairs(
    frame: &YcbFrame,
    models: &ModelLibrary,
    config: &PairConfig,
    variants: &[PairFrame],
    scene: &str,
    frame_index: u32,
    seed: u64,
) -> Result<Extraction> {
    if config.points == 0 {
        return Err(DatasetError::invalid("points", "must be at least 1"));
    }
    let mut out = Extraction::default();
    for (k, &class_index) in frame.meta.cls_indexes.iter().enumerate() {
        let Some((name, ground_truth)) = models.get(class_index) else {
            out.skipped.push((class_index, SkipReason::NoModel));
            continue;
        };
        if ground_truth.len() != config.points {
            return Err(DatasetError::invalid(
                "models",
                format!(
                    "{name}'s ground truth has {} points, the config asks for {}",
                    ground_truth.len(),
                    config.points
                ),
            ));
        }
        if config.skip_off_image {
            let border_pixels = frame.mask_border_pixels(class_index);
            if border_pixels > 0 {
                out.skipped
                    .push((class_index, SkipReason::OffImage { border_pixels }));
                continue;
            }
        }
        let raw = frame.back_project_mask(class_index);
        let depth_points = raw.len();
        let kept = if raw.is_empty() {
            raw
        } else {
            remove_radius_outlier(&raw, config.outlier_nb_points, config.outlier_radius_m)?.0
        };
        if kept.len() < config.min_visible_points.max(1) {
            out.skipped.push((
                class_index,
                SkipReason::TooFewPoints {
                    kept: kept.len(),
                    required: config.min_visible_points.max(1),
                },
            ));
            continue;
        }
        let sample_seed = sample_seed(seed, scene, frame_index, class_index);
        let partial_camera = resample_to_count(&kept, config.points, sample_seed)?;
        let camera_from_object = frame.meta.camera_from_object(k)?;
        for &variant in variants {
            let (partial, complete): (Vec<Point3<f32>>, Vec<Point3<f32>>) = match variant {
                PairFrame::Camera => (
                    partial_camera.points().to_vec(),
                    ground_truth
                        .iter()
                        .map(|p| camera_from_object * p)
                        .collect(),
                ),
                PairFrame::Canonical => {
                    let object_from_camera = camera_from_object.inverse();
                    (
                        partial_camera
                            .points()
                            .iter()
                            .map(|p| object_from_camera * p)
                            .collect(),
                        ground_truth.to_vec(),
                    )
                }
            };
            let normalization = UnitSphereNormalization::fit(&complete)?;
            out.samples.push(PairSample {
                object: name.to_string(),
                class_index,
                frame: variant,
                partial: partial
                    .iter()
                    .map(|p| normalization.apply_point(p))
                    .collect(),
                complete: complete
                    .iter()
                    .map(|p| normalization.apply_point(p))
                    .collect(),
                normalization,
                camera_from_object: frame.meta.poses[k],
                mask_pixels: frame.mask_pixel_count(class_index),
                depth_points,
                kept_points: kept.len(),
                seed: sample_seed,
            });
        }
    }
    Ok(out)
}
