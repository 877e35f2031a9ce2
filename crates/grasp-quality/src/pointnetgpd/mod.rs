//! PointNetGPD (Liang et al., "PointNetGPD: Detecting Grasp Configurations from Point Sets",
//! ICRA 2019): a PointNet classifier of grasp quality from the object points between the
//! fingers, expressed in the gripper frame.
//!
//! Pipeline: [`crop_closing_region`] keeps the points of the object cloud inside a grasp's
//! closing region and maps them into the hand frame (GPG's: x approach, y closing,
//! z = x × y, origin at the palm centre; metres); [`resample_to`] brings them to the fixed
//! count the network takes (PointNetGPD uses 750 or 1000); [`PointNetGpd`] maps a batch of such
//! clouds to class logits, trained with softmax cross-entropy and Adam ([`train_pointnetgpd`]);
//! [`PointNetGpd::score`] turns one grasp's points into a quality in [0, 1].
//!
//! Classes are ordered by quality: class 0 is the worst (PointNetGPD's "bad", a high friction
//! coefficient needed for force closure), class `n_classes − 1` the best. The binary and
//! three-class variants of PointNetGPD both fit this.
//!
//! The network follows PointNetGPD's `PointNetCls` without its input transform (STN3d): point
//! layers `3 → 64 → 128 → 1024` (Linear + BatchNorm1d, ReLU after all but the last, as
//! PointNetGPD's `PointNetfeat` leaves `bn3(conv3(x))` unrectified before the max-pool), a
//! max-pool over points, head layers `1024 → 512 → 256` (Linear + BatchNorm1d + ReLU), optional
//! dropout before the last layer (PointNet's place; PointNetGPD itself uses none, so the
//! default is 0), and `256 → n_classes` logits. The points are already in a canonical frame
//! (the gripper's), which is why the input transform is left out.
//!
//! Units: coordinates in metres, fed to the network unscaled, as PointNetGPD does (the first
//! batch norm removes the scale).

mod checkpoint;
mod crop;
mod error;
mod loss;
mod model;
mod train;

pub use checkpoint::{CHECKPOINT_FORMAT, CONFIG_KEY, FORMAT_KEY};
pub use crop::{crop_closing_region, resample_to};
pub use error::{PointNetGpdError, Result};
pub use loss::{softmax, softmax_cross_entropy};
pub use model::{PointNetGpd, PointNetGpdConfig};
pub use train::{
    EpochStats, GraspSample, TrainConfig, TrainProgress, TrainReport, train_pointnetgpd,
};

#[cfg(test)]
mod tests;
