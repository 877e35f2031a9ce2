//! Whole-model parity with PyTorch: a tiny TransSC (TMLP and PointNet encoders, two flat-seed
//! surfaces) with the weights, input, dropout masks and seed points of
//! `fixtures/parity.safetensors`, written by `tools/parity_fixture.py` from PyTorch modules in
//! float64. Forward output, BatchNorm running statistics, Chamfer-L2 and EMD losses and their
//! output gradients, every parameter gradient, one Adam step and an evaluation-mode forward pass
//! must each match within 1e-4 relative: `max |ours − torch| / max |torch|` per tensor.
//!
//! The masks and seeds reach the model through its generator argument: the fixture stores the
//! `u32` words the script turned into them (rand 0.9's `random::<f32>()` is
//! `(next_u32() >> 8)·2⁻²⁴`), and [`Replay`] hands them out in order, one at a time or in bulk.

use completion::{DecoderConfig, EncoderKind, EncoderWidths, Loss, ModelConfig, SeedKind, TransSc};
use metrics::AuctionEmd;
use metrics::emd::emd_gradient;
use nalgebra::Point3;
use nn::{Adam, AdamConfig, Mode, Par};
use rand::RngCore;
use safetensors::SafeTensors;
use safetensors::tensor::Dtype;

const FIXTURE: &[u8] = include_bytes!("fixtures/parity.safetensors");
const TOLERANCE: f64 = 1e-4;
const BATCH: usize = 2;
const POINTS: usize = 64;
const TARGET_POINTS: usize = 48;
const OUTPUT_POINTS: usize = 32;

/// The script's configuration (its constants at the top).
fn config(encoder: EncoderKind) -> ModelConfig {
    ModelConfig {
        encoder,
        encoder_widths: EncoderWidths {
            point: vec![8, 16],
            latent: 32,
            heads: 8,
            feed_forward: 24,
            dropout: 0.1,
            // Unused by the MLP and TMLP encoders the fixture covers.
            ..EncoderWidths::paper()
        },
        decoder: DecoderConfig {
            surfaces: 2,
            seed: SeedKind::Flat,
            widths: [24, 16, 8],
            output_points: OUTPUT_POINTS,
        },
    }
}

/// A generator that returns the fixture's words in order and fails on anything else, so a
/// change in what or how much the model draws is caught.
struct Replay {
    words: Vec<u32>,
    next: usize,
}

impl Replay {
    fn new(words: Vec<u32>) -> Self {
        Replay { words, next: 0 }
    }

    fn exhausted(&self) -> bool {
        self.next == self.words.len()
    }
}

impl RngCore for Replay {
    fn next_u32(&mut self) -> u32 {
        let w = self.words.get(self.next).copied();
        self.next += 1;
        w.unwrap_or_else(|| {
            panic!(
                "the model drew more than the fixture's {} words",
                self.next - 1
            )
        })
    }

    fn next_u64(&mut self) -> u64 {
        panic!("the model drew a u64; the fixture replays only f32 draws (one u32 each)")
    }

    /// Whole words, little-endian, in order: what a block generator such as ChaCha hands
    /// `fill` for a `u32` slice (dropout draws its mask words that way).
    fn fill_bytes(&mut self, dest: &mut [u8]) {
        assert!(
            dest.len().is_multiple_of(4),
            "the model drew {} bytes; the fixture replays whole u32 words",
            dest.len()
        );
        for chunk in dest.chunks_exact_mut(4) {
            chunk.copy_from_slice(&self.next_u32().to_le_bytes());
        }
    }
}

struct Fixture<'a> {
    file: SafeTensors<'a>,
}

impl Fixture<'_> {
    fn tensor(&self, name: &str, dtype: Dtype) -> (Vec<usize>, Vec<[u8; 4]>, Vec<u8>) {
        let t = self
            .file
            .tensor(name)
            .unwrap_or_else(|_| panic!("fixture has no tensor `{name}`"));
        assert_eq!(t.dtype(), dtype, "fixture tensor `{name}`");
        let words = t
            .data()
            .chunks_exact(4)
            .map(|b| [b[0], b[1], b[2], b[3]])
            .collect();
        (t.shape().to_vec(), words, t.data().to_vec())
    }

    fn f32(&self, name: &str) -> Vec<f32> {
        let (_, w, _) = self.tensor(name, Dtype::F32);
        w.into_iter().map(f32::from_le_bytes).collect()
    }

    fn f32_shaped(&self, name: &str, shape: &[usize]) -> Vec<f32> {
        let (s, w, _) = self.tensor(name, Dtype::F32);
        assert_eq!(s, shape, "shape of fixture tensor `{name}`");
        w.into_iter().map(f32::from_le_bytes).collect()
    }

    fn u32(&self, name: &str) -> Vec<u32> {
        let (_, w, _) = self.tensor(name, Dtype::U32);
        w.into_iter().map(u32::from_le_bytes).collect()
    }

    fn scalar_f64(&self, name: &str) -> f64 {
        let (s, _, bytes) = self.tensor(name, Dtype::F64);
        assert_eq!(s, [1], "fixture tensor `{name}` is a scalar");
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes);
        f64::from_le_bytes(b)
    }

    fn count_with_prefix(&self, prefix: &str) -> usize {
        self.file
            .names()
            .iter()
            .filter(|n| n.starts_with(prefix))
            .count()
    }
}

/// `max |a − b| / max |b|` (b the reference), or infinity on a length mismatch.
fn relative_error(a: &[f32], b: &[f32]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let scale = b.iter().fold(0.0f64, |m, &v| m.max((v as f64).abs()));
    let diff = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (&x, &y)| m.max((x as f64 - y as f64).abs()));
    if diff.is_nan() {
        return f64::INFINITY;
    }
    diff / scale.max(1e-30)
}

/// Every comparison of one run, so a failure names all the tensors that are off, worst first.
#[derive(Default)]
struct Report {
    rows: Vec<(String, f64)>,
}

impl Report {
    fn compare(&mut self, name: impl Into<String>, ours: &[f32], torch: &[f32]) {
        self.rows.push((name.into(), relative_error(ours, torch)));
    }

    fn compare_scalar(&mut self, name: &str, ours: f64, torch: f64) {
        let err = (ours - torch).abs() / torch.abs().max(1e-30);
        self.rows.push((
            name.to_string(),
            if err.is_nan() { f64::INFINITY } else { err },
        ));
    }

    fn assert_within(mut self, what: &str) {
        self.rows.sort_by(|a, b| b.1.total_cmp(&a.1));
        let bad: Vec<_> = self
            .rows
            .iter()
            .filter(|r| r.1.is_nan() || r.1 > TOLERANCE)
            .collect();
        let worst: Vec<String> = self
            .rows
            .iter()
            .take(bad.len().max(6))
            .map(|(n, e)| format!("  {n}: {e:.3e}"))
            .collect();
        assert!(
            bad.is_empty(),
            "{what}: {} of {} tensors differ from PyTorch by more than {TOLERANCE:e} \
             (relative); worst:\n{}",
            bad.len(),
            self.rows.len(),
            worst.join("\n")
        );
        eprintln!(
            "{what}: {} tensors within {TOLERANCE:e}; worst:\n{}",
            self.rows.len(),
            worst.join("\n")
        );
    }
}

/// Builds the model and overwrites every parameter and buffer with the fixture's values,
/// checking that the fixture holds exactly the store's tensors with the store's shapes.
fn load_model(fx: &Fixture<'_>, variant: &str, kind: EncoderKind, par: Par) -> TransSc {
    let mut model = TransSc::new(config(kind), 0, par).unwrap();
    let params = model.store.param_entries().to_vec();
    let buffers = model.store.buffer_entries().to_vec();
    assert_eq!(
        fx.count_with_prefix(&format!("{variant}.param.")),
        params.len(),
        "{variant}: the fixture's parameters are not the model's"
    );
    assert_eq!(
        fx.count_with_prefix(&format!("{variant}.buffer.")),
        buffers.len(),
        "{variant}: the fixture's buffers are not the model's"
    );
    for e in &params {
        let v = fx.f32_shaped(&format!("{variant}.param.{}", e.name), &e.shape);
        model.store.values_mut()[e.offset..e.offset + e.len].copy_from_slice(&v);
    }
    for e in &buffers {
        let v = fx.f32_shaped(&format!("{variant}.buffer.{}", e.name), &e.shape);
        model.store.buffers_mut()[e.offset..e.offset + e.len].copy_from_slice(&v);
    }
    model
}

fn run(variant: &str, kind: EncoderKind, par: Par) {
    let fx = Fixture {
        file: SafeTensors::deserialize(FIXTURE).expect("the fixture is a safetensors file"),
    };
    let mut model = load_model(&fx, variant, kind, par);
    let v = |name: &str| format!("{variant}.{name}");
    let input = fx.f32_shaped(&v("input"), &[BATCH, POINTS, 3]);
    let target = fx.f32_shaped(&v("target"), &[BATCH, TARGET_POINTS, 3]);
    let mut report = Report::default();

    // Training-mode forward pass with the script's dropout masks and seed points.
    let mut rng = Replay::new(fx.u32(&v("rng_train")));
    let output = model
        .forward(&input, BATCH, POINTS, Mode::Train, &mut rng)
        .unwrap()
        .to_vec();
    assert!(
        rng.exhausted(),
        "{variant}: the forward pass drew fewer words than the script"
    );
    report.compare("output", &output, &fx.f32(&v("output")));
    for e in model.store.buffer_entries() {
        let ours = &model.store.buffers()[e.offset..e.offset + e.len];
        let name = format!("buffer_after.{}", e.name);
        report.compare(&name, ours, &fx.f32(&v(&name)));
    }

    // Chamfer-L2, then the backward pass from our own loss gradient.
    let (loss, d_output) = Loss::ChamferL2
        .evaluate(&output, &target, BATCH, OUTPUT_POINTS, TARGET_POINTS)
        .unwrap();
    report.compare_scalar(
        "loss_chamfer_l2",
        loss,
        fx.scalar_f64(&v("loss_chamfer_l2")),
    );
    report.compare("d_output", &d_output, &fx.f32(&v("d_output")));
    model.store.zero_grad();
    model.backward(&d_output).unwrap();
    // A linear bias followed by BatchNorm (training mode) has a zero gradient: the batch mean
    // removes it. PyTorch's float64 value is rounding noise (~1e-17), ours f32 noise, so their
    // ratio means nothing; such a tensor must instead be zero on the scale of the model's
    // gradients.
    let grad_scale = fx
        .file
        .names()
        .iter()
        .filter(|n| n.starts_with(&format!("{variant}.grad.")))
        .flat_map(|n| fx.f32(n))
        .fold(0.0f64, |m, g| m.max((g as f64).abs()));
    let mut zero_grad = Vec::new();
    for e in model.store.param_entries() {
        let ours = &model.store.grads()[e.offset..e.offset + e.len];
        let name = format!("grad.{}", e.name);
        let torch = fx.f32(&v(&name));
        let torch_max = torch.iter().fold(0.0f64, |m, &g| m.max((g as f64).abs()));
        if torch_max <= 1e-9 * grad_scale {
            let ours_max = ours.iter().fold(0.0f64, |m, &g| m.max((g as f64).abs()));
            report
                .rows
                .push((format!("{name} (zero in PyTorch)"), ours_max / grad_scale));
            zero_grad.push(e.name.clone());
        } else {
            report.compare(&name, ours, &torch);
        }
    }
    assert!(
        zero_grad.iter().all(|n| n.ends_with(".bias")),
        "{variant}: only biases before a BatchNorm may have a zero gradient, got {zero_grad:?}"
    );

    // EMD: Loss::Emd's auction against the script's exact (Hungarian) optimum, and the
    // gradient under the script's bijection (the auction is only ε-optimal, so on a near tie
    // it may pick another bijection of almost the same cost, with a different gradient).
    let emd_target = fx.f32_shaped(&v("emd_target"), &[BATCH, OUTPUT_POINTS, 3]);
    let auction = AuctionEmd::new(2e-5).unwrap();
    let (emd, _) = Loss::Emd(auction)
        .evaluate(&output, &emd_target, BATCH, OUTPUT_POINTS, OUTPUT_POINTS)
        .unwrap();
    report.compare_scalar("loss_emd", emd, fx.scalar_f64(&v("loss_emd")));
    let d_output_emd = fx.f32(&v("d_output_emd"));
    let assignment = fx.u32(&v("emd_assignment"));
    let points = |flat: &[f32]| -> Vec<Point3<f32>> {
        flat.chunks_exact(3)
            .map(|c| Point3::new(c[0], c[1], c[2]))
            .collect()
    };
    let n3 = OUTPUT_POINTS * 3;
    let d_fixed: Vec<f32> = (0..BATCH)
        .flat_map(|b| {
            let p = points(&output[b * n3..(b + 1) * n3]);
            let t = points(&emd_target[b * n3..(b + 1) * n3]);
            let a = &assignment[b * OUTPUT_POINTS..(b + 1) * OUTPUT_POINTS];
            emd_gradient(&p, &t, a).unwrap()
        })
        .flat_map(|g| [g.x, g.y, g.z].map(|c| c / BATCH as f32))
        .collect();
    report.compare("d_output_emd", &d_fixed, &d_output_emd);

    // Evaluation mode with the updated running statistics: no dropout draws, fresh seeds.
    let mut rng = Replay::new(fx.u32(&v("rng_eval")));
    let output_eval = model
        .forward(&input, BATCH, POINTS, Mode::Eval, &mut rng)
        .unwrap()
        .to_vec();
    assert!(
        rng.exhausted(),
        "{variant}: the eval pass drew fewer words than the script"
    );
    report.compare("output_eval", &output_eval, &fx.f32(&v("output_eval")));
    // The inference-only path, from the same generator words, against PyTorch as well.
    let mut rng = Replay::new(fx.u32(&v("rng_eval")));
    let output_infer = model.infer(&input, BATCH, POINTS, &mut rng).unwrap();
    assert!(
        rng.exhausted(),
        "{variant}: the inference path drew fewer words than the script"
    );
    report.compare("output_infer", &output_infer, &fx.f32(&v("output_eval")));

    // One Adam step (torch.optim.Adam with our defaults) from PyTorch's gradients, so the
    // step is checked on its own: Adam's first step is about lr·sign(g), which turns the f32
    // rounding of a near-zero gradient into a different step.
    for e in model.store.param_entries().to_vec() {
        let torch = fx.f32(&v(&format!("grad.{}", e.name)));
        model.store.grads_mut()[e.offset..e.offset + e.len].copy_from_slice(&torch);
    }
    let mut adam = Adam::new(AdamConfig::default(), model.store.num_params()).unwrap();
    adam.step(&mut model.store, par).unwrap();
    for e in model.store.param_entries() {
        let ours = &model.store.values()[e.offset..e.offset + e.len];
        let name = format!("adam_after.{}", e.name);
        report.compare(&name, ours, &fx.f32(&v(&name)));
    }

    report.assert_within(&format!("{variant} ({par:?})"));
}

#[test]
fn fixture_matches_this_test_configuration() {
    let file = SafeTensors::read_metadata(FIXTURE).unwrap().1;
    let config = file
        .metadata()
        .as_ref()
        .and_then(|m| m.get("config"))
        .expect("the fixture records its configuration")
        .clone();
    for field in [
        "\"batch\": 2,",
        "\"points\": 64,",
        "\"target_points\": 48,",
        "\"heads\": 8,",
        "\"dropout\": 0.1,",
        "\"surfaces\": 2,",
        "\"output_points\": 32,",
        "\"seed\": \"flat\",",
    ] {
        assert!(
            config.contains(field),
            "fixture config {config} lacks {field}"
        );
    }
}

#[test]
fn tmlp_matches_pytorch() {
    run("tmlp", EncoderKind::Tmlp, Par::Seq);
}

#[test]
fn pointnet_matches_pytorch() {
    run("pointnet", EncoderKind::PointNet, Par::Seq);
}

#[test]
fn tmlp_matches_pytorch_on_two_threads() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| run("tmlp", EncoderKind::Tmlp, Par::rayon(2)));
}
