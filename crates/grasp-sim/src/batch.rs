//! Many trials at once on rayon, in a deterministic order: report `i` is
//! grasp `i`'s, and its shake seed is [`trial_seed`]`(config.seed, i)`
//! whatever the thread count. [`simulate_grasps_recorded`] runs the same
//! trials one after another into one recording.

use grasp_proposal::Grasp;
use rayon::prelude::*;

use crate::error::Result;
use crate::gripper::GripperModel;
use crate::object::SimObject;
use crate::record::McapRecorder;
use crate::trial::{TrialConfig, TrialReport, simulate_grasp, simulate_grasp_recorded};
use crate::trial_record::TrialRecording;

/// Recording time between one trial's last step and the next trial's
/// start in [`simulate_grasps_recorded`], nanoseconds (0.5 s).
pub const RECORDING_GAP_NS: u64 = 500_000_000;

/// The seed of trial `index` of a batch seeded `seed` (SplitMix64 of both).
pub fn trial_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One trial per grasp, in parallel; `on_done` is called once per finished
/// trial (from any thread; for progress bars).
pub fn simulate_grasps(
    object: &SimObject,
    grasps: &[Grasp],
    gripper: &GripperModel,
    config: &TrialConfig,
    on_done: &(dyn Fn() + Sync),
) -> Vec<Result<TrialReport>> {
    grasps
        .par_iter()
        .enumerate()
        .map(|(i, g)| {
            let config = TrialConfig {
                seed: trial_seed(config.seed, i),
                ..*config
            };
            let r = simulate_grasp(object, g, gripper, &config);
            on_done();
            r
        })
        .collect()
}

/// A trial of [`simulate_grasps_recorded`] and where it lies on the
/// recording's timeline (nanoseconds).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTrial {
    /// Start of the trial on the recording's timeline, nanoseconds.
    pub start_ns: u64,
    /// End of the trial on the recording's timeline, nanoseconds.
    pub end_ns: u64,
    /// The trial's result.
    pub report: TrialReport,
}

/// [`simulate_grasps`], one trial at a time, each recorded into `recorder`
/// on one continuous timeline: trial 0 starts at 0, trial `i + 1`
/// [`RECORDING_GAP_NS`] after trial `i`'s last step; poses at `rate_hz` of
/// simulated time. The reports equal [`simulate_grasps`]'s. The first error
/// (an invalid grasp or a failed write) ends the batch.
pub fn simulate_grasps_recorded(
    object: &SimObject,
    grasps: &[Grasp],
    gripper: &GripperModel,
    config: &TrialConfig,
    recorder: &mut McapRecorder,
    rate_hz: f32,
    on_done: &dyn Fn(),
) -> Result<Vec<RecordedTrial>> {
    let mut start_ns = 0;
    let mut out = Vec::with_capacity(grasps.len());
    for (i, g) in grasps.iter().enumerate() {
        let config = TrialConfig {
            seed: trial_seed(config.seed, i),
            ..*config
        };
        let recording = TrialRecording {
            start_ns,
            rate_hz,
            label: format!("trial {i}"),
        };
        let report = simulate_grasp_recorded(object, g, gripper, &config, recorder, &recording)?;
        let end_ns = recording.end_ns(&report, &config);
        out.push(RecordedTrial {
            start_ns,
            end_ns,
            report,
        });
        start_ns = end_ns + RECORDING_GAP_NS;
        on_done();
    }
    Ok(out)
}
