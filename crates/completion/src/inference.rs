//! Completing one partial cloud given in metres: normalise, resample to the network's input
//! size, run, map back to metres.
//!
//! Normalisation: in training pairs the unit-sphere normalisation is fitted on the *complete*
//! cloud (`dataset::build`), which inference does not have. Fitting on the partial alone would
//! blow a half-seen object up to the whole unit sphere, outside the training distribution. So
//! training measures, over its training pairs, how the complete cloud's normalisation relates
//! to the partial's: the scale ratio `scale_complete / scale_partial` and the offset
//! `(center_complete − center_partial) / scale_partial`. Both are stored in the checkpoint's
//! metadata ([`InferenceSettings::to_metadata`]) and inference estimates the complete
//! normalisation from the partial's with them ([`InferenceSettings::estimate`]). The offset is
//! meaningful for camera-frame data (the unseen side lies away from the camera); for
//! canonical-frame data it averages out near zero. A checkpoint without these keys uses the
//! identity (fit on the partial).
//!
//! A network trained on pairs in the complete cloud's normalisation sees, at inference, a
//! partial placed by this estimate instead, and the per-view error of the estimate moves and
//! scales its output. So `xtask train` moves every training pair into the estimated frame of
//! its partial too (recorded as [`INPUT_FRAME_KEY`] = `estimated`): training and inference
//! then see the same inputs, and the network learns where the unseen side lies.

use std::collections::HashMap;
use std::path::Path;

use cloud::PointCloud;
use cloud::fps::resample_to_count;
use cloud::normalize::UnitSphereNormalization;
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{CompletionError, Result, invalid};
use crate::net::CompletionNet;

/// Metadata key: points fed to the network.
pub const INPUT_POINTS_KEY: &str = "completion.input_points";
/// Metadata key: `scale_complete / scale_partial` over the training pairs (`xtask train`
/// stores the median times a head-room factor; older checkpoints the mean).
pub const SCALE_RATIO_KEY: &str = "completion.scale_ratio";
/// Metadata key: `(center_complete − center_partial) / scale_partial` over the training pairs
/// (median per axis; older checkpoints the mean), JSON `[x, y, z]`.
pub const CENTER_OFFSET_KEY: &str = "completion.center_offset";
/// Metadata key: the frame the network's inputs were in during training. `estimated`
/// ([`INPUT_FRAME_ESTIMATED`]): each pair moved by [`InferenceSettings::estimate`] of its
/// partial, exactly what inference does, so training and use see the same inputs. Absent:
/// the complete cloud's own normalisation (the paper's protocol, and checkpoints written
/// before this key), which inference can only approximate.
pub const INPUT_FRAME_KEY: &str = "completion.input_frame";
/// [`INPUT_FRAME_KEY`]'s value for inputs in the estimated frame.
pub const INPUT_FRAME_ESTIMATED: &str = "estimated";

/// Whether a checkpoint's network was trained on inputs in the estimated frame
/// ([`INPUT_FRAME_KEY`]).
pub fn trained_in_estimated_frame(metadata: &HashMap<String, String>) -> bool {
    metadata.get(INPUT_FRAME_KEY).map(String::as_str) == Some(INPUT_FRAME_ESTIMATED)
}

/// How a partial cloud is prepared for the network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InferenceSettings {
    /// Points the partial is resampled to (FPS down, seeded replication up).
    pub input_points: usize,
    /// Estimated `scale_complete / scale_partial`.
    pub scale_ratio: f32,
    /// Estimated `(center_complete − center_partial) / scale_partial`.
    pub center_offset: Vector3<f32>,
}

impl InferenceSettings {
    /// Fit on the partial alone.
    pub fn identity(input_points: usize) -> Self {
        InferenceSettings {
            input_points,
            scale_ratio: 1.0,
            center_offset: Vector3::zeros(),
        }
    }

    /// The settings as checkpoint metadata.
    pub fn to_metadata(&self) -> HashMap<String, String> {
        let o = self.center_offset;
        HashMap::from([
            (INPUT_POINTS_KEY.to_string(), self.input_points.to_string()),
            (
                SCALE_RATIO_KEY.to_string(),
                format!("{:?}", self.scale_ratio),
            ),
            (
                CENTER_OFFSET_KEY.to_string(),
                format!("[{:?},{:?},{:?}]", o.x, o.y, o.z),
            ),
        ])
    }

    /// Reads the settings from a checkpoint's metadata; `path` names the file in errors.
    /// `input_points` is required; a missing ratio/offset means the identity.
    pub fn from_metadata(metadata: &HashMap<String, String>, path: &Path) -> Result<Self> {
        let bad = |key: &str, message: String| CompletionError::Checkpoint {
            path: path.to_path_buf(),
            message: format!("metadata `{key}`: {message}"),
        };
        let input_points = metadata
            .get(INPUT_POINTS_KEY)
            .ok_or_else(|| {
                bad(
                    INPUT_POINTS_KEY,
                    "missing (not a trained checkpoint?)".into(),
                )
            })?
            .parse::<usize>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| bad(INPUT_POINTS_KEY, "expected a positive integer".into()))?;
        let scale_ratio = match metadata.get(SCALE_RATIO_KEY) {
            None => 1.0,
            Some(s) => s
                .parse::<f32>()
                .ok()
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| {
                    bad(
                        SCALE_RATIO_KEY,
                        format!("expected a positive number, found {s:?}"),
                    )
                })?,
        };
        let center_offset = match metadata.get(CENTER_OFFSET_KEY) {
            None => Vector3::zeros(),
            Some(s) => {
                let v: Vec<f32> = serde_json::from_str(s)
                    .map_err(|e| bad(CENTER_OFFSET_KEY, format!("expected [x, y, z]: {e}")))?;
                match v.as_slice() {
                    &[x, y, z] if v.iter().all(|c| c.is_finite()) => Vector3::new(x, y, z),
                    _ => {
                        return Err(bad(
                            CENTER_OFFSET_KEY,
                            format!("expected three finite numbers, found {s:?}"),
                        ));
                    }
                }
            }
        };
        Ok(InferenceSettings {
            input_points,
            scale_ratio,
            center_offset,
        })
    }

    /// The estimated complete-cloud normalisation of `partial` (metres).
    pub fn estimate(&self, partial: &[Point3<f32>]) -> Result<UnitSphereNormalization> {
        let fit = UnitSphereNormalization::fit(partial)?;
        Ok(UnitSphereNormalization {
            center: fit.center + self.center_offset * fit.scale,
            scale: fit.scale * self.scale_ratio,
        })
    }
}

/// Completes `partial` (metres, any number of finite points with some extent) with `net`,
/// returning the completion in metres (the network's `output_points` points). `seed` fixes
/// the input resampling and the decoder's seed points.
pub fn complete_cloud(
    net: &CompletionNet,
    settings: &InferenceSettings,
    partial: &PointCloud,
    seed: u64,
) -> Result<PointCloud> {
    if partial.is_empty() {
        return Err(invalid("partial", "the cloud has no points"));
    }
    let normalization = settings.estimate(partial.points())?;
    let positions = PointCloud::new(partial.points().to_vec());
    let resampled = resample_to_count(&positions, settings.input_points, seed)?;
    let input: Vec<f32> = resampled
        .points()
        .iter()
        .flat_map(|p| normalization.apply_point(p).coords.data.0[0])
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let output = net.infer(&input, 1, settings.input_points, &mut rng)?;
    let completed = PointCloud::from_flat(&output)?;
    Ok(normalization.undo(&completed))
}

/// [`complete_cloud`] repeated with seeds `seed, seed + 1, …` and the outputs joined until
/// there are at least `min_points` (metres). The manifold decoder maps random 2-D seeds onto
/// its surfaces, so each pass samples the same predicted surfaces at new places: a denser
/// cloud of one shape, for consumers that need point density (GPG's collision test treats
/// points as 2 mm balls and lets fingers through the gaps of a sparse cloud).
pub fn complete_cloud_dense(
    net: &CompletionNet,
    settings: &InferenceSettings,
    partial: &PointCloud,
    seed: u64,
    min_points: usize,
) -> Result<PointCloud> {
    let mut points = Vec::with_capacity(min_points);
    let mut k = 0;
    loop {
        let pass = complete_cloud(net, settings, partial, seed.wrapping_add(k))?;
        if pass.is_empty() {
            return Err(invalid("network", "the network produced no points"));
        }
        points.extend_from_slice(pass.points());
        k += 1;
        if points.len() >= min_points {
            return Ok(PointCloud::new(points));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_through_metadata_bit_for_bit() {
        let s = InferenceSettings {
            input_points: 512,
            scale_ratio: 1.234_567_9,
            center_offset: Vector3::new(-0.1, 0.333_333_34, 1e-7),
        };
        let back = InferenceSettings::from_metadata(&s.to_metadata(), Path::new("x")).unwrap();
        assert_eq!(back, s);
        let only_points = HashMap::from([(INPUT_POINTS_KEY.to_string(), "64".to_string())]);
        let identity = InferenceSettings::from_metadata(&only_points, Path::new("x")).unwrap();
        assert_eq!(identity, InferenceSettings::identity(64));
    }

    #[test]
    fn metadata_errors_name_the_file_and_key() {
        let path = Path::new("runs/a/checkpoint.safetensors");
        let e = InferenceSettings::from_metadata(&HashMap::new(), path).unwrap_err();
        assert!(e.to_string().contains("checkpoint.safetensors"));
        assert!(e.to_string().contains(INPUT_POINTS_KEY));
        let mut m = InferenceSettings::identity(8).to_metadata();
        m.insert(SCALE_RATIO_KEY.into(), "-1".into());
        let e = InferenceSettings::from_metadata(&m, path)
            .unwrap_err()
            .to_string();
        assert!(e.contains(SCALE_RATIO_KEY), "{e}");
        let mut m = InferenceSettings::identity(8).to_metadata();
        m.insert(CENTER_OFFSET_KEY.into(), "[1, NaN]".into());
        let e = InferenceSettings::from_metadata(&m, path)
            .unwrap_err()
            .to_string();
        assert!(e.contains(CENTER_OFFSET_KEY), "{e}");
    }

    #[test]
    fn estimate_scales_and_shifts_the_partial_fit() {
        // Box [0, 2] × [0, 0] × [0, 0]: centre (1, 0, 0), scale 1.
        let partial = [Point3::new(0.0f32, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)];
        let s = InferenceSettings {
            input_points: 2,
            scale_ratio: 2.0,
            center_offset: Vector3::new(0.0, 0.0, 0.5),
        };
        let n = s.estimate(&partial).unwrap();
        assert!((n.center - Point3::new(1.0, 0.0, 0.5)).norm() < 1e-6);
        assert!((n.scale - 2.0).abs() < 1e-5);
        assert!(matches!(
            s.estimate(&[Point3::new(1.0, 1.0, 1.0); 3]),
            Err(CompletionError::Cloud(_))
        ));
    }
}
