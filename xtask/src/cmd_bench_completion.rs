//! `cargo xtask bench-completion`: speed and peak memory of the TransSC network at the paper's
//! sizes, side by side with `tools/bench_pytorch.py` (same architecture, shapes, loss and
//! thread count, same JSON keys).
//!
//! Each measurement runs in a child process of this binary (`--phase`), so each peak resident
//! size (`VmHWM`) is that phase's own and not the high-water mark of an earlier phase.

use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail};

use crate::output::vm_hwm_mb;
use clap::{Args, ValueEnum};
use completion::{EncoderKind, Loss, ModelConfig, SeedKind, TransSc};
use indicatif::{ProgressBar, ProgressStyle};
use metrics::emd::AuctionEmd;
use nn::{Adam, AdamConfig, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::output::{MarkdownTable, worker_pool};

#[derive(Args)]
#[command(after_help = "Example:\n  cargo xtask bench-completion --json\n  \
python3 tools/bench_pytorch.py          # the PyTorch baseline, same keys\n\n\
train_step_s: median seconds of one training step at --batch (training-mode forward,\n\
Chamfer-L2 loss, backward, Adam). infer_s: median seconds of one inference pass at --batch\n\
(TransSc::infer, the evaluation-mode network with nothing kept for backward). peak_rss_mb: peak resident memory (VmHWM, MiB) of a process running\n\
training steps at --mem-batch; infer_peak_rss_mb that of a process running only inference\n\
at --batch. train_step_cpu_s and infer_cpu_s are the same steps' median CPU seconds (all\n\
threads), steadier than wall time on a loaded machine. The loss is Chamfer-L2 on both sides because PyTorch has no CPU EMD;\n\
--emd adds train_step_emd_s, our step with the paper's EMD (auction, ε = 1e-3).")]
pub struct BenchCompletionArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Clouds per batch for the timed phases.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Points per input (and target) cloud.
    #[arg(long, default_value_t = 2048)]
    points: usize,
    /// Threads: the rayon pool and the matrix products.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Timed steps per phase (the median is printed).
    #[arg(long, default_value_t = 5)]
    steps: usize,
    /// Untimed steps before the timed ones.
    #[arg(long, default_value_t = 1)]
    warmup: usize,
    /// Clouds per batch of the peak-memory training phase.
    #[arg(long, default_value_t = 16)]
    mem_batch: usize,
    /// Skip the peak-memory training phase (peak_rss_mb is then null).
    #[arg(long)]
    no_mem: bool,
    /// Also time a training step with the EMD loss (train_step_emd_s).
    #[arg(long)]
    emd: bool,
    /// Encoder.
    #[arg(long, value_enum, default_value_t = EncoderArg::Tmlp)]
    encoder: EncoderArg,
    /// Decoder seed sampler.
    #[arg(long, value_enum, default_value_t = SeedArg::Flat)]
    seed: SeedArg,
    /// Internal: run one measurement in this process and print it.
    #[arg(long, value_enum, hide = true)]
    phase: Option<Phase>,
}

#[derive(Clone, Copy, ValueEnum)]
enum EncoderArg {
    Tmlp,
    Pointnet,
}

#[derive(Clone, Copy, ValueEnum)]
enum SeedArg {
    Flat,
    Spatial,
    Gauss,
    Zero,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Phase {
    Train,
    TrainEmd,
    Infer,
    TrainMem,
}

impl Phase {
    fn flag(self) -> &'static str {
        match self {
            Phase::Train => "train",
            Phase::TrainEmd => "train-emd",
            Phase::Infer => "infer",
            Phase::TrainMem => "train-mem",
        }
    }
}

/// What one child process prints.
#[derive(Serialize, Deserialize)]
struct PhaseResult {
    seconds: f64,
    cpu_seconds: f64,
    peak_rss_mb: f64,
}

/// The JSON printed by `--json`; the first three keys are the interface shared with
/// `tools/bench_pytorch.py`.
#[derive(Serialize)]
struct Report {
    train_step_s: f64,
    infer_s: f64,
    peak_rss_mb: Option<f64>,
    train_step_cpu_s: f64,
    infer_cpu_s: f64,
    infer_peak_rss_mb: f64,
    train_peak_rss_mb: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    train_step_emd_s: Option<f64>,
    batch: usize,
    points: usize,
    mem_batch: usize,
    threads: usize,
    encoder: &'static str,
    loss: &'static str,
}

pub fn run(args: BenchCompletionArgs) -> anyhow::Result<()> {
    if args.batch == 0 || args.points == 0 || args.threads == 0 || args.steps == 0 {
        bail!("--batch, --points, --threads and --steps must all be at least 1");
    }
    if let Some(phase) = args.phase {
        let r = run_phase(&args, phase)?;
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    let mut phases = vec![Phase::Train, Phase::Infer];
    if args.emd {
        phases.push(Phase::TrainEmd);
    }
    if !args.no_mem {
        phases.push(Phase::TrainMem);
    }
    let bar = ProgressBar::new(phases.len() as u64).with_style(
        ProgressStyle::with_template("{spinner} bench-completion [{bar:20}] {pos}/{len} {msg}")
            .context("progress template")?,
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut results = Vec::new();
    for &p in &phases {
        bar.set_message(p.flag());
        results.push((p, child(p)?));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let get = |p: Phase| results.iter().find(|r| r.0 == p).map(|r| &r.1);
    let (Some(train), Some(infer)) = (get(Phase::Train), get(Phase::Infer)) else {
        bail!("the train and infer phases did not both run");
    };
    let report = Report {
        train_step_s: train.seconds,
        infer_s: infer.seconds,
        peak_rss_mb: get(Phase::TrainMem).map(|r| r.peak_rss_mb),
        train_step_cpu_s: train.cpu_seconds,
        infer_cpu_s: infer.cpu_seconds,
        infer_peak_rss_mb: infer.peak_rss_mb,
        train_peak_rss_mb: train.peak_rss_mb,
        train_step_emd_s: get(Phase::TrainEmd).map(|r| r.seconds),
        batch: args.batch,
        points: args.points,
        mem_batch: args.mem_batch,
        threads: args.threads,
        encoder: match args.encoder {
            EncoderArg::Tmlp => "tmlp",
            EncoderArg::Pointnet => "pointnet",
        },
        loss: "chamfer_l2",
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let mut t = MarkdownTable::new(["measurement", "value"]);
    let b = args.batch;
    t.push([
        format!("train step, batch {b} (s)"),
        fmt(report.train_step_s),
    ]);
    if let Some(s) = report.train_step_emd_s {
        t.push([format!("train step with EMD, batch {b} (s)"), fmt(s)]);
    }
    t.push([
        format!("train step, batch {b} (CPU s)"),
        fmt(report.train_step_cpu_s),
    ]);
    t.push([format!("inference, batch {b} (s)"), fmt(report.infer_s)]);
    t.push([
        format!("inference, batch {b} (CPU s)"),
        fmt(report.infer_cpu_s),
    ]);
    if let Some(m) = report.peak_rss_mb {
        let mb = args.mem_batch;
        t.push([format!("peak RSS, training at batch {mb} (MiB)"), fmt(m)]);
    }
    t.push([
        format!("peak RSS, training at batch {b} (MiB)"),
        fmt(report.train_peak_rss_mb),
    ]);
    t.push([
        format!("peak RSS, inference at batch {b} (MiB)"),
        fmt(report.infer_peak_rss_mb),
    ]);
    print!("{}", t.render());
    Ok(())
}

fn fmt(v: f64) -> String {
    format!("{v:.4}")
}

/// Runs `phase` in a child process of this binary with the same flags.
fn child(phase: Phase) -> anyhow::Result<PhaseResult> {
    let exe = std::env::current_exe().context("locating the xtask binary")?;
    let mut cmd = Command::new(exe);
    // The parent's own arguments, minus flags the child must not see twice.
    cmd.args(std::env::args().skip(1).filter(|a| a != "--json"));
    cmd.args(["--phase", phase.flag()]);
    let out = cmd
        .output()
        .with_context(|| format!("running the {} phase", phase.flag()))?;
    if !out.status.success() {
        bail!(
            "the {} phase failed ({}): {}",
            phase.flag(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line)
        .with_context(|| format!("reading the {} phase's output {line:?}", phase.flag()))
}

/// Points on the unit sphere (the normalised ground truth's scale); the partial input is the
/// upper hemisphere of another draw.
fn sphere(n: usize, seed: u64) -> Vec<f32> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .flat_map(|_| {
            let z = r.random_range(-1.0f32..1.0);
            let phi = r.random_range(0.0f32..std::f32::consts::TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect()
}

/// CPU seconds (user + system, all threads) this process has used so far: `/proc/self/stat`
/// fields 14 and 15, in clock ticks of 1/100 s (`USER_HZ`, fixed at 100 on Linux).
fn cpu_seconds() -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").context("reading /proc/self/stat")?;
    // The command name (field 2) is parenthesised and may hold spaces: count after it.
    let after = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest)
        .context("/proc/self/stat has no command name")?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| -> anyhow::Result<f64> {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .with_context(|| format!("/proc/self/stat field {} is not a number", i + 3))
    };
    // Fields 14 (utime) and 15 (stime) are indices 11 and 12 after the name.
    Ok((tick(11)? + tick(12)?) / 100.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn run_phase(args: &BenchCompletionArgs, phase: Phase) -> anyhow::Result<PhaseResult> {
    let encoder = match args.encoder {
        EncoderArg::Tmlp => EncoderKind::Tmlp,
        EncoderArg::Pointnet => EncoderKind::PointNet,
    };
    let seed = match args.seed {
        SeedArg::Flat => SeedKind::Flat,
        SeedArg::Spatial => SeedKind::Spatial,
        SeedArg::Gauss => SeedKind::Gauss,
        SeedArg::Zero => SeedKind::Zero,
    };
    let pool = worker_pool(args.threads)?;
    let par = if args.threads == 1 {
        Par::Seq
    } else {
        Par::rayon(args.threads)
    };
    let cfg = ModelConfig::paper(encoder, seed);
    let out_points = cfg.decoder.output_points;
    let mut model = TransSc::new(cfg, 1, par).context("building the paper-size model")?;
    let batch = if phase == Phase::TrainMem {
        args.mem_batch
    } else {
        args.batch
    };
    let points = args.points;
    let partial: Vec<f32> = sphere(batch * points, 1)
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2].abs()])
        .collect();
    let complete = sphere(batch * out_points, 2);
    let loss = match phase {
        Phase::TrainEmd => Loss::Emd(AuctionEmd::new(1e-3).context("auction epsilon")?),
        _ => Loss::ChamferL2,
    };
    let adam_config = AdamConfig {
        lr: 1e-4,
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(adam_config, model.store.num_params()).context("Adam")?;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let steps = if phase == Phase::TrainMem {
        2
    } else {
        args.steps
    };
    let mut times = Vec::with_capacity(steps);
    let mut cpu = Vec::with_capacity(steps);
    pool.install(|| -> anyhow::Result<()> {
        for i in 0..args.warmup + steps {
            let (t, c) = (Instant::now(), cpu_seconds()?);
            if phase == Phase::Infer {
                model
                    .infer(&partial, batch, points, &mut rng)
                    .context("inference pass")?;
            } else {
                model
                    .train_step(
                        &mut adam, &loss, &partial, &complete, batch, points, out_points, &mut rng,
                    )
                    .context("training step")?;
            }
            if i >= args.warmup {
                times.push(t.elapsed().as_secs_f64());
                cpu.push(cpu_seconds()? - c);
            }
        }
        Ok(())
    })?;
    Ok(PhaseResult {
        seconds: median(times),
        cpu_seconds: median(cpu),
        peak_rss_mb: vm_hwm_mb()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn peak_rss_sees_a_touched_allocation() {
        let before = vm_hwm_mb().unwrap();
        let mut v = vec![0u8; 96 << 20];
        // Touch every page so it becomes resident.
        for i in (0..v.len()).step_by(4096) {
            v[i] = 1;
        }
        std::hint::black_box(&v);
        let after = vm_hwm_mb().unwrap();
        assert!(after >= before + 64.0, "VmHWM {before} → {after} MiB");
    }

    #[test]
    fn cpu_seconds_counts_busy_work() {
        let start = cpu_seconds().unwrap();
        let t = Instant::now();
        let mut x = 0u64;
        // Spin until the counter moves by 5 ticks (a loaded machine may take a while).
        while cpu_seconds().unwrap() - start < 0.05 {
            assert!(
                t.elapsed().as_secs() < 30,
                "30 s of spinning used no CPU time"
            );
            for _ in 0..100_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        }
    }
}
