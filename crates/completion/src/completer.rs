//! One call per job: [`Completer::load`] a model once, then [`Completer::complete`] clouds in
//! metres. It is [`CompletionNet::load`], [`InferenceSettings::from_metadata`] and
//! [`complete_cloud`] glued together, with the thread count set in one place
//! ([`Completer::with_threads`]) for both the network's loops and the resampling around it.

use std::path::Path;

use cloud::PointCloud;
use nalgebra::Point3;
use nn::Par;

use crate::align::{SnapReport, snap_to_partial};
use crate::visibility::{Silhouette, VisibilityReport, fuse_by_visibility};

use crate::error::{Result, invalid};
use crate::inference::{InferenceSettings, complete_cloud, complete_cloud_dense};
use crate::net::CompletionNet;

/// What [`Completer::complete_fused`] gives: the fused cloud and how it was made.
#[derive(Debug, Clone)]
pub struct FusedCompletion {
    /// The seen points first (all of them, in their order), then the kept completion
    /// points, metres.
    pub cloud: PointCloud,
    /// How far the completion was moved onto the seen points.
    pub snap: SnapReport,
    /// Which completion points the view ruled out.
    pub visibility: VisibilityReport,
}

/// A loaded model ready to complete partial clouds (metres in, metres out).
pub struct Completer {
    net: CompletionNet,
    settings: InferenceSettings,
    /// The network was trained on inputs in the estimated frame
    /// ([`crate::trained_in_estimated_frame`]).
    estimated_frame: bool,
    /// `None`: one thread, the caller's.
    pool: Option<rayon::ThreadPool>,
}

impl Completer {
    /// Loads a model (`models/transsc-cpu.safetensors`, an `export-model` output, or a
    /// training checkpoint) with the normalisation it was trained with; one thread.
    ///
    /// Errors: the file is missing, not a checkpoint of this crate, or lacks its
    /// inference settings (each names the file).
    pub fn load(path: &Path) -> Result<Completer> {
        let (net, metadata) = CompletionNet::load(path, Par::Seq)?;
        let settings = InferenceSettings::from_metadata(&metadata, path)?;
        Ok(Completer {
            net,
            settings,
            estimated_frame: crate::inference::trained_in_estimated_frame(&metadata),
            pool: None,
        })
    }

    /// The same model running on `threads` worker threads (1: the caller's thread). The
    /// output does not depend on the count.
    pub fn with_threads(mut self, threads: usize) -> Result<Completer> {
        if threads == 0 {
            return Err(invalid("threads", "expected at least 1"));
        }
        if threads == 1 {
            self.net.set_par(Par::Seq);
            self.pool = None;
            return Ok(self);
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| invalid("threads", e.to_string()))?;
        self.net.set_par(Par::rayon(threads));
        self.pool = Some(pool);
        Ok(self)
    }

    /// Completes `partial` (metres, finite, with some extent): the network's
    /// [`CompletionNet::output_points`] points in the partial's frame, metres. `seed` fixes
    /// the input resampling and the decoder's seed points.
    pub fn complete(&self, partial: &PointCloud, seed: u64) -> Result<PointCloud> {
        self.run(|| complete_cloud(&self.net, &self.settings, partial, seed))
    }

    /// [`Completer::complete`] repeated with seeds `seed, seed + 1, …` until at least
    /// `min_points` (the same predicted surfaces sampled more densely).
    pub fn complete_dense(
        &self,
        partial: &PointCloud,
        seed: u64,
        min_points: usize,
    ) -> Result<PointCloud> {
        self.run(|| complete_cloud_dense(&self.net, &self.settings, partial, seed, min_points))
    }

    /// The first two steps of [`Completer::complete_fused`]: the completion, as dense as
    /// `partial` ([`Completer::complete_dense`]), snapped onto it ([`crate::snap_to_partial`]),
    /// with how far it moved. For callers that fuse it more than one way. Metres.
    pub fn complete_snapped(
        &self,
        partial: &PointCloud,
        seed: u64,
    ) -> Result<(PointCloud, SnapReport)> {
        let completed = self.complete_dense(partial, seed, partial.len())?;
        snap_to_partial(&completed, partial)
    }

    /// The whole single-view job: the completion, as dense as `partial`
    /// ([`Completer::complete_dense`]), snapped onto it ([`crate::snap_to_partial`]) and fused
    /// with it by what a camera at `viewpoint` could see ([`crate::fuse_by_visibility`] with
    /// [`crate::visibility::DEFAULT_MARGIN_M`]): the seen points as measured, the completion
    /// only where the view could not see. All in the partial's frame, metres.
    ///
    /// Completion points outside the seen silhouette are kept ([`Silhouette::Partial`]);
    /// [`Completer::complete_fused_in`] says when the partial is the whole silhouette.
    pub fn complete_fused(
        &self,
        partial: &PointCloud,
        viewpoint: &Point3<f32>,
        seed: u64,
    ) -> Result<FusedCompletion> {
        self.complete_fused_in(partial, viewpoint, Silhouette::Partial, seed)
    }

    /// [`Completer::complete_fused`] for a partial that is `silhouette` of the object's:
    /// [`Silhouette::Whole`] (a lone object wholly inside the image) also drops the
    /// completion points outside the seen silhouette.
    pub fn complete_fused_in(
        &self,
        partial: &PointCloud,
        viewpoint: &Point3<f32>,
        silhouette: Silhouette,
        seed: u64,
    ) -> Result<FusedCompletion> {
        let (snapped, snap) = self.complete_snapped(partial, seed)?;
        let (cloud, visibility) = fuse_by_visibility(
            &snapped,
            partial,
            viewpoint,
            crate::visibility::DEFAULT_MARGIN_M,
            silhouette,
        )?;
        Ok(FusedCompletion {
            cloud,
            snap,
            visibility,
        })
    }

    /// Whether the network was trained on inputs in the frame [`InferenceSettings`] estimates
    /// from a partial (new checkpoints are), rather than in the dataset's stored frame; an
    /// evaluation on stored pairs feeds it the same way.
    pub fn trained_in_estimated_frame(&self) -> bool {
        self.estimated_frame
    }

    /// The network.
    pub fn net(&self) -> &CompletionNet {
        &self.net
    }

    /// The normalisation and input size the model was trained with.
    pub fn settings(&self) -> &InferenceSettings {
        &self.settings
    }

    fn run<T: Send>(&self, job: impl FnOnce() -> Result<T> + Send) -> Result<T> {
        match &self.pool {
            Some(pool) => pool.install(job),
            None => job(),
        }
    }
}
