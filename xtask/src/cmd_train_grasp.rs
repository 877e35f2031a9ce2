//! `cargo xtask train-grasp`: trains the PointNetGPD classifier on a `grasp-dataset` folder.
//! Resumable: the checkpoint is rewritten after every epoch and a rerun with the same data
//! and settings continues from it, ending bit-identical to an uninterrupted run.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use grasp_quality::dataset::{DatasetConfig, read_grasp_file};
use grasp_quality::pointnetgpd::{
    GraspSample, PointNetGpdConfig, TrainConfig, TrainProgress, train_pointnetgpd,
};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Point3;

use crate::output::{MarkdownTable, worker_pool, write_text_atomically};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GpdSize {
    /// PointNetGPD's widths: 3→64→128→1024, head 512→256.
    Paper,
    /// A quarter of the widest layers (3→64→128→256, head 128→64), for 2-core machines.
    Cpu,
}

#[derive(Args)]
#[command(after_help = "Example:\n  \
cargo xtask grasp-dataset --out datasets/grasps --procedural\n  \
cargo xtask train-grasp --data datasets/grasps --out runs/gpd --size cpu --epochs 30\n\n\
Writes RUN/pointnetgpd.safetensors (weights, optimiser state, per-epoch report; resumable),\n\
RUN/log.jsonl (one line per epoch) and RUN/report.md.")]
pub struct TrainGraspArgs {
    /// A folder written by `cargo xtask grasp-dataset`.
    #[arg(long)]
    data: PathBuf,
    /// Run folder (created; resumed when it holds a checkpoint of the same run).
    #[arg(long)]
    out: PathBuf,
    /// Network size.
    #[arg(long, value_enum, default_value_t = GpdSize::Cpu)]
    size: GpdSize,
    /// Passes over the training grasps.
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Grasps per step.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Share of grasps held out for validation.
    #[arg(long, default_value_t = 0.2)]
    val_fraction: f32,
    /// Seeds initialisation, split, batches and resampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Start afresh: remove a checkpoint in --out of another run instead of refusing to
    /// resume it.
    #[arg(long)]
    force: bool,
    /// Print one JSON object (files written, sample counts, the per-epoch records of
    /// log.jsonl) instead of the markdown report.
    #[arg(long)]
    json: bool,
}

/// Every record of the `grasps_*.jsonl` files `dir/manifest.json` lists (in its order) with
/// points, and the number of classes the dataset's labels use. Other `grasps_*.jsonl` files in
/// `dir` (left by a run of other settings) are named and left out, never mixed in.
fn load_samples(dir: &Path) -> anyhow::Result<(Vec<GraspSample>, usize, usize)> {
    let manifest = dir.join("manifest.json");
    if !manifest.exists() {
        bail!(
            "{}: no manifest.json; make the dataset with `cargo xtask grasp-dataset --out {}`",
            dir.display(),
            dir.display()
        );
    }
    let text = std::fs::read_to_string(&manifest)
        .with_context(|| format!("reading {}", manifest.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", manifest.display()))?;
    let listed: Vec<String> = v["objects"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|o| o["file"].as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default();
    if listed.is_empty() {
        bail!(
            "{}: field `objects` lists no grasp file; the run that wrote it ended before its \
             first object",
            manifest.display()
        );
    }
    let files: Vec<PathBuf> = listed.iter().map(|f| dir.join(f)).collect();
    let mut others: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().and_then(|e| e.file_name().into_string().ok()))
        .filter(|n| n.starts_with("grasps_") && n.ends_with(".jsonl") && !listed.contains(n))
        .collect();
    others.sort();
    if !others.is_empty() {
        eprintln!(
            "warning: {}: {} grasp file(s) not in manifest.json left out ({}{})",
            dir.display(),
            others.len(),
            others[0],
            if others.len() > 1 { ", ..." } else { "" }
        );
    }
    let (mut samples, mut skipped, mut points) = (Vec::new(), 0usize, 0usize);
    for f in &files {
        for r in read_grasp_file(f)? {
            if r.points.is_empty() {
                skipped += 1;
                continue;
            }
            points = points.max(r.points.len());
            samples.push(GraspSample {
                points_in_hand_frame: r
                    .points
                    .iter()
                    .map(|p| Point3::new(p[0], p[1], p[2]))
                    .collect(),
                class: r.class,
            });
        }
    }
    let config: DatasetConfig = serde_json::from_value(v["config"].clone())
        .with_context(|| format!("{}: field `config`", manifest.display()))?;
    let classes = config.quality.classes.class_count();
    if samples.is_empty() {
        bail!("{}: no grasp has points between the fingers", dir.display());
    }
    if skipped > 0 {
        eprintln!("{skipped} grasps with no points between the fingers left out");
    }
    Ok((samples, classes, points))
}

pub fn run(args: TrainGraspArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let (samples, classes, points) = load_samples(&args.data)?;
    let mut model = PointNetGpdConfig::paper(points, classes);
    if args.size == GpdSize::Cpu {
        model.point_widths = vec![64, 128, 256];
        model.head_widths = vec![128, 64];
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let checkpoint = args.out.join("pointnetgpd.safetensors");
    if args.force && checkpoint.exists() {
        std::fs::remove_file(&checkpoint)
            .with_context(|| format!("--force: removing {}", checkpoint.display()))?;
    }
    let config = TrainConfig {
        epochs: args.epochs,
        batch_size: args.batch,
        val_fraction: args.val_fraction,
        seed: args.seed,
        par: nn::Par::rayon(args.threads),
        checkpoint: Some(checkpoint.clone()),
        ..TrainConfig::paper(model)
    };
    let bar = ProgressBar::new(args.epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("train-grasp [{bar:30}] epoch {pos}/{len} {msg} [{eta}]")
            .context("progress bar template")?,
    );
    let pool = worker_pool(args.threads)?;
    let (_, report) = pool
        .install(|| {
            train_pointnetgpd(&samples, &config, &mut |p| match p {
                TrainProgress::Batch {
                    loss,
                    batch,
                    batches,
                    ..
                } => {
                    bar.set_message(format!("batch {}/{batches} loss {loss:.4}", batch + 1));
                }
                TrainProgress::Epoch(e) => {
                    bar.set_position(e.epoch as u64 + 1);
                }
            })
        })
        .with_context(|| format!("training on {}", args.data.display()))?;
    bar.finish_and_clear();
    let mut log = String::new();
    let mut table = MarkdownTable::new([
        "epoch",
        "lr",
        "train loss",
        "train acc",
        "val loss",
        "val acc",
    ]);
    for e in &report.epochs {
        log.push_str(&serde_json::to_string(e)?);
        log.push('\n');
        table.push([
            e.epoch.to_string(),
            format!("{:.2e}", e.learning_rate),
            format!("{:.4}", e.train_loss),
            format!("{:.3}", e.train_accuracy),
            e.val_loss.map_or("-".into(), |v| format!("{v:.4}")),
            e.val_accuracy.map_or("-".into(), |v| format!("{v:.3}")),
        ]);
    }
    write_text_atomically(&args.out.join("log.jsonl"), &log)?;
    let md = format!(
        "# PointNetGPD training\n\nData: `{}` ({} grasps: {} train, {} validation; {} classes, \
         {} points per grasp). Checkpoint: `{}`.\n\n{}",
        args.data.display(),
        samples.len(),
        report.train_samples,
        report.val_samples,
        classes,
        points,
        checkpoint.display(),
        table.render()
    );
    write_text_atomically(&args.out.join("report.md"), &md)?;
    if args.json {
        let summary = serde_json::json!({
            "checkpoint": checkpoint,
            "log": args.out.join("log.jsonl"),
            "report": args.out.join("report.md"),
            "samples": samples.len(),
            "train_samples": report.train_samples,
            "val_samples": report.val_samples,
            "classes": classes,
            "points_per_grasp": points,
            "epochs": &report.epochs,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{md}");
    }
    Ok(())
}
