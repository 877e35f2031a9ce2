//! `cargo xtask grasp-dataset`: samples grasps on meshes (procedural or `--models DIR`), labels
//! them with the analytic quality (force closure over PointNetGPD's friction steps +
//! Ferrari–Canny) and stores the points between the fingers, for `train-grasp`. Resumable:
//! a killed run continues with the first object whose file is missing.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use cloud::procedural::ProceduralObject;
use dataset::synthetic::models::{ObjectCatalog, ObjectSource};
use grasp_proposal::HandGeometry;
use grasp_quality::ClassThresholds;
use grasp_quality::dataset::{
    DatasetConfig, DatasetObject, generate_grasp_dataset, remove_grasp_dataset,
};
use indicatif::{ProgressBar, ProgressStyle};

use crate::output::worker_pool;

#[derive(Args)]
#[command(after_help = "Examples:\n  \
cargo xtask grasp-dataset --out datasets/grasps --procedural --per-family 4\n  \
cargo xtask grasp-dataset --out datasets/grasps-ycb --models ../shared/data/ycb --grasps-per-object 500\n\n\
Writes DIR/grasps_NNNN_<object>.jsonl (one labelled grasp per line: pose in the object frame,\n\
width, contacts, force-closure μ, Ferrari–Canny ε, label score, class, points in the hand\n\
frame; metres) and DIR/manifest.json.")]
pub struct GraspDatasetArgs {
    /// Output directory (created; resumed if it holds a run with the same settings).
    #[arg(long)]
    out: PathBuf,
    /// Use the eight procedural object families.
    #[arg(long, conflicts_with = "models")]
    procedural: bool,
    /// Use every object subdirectory of DIR (e.g. YCB's `<name>/google_16k/textured.obj`), metres.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Procedural shapes per family (each a new shape seed).
    #[arg(long, default_value_t = 2)]
    per_family: usize,
    /// Grasps sampled per object.
    #[arg(long, default_value_t = 200)]
    grasps_per_object: usize,
    /// Points stored per grasp (PointNetGPD: 750 or 1000).
    #[arg(long, default_value_t = 750)]
    points: usize,
    /// PointNetGPD's two classes (good/bad) or three.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    classes: u8,
    /// Hand geometry file (PointNetGPD `params.json`); default Robotiq 2F-85.
    #[arg(long)]
    hand: Option<PathBuf>,
    /// Seeds the shapes, the grasp sampling and the point sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Start afresh: remove a run of other settings found in --out (its grasps_*.jsonl and
    /// manifest.json; nothing else) instead of refusing to resume it.
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: GraspDatasetArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let objects = objects(&args)?;
    let hand = match &args.hand {
        Some(p) => HandGeometry::from_json_file(p)?,
        None => HandGeometry::default(),
    };
    let mut config = DatasetConfig {
        grasps_per_object: args.grasps_per_object,
        points_per_grasp: args.points,
        seed: args.seed,
        hand,
        ..DatasetConfig::default()
    };
    if args.classes == 3 {
        config.quality.classes = ClassThresholds::POINTNETGPD_THREE_CLASS;
    }
    let bar = ProgressBar::new(objects.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("grasp-dataset [{bar:30}] {pos}/{len} objects {msg} [{eta}]")
            .context("progress bar template")?,
    );
    if args.force {
        remove_grasp_dataset(&args.out)
            .with_context(|| format!("--force: clearing {}", args.out.display()))?;
    }
    let pool = worker_pool(args.threads)?;
    let summary = pool
        .install(|| {
            generate_grasp_dataset(&objects, &args.out, &config, &mut |p| {
                bar.set_position(p.objects_done as u64);
                bar.set_message(format!(
                    "{} ({} grasps{})",
                    p.object,
                    p.grasps,
                    if p.resumed { ", resumed" } else { "" }
                ));
            })
        })
        .with_context(|| format!("writing the grasp dataset to {}", args.out.display()))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let classes: Vec<String> = summary
            .class_counts
            .iter()
            .enumerate()
            .map(|(c, n)| format!("class {c}: {n}"))
            .collect();
        println!(
            "{} grasps on {} objects ({} written, {} resumed) in {}; {}",
            summary.grasps,
            objects.len(),
            summary.objects_written,
            summary.objects_resumed,
            args.out.display(),
            classes.join(", ")
        );
    }
    Ok(())
}

fn objects(args: &GraspDatasetArgs) -> anyhow::Result<Vec<DatasetObject>> {
    match (&args.models, args.procedural) {
        (Some(dir), _) => {
            let catalog = ObjectCatalog::load_dir(dir)
                .with_context(|| format!("loading meshes from {}", dir.display()))?;
            Ok(catalog
                .entries()
                .iter()
                .filter_map(|e| match &e.source {
                    ObjectSource::Mesh(m) => Some(DatasetObject {
                        name: e.name.clone(),
                        mesh: (*m.mesh).clone(),
                    }),
                    ObjectSource::Procedural(_) => None,
                })
                .collect())
        }
        (None, true) => {
            if args.per_family == 0 {
                bail!("--per-family must be at least 1");
            }
            Ok(ProceduralObject::ALL
                .iter()
                .flat_map(|&f| {
                    (0..args.per_family as u64)
                        .map(move |k| DatasetObject::procedural(f, args.seed.wrapping_add(k)))
                })
                .collect())
        }
        (None, false) => bail!("give --procedural or --models DIR"),
    }
}
