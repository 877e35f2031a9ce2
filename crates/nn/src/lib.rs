//! The network engine of transsc-rs: layers with explicit forward and backward passes over
//! plain `f32` buffers, a parameter store, initialisers and the Adam optimiser, in the manner of
//! llm.c's `train_gpt2.c`.
//!
//! What it is for: training and running the completion networks on a CPU. Each layer is a pair
//! of functions, `*_forward`, which writes its output and whatever the backward pass needs, and
//! `*_backward`, which takes the upstream gradient and **adds** into the gradients of its inputs
//! and parameters (so fan-out and residual branches need no extra code; zero gradient buffers,
//! and call [`ParamStore::zero_grad`], before each backward pass). Shapes are explicit
//! arguments and every buffer length is checked against them: a mismatch is an
//! [`NnError::Shape`], never a panic. Thin layer structs ([`Linear`], [`BatchNorm1d`],
//! [`LayerNorm`], [`MultiHeadAttention`], ...) register their parameters in a [`ParamStore`]
//! under PyTorch's names and shapes and call those functions.
//!
//! [`BroadcastConcatLinear`] is the decoder's first layer over `latent ⊕ seed` computed without
//! the concatenation (the latent's product once per cloud, not once per point), with the same
//! parameters as the equivalent [`Linear`].
//!
//! Speed: matrix products go through faer (AVX2/AVX-512 kernels chosen at run time), except
//! attention's own products at 16- and 32-channel heads, which have register-tiled AVX-512
//! kernels (faer's tiles suit neither a depth of 16 nor 16 output columns); the attention
//! softmax uses the crate's own vector kernels, also dispatched at run time. Attention never
//! stores a `points × points` matrix: see [`attention`].
//!
//! What it is not for: point-cloud I/O and geometry (`transsc-cloud`), datasets, metrics and
//! losses (`transsc-metrics`), and the completion models themselves, which are assembled from
//! these layers in the `completion` crate.
//!
//! Conventions:
//! - Activations are row-major. A batch of point clouds is `[batch, points, channels]` with
//!   channels contiguous, so a point-wise layer (PyTorch's `Conv1d` with kernel 1, or `Linear`)
//!   over all `batch·points` points is one matrix product `[rows, c_in] × [c_in, c_out]`; the
//!   functions that do not care about clouds just take `rows = batch·points`.
//! - Weights use PyTorch's layout: a linear/1×1-conv weight is `[c_out, c_in]`.
//! - Parallelism is a [`Par`] argument: `Par::Seq`, or `Par::rayon(n)` for faer's products and
//!   the current rayon pool for the crate's own loops. Results are bit-identical for the same
//!   inputs and thread count (the crate's own loops are identical for any thread count).
//! - Nothing here knows about units; coordinates fed to the first layer are whatever the caller
//!   uses (metres in transsc-rs).
//!
//! ```
//! use nn::{Adam, AdamConfig, Linear, Par, ParamStore};
//!
//! // One linear layer, 3 → 2, fitted to one target by Adam on the squared error.
//! let mut store = ParamStore::new(0);
//! let layer = Linear::new(&mut store, "fc", 3, 2, true)?;
//! let config = AdamConfig { lr: 1e-2, ..AdamConfig::default() };
//! let mut adam = Adam::new(config, store.num_params())?;
//! let (x, target) = ([1.0f32, -2.0, 0.5], [0.3f32, -0.7]);
//! let mut y = [0.0f32; 2];
//! let mut losses = Vec::new();
//! for _ in 0..20 {
//!     layer.forward(&store, &x, &mut y, 1, Par::Seq)?;
//!     losses.push(y.iter().zip(&target).map(|(a, b)| (a - b) * (a - b)).sum::<f32>());
//!     let dy: Vec<f32> = y.iter().zip(&target).map(|(a, b)| 2.0 * (a - b)).collect();
//!     store.zero_grad();
//!     layer.backward(&mut store, &x, &dy, None, 1, Par::Seq)?;
//!     adam.step(&mut store, Par::Seq)?;
//! }
//! assert!(losses[19] < 0.5 * losses[0], "{losses:?}");
//! # Ok::<(), nn::NnError>(())
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

/// Asserts that `result` is an `Err` matching `pattern`, and says what it was otherwise
/// (unit tests).
#[cfg(test)]
macro_rules! assert_err {
    ($result:expr, $pattern:pat $(,)?) => {
        match $result {
            Err($pattern) => {}
            Err(other) => panic!("expected {}, got {other:?}", stringify!($pattern)),
            Ok(_) => panic!("expected {}, got Ok", stringify!($pattern)),
        }
    };
}

mod activation;
mod adam;
pub mod attention;
mod attention_kernels;
mod batch_norm;
mod combine;
mod error;
pub mod gemm;
pub mod infer;
mod init;
mod layer_norm;
mod linear;
mod linear_concat;
mod mha;
mod par;
mod params;
mod simd;

pub use activation::{
    apply_mask, dropout_backward, dropout_forward, dropout_residual_forward, relu_backward,
    relu_backward_in_place, relu_forward, relu_in_place, tanh_backward, tanh_forward,
    tanh_in_place,
};
pub use adam::{Adam, AdamConfig};
pub use attention::{AttentionShape, AttentionStats, attention_backward, attention_forward};
pub use batch_norm::{
    BatchNorm1d, BatchNormCache, BatchNormConfig, BatchNormTensors, batch_norm_act_forward,
    batch_norm_backward, batch_norm_forward, batch_norm_relu_backward,
};
pub use combine::{
    ChannelExtremes, add_backward, add_forward, broadcast_concat_backward,
    broadcast_concat_forward, broadcast_points_backward, broadcast_points_forward, concat_backward,
    concat_forward, fold_extremes, max_pool_points_backward, max_pool_points_forward,
};
pub use error::{NnError, Result};
pub use faer::Par;
pub use infer::{
    Epilogue, EpilogueActivation, INFER_QUERY_CHUNK, MhaScratch, attention_infer,
    linear_epilogue_forward, linear_epilogue_max_pool, max_into, residual_layer_norm,
};
pub use init::{FanMode, Init, Nonlinearity, fans};
pub use layer_norm::{LayerNorm, LayerNormCache, layer_norm_backward, layer_norm_forward};
pub use linear::{Linear, linear_backward, linear_forward};
pub use linear_concat::{
    BroadcastConcatLinear, ConcatShape, PointShape, broadcast_concat_linear_backward,
    broadcast_concat_linear_forward, broadcast_plus_local, broadcast_plus_local_from,
    local_columns_transposed, point_sums_and_local_products,
};
pub use mha::{DEFAULT_QUERY_CHUNK, MhaCache, MultiHeadAttention};
pub use params::{Buffer, Entry, Param, ParamStore, StoreParts, disjoint_mut};

/// Training or evaluation behaviour of BatchNorm and dropout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Batch statistics (and running-statistics updates); random dropout masks.
    Train,
    /// Running statistics; dropout is the identity.
    Eval,
}
