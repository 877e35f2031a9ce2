//! The inference normalisation a new run measures on its training pairs: how a partial
//! cloud's own unit-sphere normalisation relates to its complete cloud's, which
//! [`InferenceSettings`] stores in each checkpoint so inference can estimate the second from
//! the first.

use cloud::PointCloud;
use cloud::normalize::UnitSphereNormalization;
use dataset::reader::{DatasetReader, Half};
use nalgebra::Vector3;

use super::error::TrainError;
use crate::InferenceSettings;

/// Training pairs used to estimate the partial → complete normalisation.
pub const NORMALISATION_SAMPLES: usize = 512;

/// Head-room on the estimated scale: the decoder's tanh keeps outputs in the unit cube, so
/// a pair whose partial under-states its object's size must still fit. With 1.25 on the
/// median ratio the complete cloud of a typical view fills about 0.8 of the unit ball.
pub const ESTIMATE_HEADROOM: f64 = 1.25;

/// Median of `values` (the mean of the middle two for an even count); `None` when empty.
fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// Measures, over up to [`NORMALISATION_SAMPLES`] training pairs spread over `train_set`, the
/// ratio and offset of the complete cloud's normalisation to the partial's (see
/// [`InferenceSettings`]): medians, not means, because a view that sees a sliver of its
/// object has a ratio of 4–12 against a typical 1.0–1.3 and would pull a mean (1.5 on the
/// procedural set) far from every ordinary view. The ratio carries [`ESTIMATE_HEADROOM`];
/// `input_points` is the network's input size, stored with the settings.
pub fn measure_normalisation(
    reader: &mut DatasetReader,
    train_set: &[usize],
    input_points: usize,
) -> Result<InferenceSettings, TrainError> {
    let take = train_set.len().min(NORMALISATION_SAMPLES);
    let mut ratios = Vec::with_capacity(take);
    let mut offsets: [Vec<f64>; 3] = Default::default();
    for k in 0..take {
        let i = train_set[k * train_set.len() / take];
        let record = reader.samples()[i].clone();
        // Stored partial = (metres − center_c) / scale_c, so in units of the complete scale
        // the partial's own normalisation has scale s_p / scale_c and centre (c_p − c_c) / scale_c.
        let flat = reader.read_cloud(i, Half::Partial)?;
        let partial = PointCloud::from_flat(&flat)?;
        let fit = UnitSphereNormalization::fit(partial.points()).map_err(|source| {
            TrainError::Normalisation {
                sample: i,
                object: record.object.clone(),
                source: Box::new(source),
            }
        })?;
        ratios.push(1.0 / fit.scale as f64);
        for (axis, o) in offsets.iter_mut().enumerate() {
            o.push(-(fit.center[axis] as f64) / fit.scale as f64);
        }
    }
    let ratio = median(ratios).ok_or(TrainError::NoNormalisationSample)?;
    let [x, y, z] = offsets.map(|o| median(o).unwrap_or(0.0));
    Ok(InferenceSettings {
        input_points,
        scale_ratio: (ESTIMATE_HEADROOM * ratio) as f32,
        center_offset: Vector3::new(x, y, z).cast::<f32>(),
    })
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn median_takes_the_middle_or_the_mean_of_the_middle_two() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![12.0, 1.0, 1.1]), Some(1.1));
    }
}
