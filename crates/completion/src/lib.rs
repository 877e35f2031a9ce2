//! TransSC's point-cloud completion networks and the baselines the paper compares them with,
//! on the CPU, built from the `nn` crate's layers, each with an explicit forward and backward
//! pass:
//!
//! - encoders ([`encoder`]): the paper's MLP (PointNet), CMLP (PF-Net, 1920-d latent), MSF
//!   (multi-scale fusion, 1408-d; see [`cmlp`] for our reading of the paper) and TMLP;
//! - the manifold-based decoder ([`ManifoldDecoder`]) with flat/spatial/gaussian/zero seeds
//!   and any number of surfaces (the paper: 4, 8, 16, 32);
//! - [`TransSc`] (an encoder and the decoder), [`AtlasNet`] ([`atlasnet`]), MSN vanilla and
//!   with fusion ([`Msn`], [`msn`]: MSN's [expansion penalty](expansion),
//!   [minimum-density sampling](mds) and [residual refinement](residual));
//! - [`CompletionNet`], the one handle the training and evaluation tools use, whose
//!   checkpoints carry their [`NetConfig`]; [`CompletionNet::infer`] is its inference-only
//!   pass (`&self`, nothing kept for backward, batch norm folded, chunked encoders), which
//!   evaluation and [`complete_cloud`] use;
//! - EMD / Chamfer training losses ([`Loss`]);
//! - the paper's Oracle row ([`oracle_from_mesh`], and [`oracle_from_points`] when only the
//!   ground-truth points exist), which is not a network;
//! - the paper's Mirror baseline of the grasp table ([`mirror_completion`]: reflection through
//!   a vertical symmetry plane), which is not a network either.
//! - [`train`]: training a [`CompletionNet`] on a built dataset directory from a TOML
//!   configuration ([`train::TrainConfig`]), resumable bit for bit, with the batch loaders
//!   evaluation uses and the inference normalisation a run measures.
//!
//! What it is for: training a completion network on pairs of (partial, complete) clouds that
//! have already been normalised into the unit sphere (`cloud::normalize::UnitSphereNormalization`
//! fitted on the complete cloud), and running it to complete partial views. Inputs are
//! `[batch, points, 3]` row-major `f32` buffers; outputs are `[batch, output_points, 3]` with
//! every coordinate in [-1, 1] (a tanh ends the decoder; MSN's fine cloud adds a tanh offset
//! to a picked point, so it lies in [-2, 2]). Coordinates are the normalised, dimensionless
//! ones; `UnitSphereNormalization::undo` maps a completion back to metres.
//!
//! What it is not for: reading point-cloud files, mesh rendering and normalisation
//! (`transsc-cloud`), building and reading datasets (`transsc-dataset`), evaluation metrics
//! beyond the losses (`transsc-metrics`), the layers and the optimiser (`transsc-nn`), and
//! the command line, progress bars and figures (`xtask`). Not here: MSN's STN (its released
//! model declares one but never uses it) and GPU kernels; MSN's EMD is our auction EMD.
//!
//! Every random step (decoder seeds, dropout masks) draws from a generator the caller passes,
//! and parameters initialise from a seed, so the same seeds and thread count give the same
//! bytes. Backward passes *add* into the store's gradients, as in `nn`.
//!
//! The main use, completing a partial view in metres with the shipped model ([`Completer`]):
//!
//! ```
//! use cloud::PointCloud;
//! use completion::Completer;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/transsc-cpu.safetensors");
//! let completer = Completer::load(model.as_ref())?.with_threads(2)?;
//! // The half of a 10 cm-tall mug a camera on the −x side sees.
//! let mug = cloud::procedural::ProceduralObject::Mug.generate(1);
//! let surface = cloud::sampling::sample_points_uniformly(&mug, 4000, 0)?;
//! let seen: Vec<_> = surface.points().iter().filter(|p| p.x < 0.0).copied().collect();
//! let completed = completer.complete(&PointCloud::new(seen), 0)?;
//! assert_eq!(completed.len(), completer.net().output_points());
//! // Metres, around the object: the far (+x) side is filled in.
//! assert!(completed.points().iter().any(|p| p.x > 0.02));
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

pub mod align;
pub mod atlasnet;
mod checkpoint;
pub mod cmlp;
mod completer;
mod decoder;
pub mod encoder;
mod error;
pub mod expansion;
mod frozen;
mod inference;
mod loss;
pub mod mds;
mod mhsa_block;
pub mod mirror;
mod model;
pub mod msn;
mod net;
mod oracle;
mod pointwise;
mod pooled_head;
pub mod residual;
mod surface_input;
pub mod train;
pub mod visibility;

pub use align::{SnapReport, fuse_with_partial, snap_to_partial};
pub use atlasnet::{AtlasNet, AtlasNetEncoder};
pub use checkpoint::{
    load_checkpoint, load_training_checkpoint, save_checkpoint, save_training_checkpoint,
};
pub use completer::{Completer, FusedCompletion};
pub use decoder::{DecoderConfig, ManifoldDecoder, SeedKind};
pub use encoder::{
    ConcatPoolEncoder, Encoder, EncoderKind, EncoderWidths, PointNetEncoder, TmlpEncoder,
};
pub use error::{CompletionError, Result};
pub use expansion::{ExpansionPenalty, expansion_penalty};
pub use inference::{
    CENTER_OFFSET_KEY, INPUT_FRAME_ESTIMATED, INPUT_FRAME_KEY, INPUT_POINTS_KEY, InferenceSettings,
    SCALE_RATIO_KEY, complete_cloud, complete_cloud_dense, trained_in_estimated_frame,
};
pub use loss::Loss;
pub use mds::minimum_density_sampling;
pub use mirror::mirror_completion;
pub use model::{ModelConfig, TransSc};
pub use msn::{Msn, MsnConfig};
pub use net::{
    Architecture, CHECKPOINT_FORMAT, CONFIG_KEY, CompletionModel, CompletionNet, FORMAT_KEY,
    NetConfig, StepLosses, read_config,
};
pub use oracle::{oracle_from_mesh, oracle_from_points};
pub use residual::{ResidualNet, ResidualWidths};
pub use visibility::{Silhouette, VisibilityReport, fuse_by_visibility};
