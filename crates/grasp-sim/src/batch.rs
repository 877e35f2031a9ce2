//! Many trials at once on rayon, in a deterministic order: report `i` is
//! grasp `i`'s, and its shake seed is [`trial_seed`]`(config.seed, i)`
//! whatever the thread count.

use grasp_proposal::Grasp;
use rayon::prelude::*;

use crate::error::Result;
use crate::gripper::GripperModel;
use crate::object::SimObject;
use crate::trial::{TrialConfig, TrialReport, simulate_grasp};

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
