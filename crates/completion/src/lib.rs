//! TransSC's point-cloud completion networks, on the CPU, built from the `nn` crate's layers:
//! encoders (the paper's MLP baseline and its Transformer-based TMLP), the manifold-based
//! decoder with flat/spatial/gaussian/zero seeds, the whole [`TransSc`] model with an explicit
//! forward and backward pass, and EMD / Chamfer training losses.
//!
//! What it is for: training a completion network on pairs of (partial, complete) clouds that
//! have already been normalised into the unit sphere (`cloud::normalize::UnitSphereNormalization`
//! fitted on the complete cloud), and running it to complete partial views. Inputs are
//! `[batch, points, 3]` row-major `f32` buffers; outputs are `[batch, output_points, 3]` with
//! every coordinate in [-1, 1] (a tanh ends the decoder). Coordinates are the normalised,
//! dimensionless ones; `UnitSphereNormalization::undo` maps a completion back to metres.
//!
//! What it is not for: data loading, mesh rendering and normalisation (`transsc-cloud`),
//! evaluation metrics beyond the losses (`transsc-metrics`), the layers and the optimiser
//! (`transsc-nn`), and command-line training (`xtask`). Not yet here: the CMLP and MSF
//! encoders, the AtlasNet and MSN baselines.
//!
//! Every random step (decoder seeds, dropout masks) draws from a generator the caller passes,
//! and parameters initialise from a seed, so the same seeds and thread count give the same
//! bytes. Backward passes *add* into the store's gradients, as in `nn`.

pub mod atlasnet;
mod checkpoint;
pub mod cmlp;
mod decoder;
pub mod encoder;
mod error;
pub mod expansion;
mod loss;
pub mod mds;
mod mhsa_block;
mod model;
pub mod msn;
mod net;
mod oracle;
mod pointwise;
pub mod residual;

pub use atlasnet::{AtlasNet, AtlasNetEncoder};
pub use checkpoint::{
    load_checkpoint, load_training_checkpoint, save_checkpoint, save_training_checkpoint,
};
pub use decoder::{DecoderConfig, ManifoldDecoder, SeedKind};
pub use encoder::{
    ConcatPoolEncoder, Encoder, EncoderKind, EncoderWidths, PointNetEncoder, TmlpEncoder,
};
pub use error::{CompletionError, Result};
pub use expansion::{ExpansionPenalty, expansion_penalty};
pub use loss::Loss;
pub use mds::minimum_density_sampling;
pub use model::{ModelConfig, TransSc};
pub use msn::{Msn, MsnConfig};
pub use net::{
    Architecture, CHECKPOINT_FORMAT, CONFIG_KEY, CompletionNet, FORMAT_KEY, NetConfig, StepLosses,
    read_config,
};
pub use oracle::{oracle_from_mesh, oracle_from_points};
pub use residual::{ResidualNet, ResidualWidths};
