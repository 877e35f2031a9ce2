//! A BOP frame as the input of [`crate::pairs::extract_pairs`].
//!
//! `extract_pairs` takes a [`YcbFrame`], whose label image holds one class
//! index per pixel and whose meta lists each class once. BOP frames may show
//! one object several times, so the conversion labels *instances*: instance
//! `k` of `scene_gt.json` gets label `k + 1` (at most 255 instances), the
//! meta's `cls_indexes` are `1..=N` and its poses the instances' poses. Depth
//! stays raw, with `factor_depth = 1000 / depth_scale` (units per metre).
//!
//! [`extract_bop_pairs`] runs `extract_pairs` on that frame with a model
//! library re-keyed by instance label, then maps the results back to
//! `obj_id`s. The per-sample seed is [`crate::pairs::sample_seed`] of the
//! instance label, so two instances of one object get different seeds.

use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, PairConfig, PairFrame, PairSample, SkipReason, extract_pairs};
use crate::ycb::{FrameMeta, GrayImage, YcbFrame};

use super::BopFrame;

/// A BOP frame relabelled per instance, with the bookkeeping to map back.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceLabels {
    /// Label image value `k + 1` = instance `k`.
    pub frame: YcbFrame,
    /// Pixels claimed by more than one `mask_visib`; each went to the
    /// instance listed first in `scene_gt.json`.
    pub overlap_pixels: usize,
}

impl BopFrame {
    /// The frame in YCB-Video form with one label per instance. Errors when
    /// the frame has no visible masks or more than 255 instances.
    pub fn to_ycb_frame(&self) -> Result<InstanceLabels> {
        if self.instances.len() > u8::MAX as usize {
            return Err(DatasetError::invalid(
                "frame",
                format!(
                    "image {} has {} instances; at most 255 fit an 8-bit label image",
                    self.image_id,
                    self.instances.len()
                ),
            ));
        }
        let (w, h) = (self.depth.width, self.depth.height);
        let mut label = vec![0u8; self.depth.data.len()];
        let mut overlap_pixels = 0;
        for (k, inst) in self.instances.iter().enumerate() {
            let mask = inst.mask_visib.as_ref().ok_or_else(|| {
                DatasetError::invalid(
                    "frame",
                    format!(
                        "image {} instance {k} has no mask_visib (needed for pairs)",
                        self.image_id
                    ),
                )
            })?;
            if (mask.width, mask.height) != (w, h) || mask.data.len() != label.len() {
                return Err(DatasetError::invalid(
                    "frame",
                    format!(
                        "image {} instance {k}: mask {}×{}, depth {w}×{h}",
                        self.image_id, mask.width, mask.height
                    ),
                ));
            }
            for (l, &m) in label.iter_mut().zip(&mask.data) {
                if m != 0 {
                    if *l == 0 {
                        *l = k as u8 + 1;
                    } else {
                        overlap_pixels += 1;
                    }
                }
            }
        }
        let k = self.camera.cam_k;
        Ok(InstanceLabels {
            frame: YcbFrame {
                depth: self.depth.clone(),
                label: GrayImage {
                    width: w,
                    height: h,
                    data: label,
                },
                meta: FrameMeta {
                    cls_indexes: (1..=self.instances.len() as u32).collect(),
                    poses: self
                        .instances
                        .iter()
                        .map(|i| i.camera_from_object)
                        .collect(),
                    intrinsic_matrix: k,
                    factor_depth: self.camera.factor_depth(),
                },
            },
            overlap_pixels,
        })
    }
}

/// A pair cut from one BOP instance.
#[derive(Debug, Clone, PartialEq)]
pub struct BopPairSample {
    /// Index of the instance in `scene_gt.json`'s list for the image.
    pub gt_index: usize,
    /// `scene_gt_info.json`'s `visib_fract`, when known.
    pub visib_fract: Option<f64>,
    /// `class_index` is the `obj_id`; `object` the model's name.
    pub sample: PairSample,
}

/// An instance that gave no pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BopSkip {
    /// Index of the instance in `scene_gt.json`'s list for the image.
    pub gt_index: usize,
    /// BOP object id of the instance.
    pub obj_id: u32,
    /// Why it gave no pair.
    pub reason: SkipReason,
}

/// The pairs of one BOP frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BopExtraction {
    /// The pairs cut, in instance order.
    pub samples: Vec<BopPairSample>,
    /// The instances that gave none.
    pub skipped: Vec<BopSkip>,
    /// See [`InstanceLabels::overlap_pixels`].
    pub overlap_pixels: usize,
}

/// Pairs of every instance of `frame` whose `obj_id` has a model in `models`
/// (keyed by `obj_id`, e.g. [`super::load_bop_models`]), in `scene_gt.json`
/// order, one sample per variant; the pipeline of [`extract_pairs`].
pub fn extract_bop_pairs(
    frame: &BopFrame,
    models: &ModelLibrary,
    config: &PairConfig,
    variants: &[PairFrame],
    scene: &str,
    seed: u64,
) -> Result<BopExtraction> {
    let labelled = frame.to_ycb_frame()?;
    let mut per_instance = ModelLibrary::new();
    for (k, inst) in frame.instances.iter().enumerate() {
        if let Some((name, ground_truth)) = models.get(inst.obj_id) {
            // FPS of an FPS-ordered set from its first point returns it in the
            // same order, so this copies the ground truth unchanged.
            per_instance.insert_points(k as u32 + 1, name, ground_truth, ground_truth.len())?;
        }
    }
    let ex = extract_pairs(
        &labelled.frame,
        &per_instance,
        config,
        variants,
        scene,
        frame.image_id,
        seed,
    )?;
    let instance = |label: u32| -> Result<(usize, &super::BopInstance)> {
        let k = (label as usize)
            .checked_sub(1)
            .filter(|&k| k < frame.instances.len())
            .ok_or_else(|| DatasetError::invalid("frame", format!("unknown label {label}")))?;
        Ok((k, &frame.instances[k]))
    };
    let mut out = BopExtraction {
        overlap_pixels: labelled.overlap_pixels,
        ..BopExtraction::default()
    };
    for mut sample in ex.samples {
        let (k, inst) = instance(sample.class_index)?;
        sample.class_index = inst.obj_id;
        out.samples.push(BopPairSample {
            gt_index: k,
            visib_fract: inst.info.as_ref().map(|i| i.visib_fract),
            sample,
        });
    }
    for (label, reason) in ex.skipped {
        let (k, inst) = instance(label)?;
        out.skipped.push(BopSkip {
            gt_index: k,
            obj_id: inst.obj_id,
            reason,
        });
    }
    Ok(out)
}
