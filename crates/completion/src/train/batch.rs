//! Batches of (partial, complete) pairs read from a dataset, resampled to a network's sizes,
//! optionally moved into the frame inference gives a partial, optionally augmented: what
//! training, validation and evaluation feed the network.

use cloud::PointCloud;
use cloud::fps::resample_to_count;
use cloud::normalize::UnitSphereNormalization;
use dataset::augment::{ViewAugmentation, transform_flat};
use dataset::reader::{DatasetReader, Half};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::error::TrainError;
use crate::InferenceSettings;

/// Resamples each cloud of `indices` to the network's sizes: partial → `input_points`,
/// complete → `output_points` (FPS; the identity at the dataset's own size). Returns the
/// flat `[b][n][3]` inputs and targets, in the stored units.
pub fn load_batch(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
) -> Result<(Vec<f32>, Vec<f32>), TrainError> {
    let batch = load_batch_in(reader, indices, input_points, output_points, None)?;
    Ok((batch.input, batch.target))
}

/// A batch of pairs, flat `[b][n][3]`, and per sample the map from the stored units to the
/// batch's frame (`None`: the stored frame).
pub struct Batch {
    /// The partial clouds, `[b][input_points][3]`.
    pub input: Vec<f32>,
    /// The complete clouds, `[b][output_points][3]`.
    pub target: Vec<f32>,
    /// Per sample, the normalisation that took it from the stored units to the batch's frame.
    pub frames: Vec<Option<UnitSphereNormalization>>,
}

impl Batch {
    /// Sample `b` of a flat `[b][n][3]` buffer, back in the stored (normalised) units.
    pub fn stored(&self, flat: &[f32], b: usize, n: usize) -> cloud::Result<PointCloud> {
        let cloud = PointCloud::from_flat(&flat[b * n * 3..(b + 1) * n * 3])?;
        Ok(match &self.frames[b] {
            Some(frame) => frame.undo(&cloud),
            None => cloud,
        })
    }
}

/// The pairs `indices`, resampled to the network's sizes. `frame` `None`: as stored (each
/// pair in its complete cloud's normalisation, the paper's protocol). `Some(settings)`: each
/// pair moved by `settings.estimate` of its stored partial, the frame inference gives a
/// partial (the checkpoints with `completion.input_frame = estimated`).
pub fn load_batch_in(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
    frame: Option<&InferenceSettings>,
) -> Result<Batch, TrainError> {
    load_batch_augmented(reader, indices, input_points, output_points, frame, None)
}

/// [`load_batch_in`], each pair first moved by a draw of `augment` (the generator seeded by
/// its `u64`, drawn in batch order) in its stored units.
pub fn load_batch_augmented(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
    frame: Option<&InferenceSettings>,
    augment: Option<(&ViewAugmentation, u64)>,
) -> Result<Batch, TrainError> {
    let mut input = Vec::with_capacity(indices.len() * input_points * 3);
    let mut target = Vec::with_capacity(indices.len() * output_points * 3);
    let mut frames = Vec::with_capacity(indices.len());
    let mut augment = augment.map(|(a, seed)| (a, ChaCha8Rng::seed_from_u64(seed)));
    for &i in indices {
        let mut partial = reader.read_cloud(i, Half::Partial)?;
        let mut complete = reader.read_cloud(i, Half::Complete)?;
        if let Some((aug, rng)) = augment.as_mut() {
            let affine = aug
                .draw(rng)
                .stored_affine(&reader.samples()[i])
                .map_err(|source| TrainError::Augment {
                    sample: i,
                    source: Box::new(source),
                })?;
            transform_flat(&affine, &mut partial);
            transform_flat(&affine, &mut complete);
        }
        let partial = PointCloud::from_flat(&partial)?;
        let complete = PointCloud::from_flat(&complete)?;
        // Estimated on the whole partial before resampling, as `complete_cloud` does.
        let normalisation = match frame {
            Some(settings) => Some(settings.estimate(partial.points()).map_err(|source| {
                TrainError::EstimateFrame {
                    sample: i,
                    source: Box::new(source),
                }
            })?),
            None => None,
        };
        for (cloud, n, buf) in [
            (partial, input_points, &mut input),
            (complete, output_points, &mut target),
        ] {
            let cloud =
                resample_to_count(&cloud, n, i as u64).map_err(|source| TrainError::Resample {
                    sample: i,
                    source: Box::new(source),
                })?;
            let cloud = match &normalisation {
                Some(f) => f.apply(&cloud),
                None => cloud,
            };
            buf.extend(cloud.points().iter().flat_map(|p| p.coords.data.0[0]));
        }
        frames.push(normalisation);
    }
    Ok(Batch {
        input,
        target,
        frames,
    })
}
