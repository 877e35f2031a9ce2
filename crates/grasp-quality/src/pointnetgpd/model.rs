//! The PointNetGPD network: its configuration, forward and backward passes over flat `f32`
//! buffers, a training step with Adam, class probabilities and the per-grasp score.
//!
//! Layout: a batch of grasps is `[batch, points, 3]` row-major (hand-frame coordinates in
//! metres, `points` = [`PointNetGpdConfig::points`] per grasp); logits and probabilities are
//! `[batch, n_classes]`. Parameter names follow PointNetGPD's PyTorch module
//! (`feat.conv1.weight`, `feat.bn1.running_mean`, `fc1.weight`, `bn1.weight`, ..., `fc3.bias`),
//! with Linear weights `[c_out, c_in]` (a converter from `Conv1d` adds a trailing 1).

use nalgebra::Point3;
use nn::{Adam, AdamConfig, BatchNorm1d, BatchNormCache, Linear, Mode, Par, ParamStore};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::crop::resample_to;
use super::error::{PointNetGpdError, Result, invalid_config, invalid_input};
use super::loss::{softmax, softmax_cross_entropy};

/// Everything that fixes a PointNetGPD network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointNetGpdConfig {
    /// Points per grasp the network takes (PointNetGPD: 750 for one view, 1000 otherwise).
    pub points: usize,
    /// Number of quality classes, at least 2 (PointNetGPD: 2 or 3); class 0 is the worst.
    pub n_classes: usize,
    /// Output widths of the point-wise layers (PointNet: `[64, 128, 1024]`); the last one is
    /// max-pooled into the global feature.
    pub point_widths: Vec<usize>,
    /// Output widths of the hidden head layers (PointNet: `[512, 256]`).
    pub head_widths: Vec<usize>,
    /// Dropout probability before the last layer (PointNet's place); PointNetGPD uses none.
    pub dropout: f32,
    /// Adam's learning rate (PointNetGPD: 0.005, halved every 30 epochs by the training loop).
    pub learning_rate: f32,
}

impl PointNetGpdConfig {
    /// PointNetGPD's network for `n_classes` classes and `points` points per grasp.
    pub fn paper(points: usize, n_classes: usize) -> Self {
        PointNetGpdConfig {
            points,
            n_classes,
            point_widths: vec![64, 128, 1024],
            head_widths: vec![512, 256],
            dropout: 0.0,
            learning_rate: 0.005,
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        if self.points == 0 {
            return Err(invalid_config("points", "need at least 1 point per grasp"));
        }
        if self.n_classes < 2 || self.n_classes > 256 {
            return Err(invalid_config(
                "n_classes",
                format!(
                    "need 2 to 256 classes (labels are u8), got {}",
                    self.n_classes
                ),
            ));
        }
        if self.point_widths.is_empty() {
            return Err(invalid_config(
                "point_widths",
                "need at least one point-wise layer",
            ));
        }
        for (field, widths) in [
            ("point_widths", &self.point_widths),
            ("head_widths", &self.head_widths),
        ] {
            if widths.contains(&0) {
                return Err(invalid_config(
                    field,
                    format!("widths must be ≥ 1, got {widths:?}"),
                ));
            }
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(invalid_config(
                "dropout",
                format!("must be in [0, 1), got {}", self.dropout),
            ));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate >= 0.0) {
            return Err(invalid_config(
                "learning_rate",
                format!("must be finite and ≥ 0, got {}", self.learning_rate),
            ));
        }
        Ok(())
    }
}

/// `Linear → [BatchNorm1d] → [ReLU]` and what its backward pass needs.
#[derive(Clone, Debug)]
struct Dense {
    linear: Linear,
    bn: Option<BatchNorm1d>,
    relu: bool,
    /// Linear output.
    z: Vec<f32>,
    /// Layer output.
    out: Vec<f32>,
    cache: BatchNormCache,
}

impl Dense {
    fn new(
        store: &mut ParamStore,
        linear: &str,
        bn: Option<&str>,
        widths: [usize; 2],
        relu: bool,
    ) -> Result<Self> {
        let linear = Linear::new(store, linear, widths[0], widths[1], true)?;
        let bn = bn
            .map(|name| BatchNorm1d::new(store, name, widths[1]))
            .transpose()?;
        Ok(Dense {
            linear,
            bn,
            relu,
            z: Vec::new(),
            out: Vec::new(),
            cache: BatchNormCache::default(),
        })
    }

    fn forward(
        &mut self,
        store: &mut ParamStore,
        x: &[f32],
        rows: usize,
        mode: Mode,
        par: Par,
    ) -> Result<()> {
        self.z.resize(rows * self.linear.c_out, 0.0);
        self.linear.forward(store, x, &mut self.z, rows, par)?;
        self.out.resize(self.z.len(), 0.0);
        match &self.bn {
            Some(bn) => bn.forward(
                store,
                &self.z,
                &mut self.out,
                &mut self.cache,
                rows,
                mode,
                par,
            )?,
            None => self.out.copy_from_slice(&self.z),
        }
        if self.relu {
            nn::relu_in_place(&mut self.out, par);
        }
        Ok(())
    }

    /// Adds parameter gradients into the store and, if given, the input's gradient into `d_x`.
    fn backward(
        &self,
        store: &mut ParamStore,
        x: &[f32],
        d_out: &[f32],
        d_x: Option<&mut [f32]>,
        rows: usize,
        par: Par,
    ) -> Result<()> {
        let d_act = if self.relu {
            let mut d = vec![0.0; d_out.len()];
            nn::relu_backward(&mut d, d_out, &self.out, par)?;
            d
        } else {
            d_out.to_vec()
        };
        let d_z = match &self.bn {
            Some(bn) => {
                let mut d = vec![0.0; d_act.len()];
                bn.backward(store, &self.z, &d_act, Some(&mut d), &self.cache, rows, par)?;
                d
            }
            None => d_act,
        };
        self.linear.backward(store, x, &d_z, d_x, rows, par)?;
        Ok(())
    }
}

/// Runs `layers` in sequence from `input [rows, c_in]`.
fn forward_stack(
    layers: &mut [Dense],
    store: &mut ParamStore,
    input: &[f32],
    rows: usize,
    mode: Mode,
    par: Par,
) -> Result<()> {
    for i in 0..layers.len() {
        let (before, rest) = layers.split_at_mut(i);
        let x = before.last().map_or(input, |l| l.out.as_slice());
        rest[0].forward(store, x, rows, mode, par)?;
    }
    Ok(())
}

/// Backward through `layers` from the top's gradient; returns the input's gradient if asked.
fn backward_stack(
    layers: &[Dense],
    store: &mut ParamStore,
    input: &[f32],
    d_top: Vec<f32>,
    rows: usize,
    want_d_input: bool,
    par: Par,
) -> Result<Option<Vec<f32>>> {
    let mut d = d_top;
    for i in (0..layers.len()).rev() {
        let x = if i == 0 {
            input
        } else {
            layers[i - 1].out.as_slice()
        };
        if i == 0 && !want_d_input {
            layers[i].backward(store, x, &d, None, rows, par)?;
            return Ok(None);
        }
        let mut d_x = vec![0.0; x.len()];
        layers[i].backward(store, x, &d, Some(&mut d_x), rows, par)?;
        d = d_x;
    }
    Ok(Some(d))
}

/// What the last forward pass kept.
#[derive(Clone, Debug, Default)]
struct Forward {
    batch: usize,
    mode: Option<Mode>,
    input: Vec<f32>,
    pooled: Vec<f32>,
    argmax: Vec<u32>,
    mask: Vec<f32>,
    dropped: Vec<f32>,
    logits: Vec<f32>,
}

/// A PointNetGPD classifier: parameters, Adam state and the buffers of the last pass.
#[derive(Clone, Debug)]
pub struct PointNetGpd {
    config: PointNetGpdConfig,
    store: ParamStore,
    adam: Adam,
    point_layers: Vec<Dense>,
    head_layers: Vec<Dense>,
    classifier: Dense,
    dropout_rng: ChaCha8Rng,
    par: Par,
    pass: Forward,
}

/// Seed stream of the dropout masks, apart from the parameters' initialisation.
const DROPOUT_STREAM: u64 = 0xD50F;

impl PointNetGpd {
    /// A network with parameters initialised from `seed` (PyTorch's default initialisation)
    /// and fresh Adam state; single-threaded until [`set_par`](Self::set_par).
    pub fn new(config: PointNetGpdConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut store = ParamStore::new(seed);
        let mut point_layers = Vec::new();
        let mut c = 3;
        let n = config.point_widths.len();
        for (i, &w) in config.point_widths.iter().enumerate() {
            let idx = i + 1;
            let relu = i + 1 < n;
            point_layers.push(Dense::new(
                &mut store,
                &format!("feat.conv{idx}"),
                Some(&format!("feat.bn{idx}")),
                [c, w],
                relu,
            )?);
            c = w;
        }
        let mut head_layers = Vec::new();
        for (i, &w) in config.head_widths.iter().enumerate() {
            let idx = i + 1;
            head_layers.push(Dense::new(
                &mut store,
                &format!("fc{idx}"),
                Some(&format!("bn{idx}")),
                [c, w],
                true,
            )?);
            c = w;
        }
        let last = format!("fc{}", config.head_widths.len() + 1);
        let classifier = Dense::new(&mut store, &last, None, [c, config.n_classes], false)?;
        let adam = Adam::new(
            AdamConfig {
                lr: config.learning_rate,
                ..AdamConfig::default()
            },
            store.num_params(),
        )?;
        let mut dropout_rng = ChaCha8Rng::seed_from_u64(seed);
        dropout_rng.set_stream(DROPOUT_STREAM);
        Ok(PointNetGpd {
            config,
            store,
            adam,
            point_layers,
            head_layers,
            classifier,
            dropout_rng,
            par: Par::Seq,
            pass: Forward::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PointNetGpdConfig {
        &self.config
    }
    /// Parameters, gradients and running statistics.
    pub fn store(&self) -> &ParamStore {
        &self.store
    }
    /// Parameters, mutably (loading weights, finite-difference checks).
    pub fn store_mut(&mut self) -> &mut ParamStore {
        &mut self.store
    }
    /// The optimiser.
    pub fn adam(&self) -> &Adam {
        &self.adam
    }
    /// The optimiser, mutably (learning-rate schedules change `config.lr`).
    pub fn adam_mut(&mut self) -> &mut Adam {
        &mut self.adam
    }
    /// Parallelism of the matrix products and of the nn crate's loops.
    pub fn set_par(&mut self, par: Par) {
        self.par = par;
    }
    /// Restarts the dropout masks' random stream (same seed ⇒ same masks).
    pub fn reseed_dropout(&mut self, seed: u64) {
        self.dropout_rng = ChaCha8Rng::seed_from_u64(seed);
        self.dropout_rng.set_stream(DROPOUT_STREAM);
    }

    fn check_batch(&self, points: &[f32], batch: usize) -> Result<()> {
        let n = self.config.points;
        let expected = n
            .checked_mul(3)
            .and_then(|v| v.checked_mul(batch))
            .ok_or_else(|| {
                invalid_input(
                    "batch",
                    format!("{batch} grasps of {n} points overflow usize"),
                )
            })?;
        if batch == 0 || points.len() != expected {
            return Err(invalid_input(
                "points",
                format!(
                    "{} values, expected {expected} for [batch={batch}, points={n}, 3] (batch ≥ 1)",
                    points.len()
                ),
            ));
        }
        if let Some(i) = points.iter().position(|v| !v.is_finite()) {
            return Err(invalid_input(
                format!("grasp {}", i / (3 * n)),
                format!(
                    "coordinate {} of point {} is not finite",
                    i % 3,
                    (i / 3) % n
                ),
            ));
        }
        Ok(())
    }

    /// Logits `[batch, n_classes]` of `points [batch, points, 3]` (hand frame, metres). Training
    /// mode uses batch statistics (and updates the running ones), draws dropout masks, and needs
    /// `batch ≥ 2` when there are head layers (batch norm over one value is undefined).
    pub fn forward(&mut self, mode: Mode, points: &[f32], batch: usize) -> Result<&[f32]> {
        self.check_batch(points, batch)?;
        let (n, par) = (self.config.points, self.par);
        if mode == Mode::Train && batch < 2 && !self.head_layers.is_empty() {
            return Err(invalid_input(
                "batch",
                "training needs at least 2 grasps per batch",
            ));
        }
        let pass = &mut self.pass;
        pass.mode = None;
        pass.input.clear();
        pass.input.extend_from_slice(points);
        forward_stack(
            &mut self.point_layers,
            &mut self.store,
            &pass.input,
            batch * n,
            mode,
            par,
        )?;
        let top = self
            .point_layers
            .last()
            .ok_or(PointNetGpdError::NoForward)?;
        let c = top.linear.c_out;
        pass.pooled.resize(batch * c, 0.0);
        nn::max_pool_points_forward(
            &mut pass.pooled,
            &mut pass.argmax,
            &top.out,
            batch,
            n,
            c,
            par,
        )?;
        forward_stack(
            &mut self.head_layers,
            &mut self.store,
            &pass.pooled,
            batch,
            mode,
            par,
        )?;
        let head_out = self
            .head_layers
            .last()
            .map_or(pass.pooled.as_slice(), |l| l.out.as_slice());
        pass.dropped.resize(head_out.len(), 0.0);
        nn::dropout_forward(
            &mut pass.dropped,
            &mut pass.mask,
            head_out,
            self.config.dropout,
            mode,
            &mut self.dropout_rng,
        )?;
        self.classifier
            .forward(&mut self.store, &pass.dropped, batch, mode, par)?;
        pass.logits.clone_from(&self.classifier.out);
        pass.batch = batch;
        pass.mode = Some(mode);
        Ok(&pass.logits)
    }

    /// Adds the gradient of a loss into the store's gradients, given the loss's gradient with
    /// respect to the last forward pass's logits (`[batch, n_classes]`). Call
    /// [`ParamStore::zero_grad`] first.
    pub fn backward(&mut self, d_logits: &[f32]) -> Result<()> {
        let pass = &self.pass;
        if pass.mode.is_none() {
            return Err(PointNetGpdError::NoForward);
        }
        let (batch, n, par) = (pass.batch, self.config.points, self.par);
        if d_logits.len() != pass.logits.len() {
            return Err(invalid_input(
                "d_logits",
                format!(
                    "{} values, expected {} ([batch={batch}, classes={}])",
                    d_logits.len(),
                    pass.logits.len(),
                    self.config.n_classes
                ),
            ));
        }
        let mut d_dropped = vec![0.0; pass.dropped.len()];
        self.classifier.backward(
            &mut self.store,
            &pass.dropped,
            d_logits,
            Some(&mut d_dropped),
            batch,
            par,
        )?;
        let mut d_head = vec![0.0; d_dropped.len()];
        nn::dropout_backward(&mut d_head, &d_dropped, &pass.mask, Par::Seq)?;
        let d_pooled = backward_stack(
            &self.head_layers,
            &mut self.store,
            &pass.pooled,
            d_head,
            batch,
            true,
            par,
        )?
        .ok_or(PointNetGpdError::NoForward)?;
        let top = self
            .point_layers
            .last()
            .ok_or(PointNetGpdError::NoForward)?;
        let c = top.linear.c_out;
        let mut d_top = vec![0.0; batch * n * c];
        nn::max_pool_points_backward(&mut d_top, &d_pooled, &pass.argmax, batch, n, c)?;
        backward_stack(
            &self.point_layers,
            &mut self.store,
            &pass.input,
            d_top,
            batch * n,
            false,
            par,
        )?;
        Ok(())
    }

    /// One training step on `points [batch, points, 3]` with one label per grasp: forward in
    /// training mode, mean softmax cross-entropy, backward, Adam update. Returns the batch's
    /// loss before the update (nats per grasp) and how many grasps the pre-update logits
    /// classified correctly.
    pub fn train_step(&mut self, points: &[f32], labels: &[u8]) -> Result<(f64, usize)> {
        let batch = labels.len();
        let k = self.config.n_classes;
        self.forward(Mode::Train, points, batch)?;
        let mut d_logits = vec![0.0; batch * k];
        let loss = softmax_cross_entropy(&self.pass.logits, labels, k, Some(&mut d_logits))?;
        let correct = argmax_rows(&self.pass.logits, k)
            .zip(labels)
            .filter(|(p, l)| *p == **l as usize)
            .count();
        self.store.zero_grad();
        self.backward(&d_logits)?;
        self.adam.step(&mut self.store, self.par)?;
        Ok((loss, correct))
    }

    /// Class probabilities `[batch, n_classes]` of `points [batch, points, 3]` in evaluation mode.
    pub fn predict(&mut self, points: &[f32], batch: usize) -> Result<Vec<f32>> {
        let k = self.config.n_classes;
        let logits = self.forward(Mode::Eval, points, batch)?;
        softmax(logits, k)
    }

    /// The quality of one grasp from the points of its closing region in the hand frame (as
    /// [`crop_closing_region`](super::crop_closing_region) gives them): the points are
    /// resampled to [`PointNetGpdConfig::points`] with `seed`, and the score is the expected
    /// class level `Σₖ P(k)·k / (n_classes − 1)`, in [0, 1]. For two classes that is P(good),
    /// PointNetGPD's ranking score. Errors when there are no points.
    pub fn score(&mut self, grasp_points: &[Point3<f32>], seed: u64) -> Result<f32> {
        Ok(self
            .score_batch(&[grasp_points], seed)?
            .first()
            .copied()
            .unwrap_or(0.0))
    }

    /// [`score`](Self::score) for several grasps, in batched passes of 16 (grasp `i` resampled
    /// with `seed + i`).
    pub fn score_batch(&mut self, grasps: &[&[Point3<f32>]], seed: u64) -> Result<Vec<f32>> {
        let n = self.config.points;
        let k = self.config.n_classes;
        let scale = 1.0 / (k - 1) as f32;
        let mut scores = Vec::with_capacity(grasps.len());
        // Passes of at most SCORE_CHUNK grasps: the forward pass keeps two `points × 1024`
        // activations per grasp (8 MB at 1000 points), which a whole candidate set would
        // multiply into gigabytes.
        for (c, chunk) in grasps.chunks(SCORE_CHUNK).enumerate() {
            let mut flat = Vec::with_capacity(chunk.len() * n * 3);
            for (j, g) in chunk.iter().enumerate() {
                let i = c * SCORE_CHUNK + j;
                let pts = resample_to(g, n, seed.wrapping_add(i as u64))
                    .map_err(|e| invalid_input(format!("grasp {i}"), e.to_string()))?;
                flat.extend(pts.iter().flat_map(|p| [p.x, p.y, p.z]));
            }
            let probs = self.predict(&flat, chunk.len())?;
            scores.extend(probs.chunks_exact(k).map(|row| {
                row.iter()
                    .enumerate()
                    .map(|(c, &p)| p * c as f32 * scale)
                    .sum::<f32>()
            }));
        }
        Ok(scores)
    }
}

/// Grasps per forward pass of [`PointNetGpd::score_batch`].
const SCORE_CHUNK: usize = 16;

/// The index of each row's largest value (the first on ties).
pub(crate) fn argmax_rows(values: &[f32], k: usize) -> impl Iterator<Item = usize> + '_ {
    values.chunks_exact(k.max(1)).map(|row| {
        row.iter()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |(bi, bv), (i, &v)| {
                if v > bv { (i, v) } else { (bi, bv) }
            })
            .0
    })
}
