//! `cargo xtask eval-grasp`: the paper's grasp experiments in the simulator, on held-out
//! single-object views (`dataset::views`): the GraspIt!-style joint/pose errors of grasps
//! planned on Partial, Mirror, Ours (canonical and camera frame) and ground-truth meshes, and
//! grasp success with vs without completion for each gripper, with 95 % Wilson intervals.
//! See `grasp_eval` for the protocol.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use completion::{CompletionNet, InferenceSettings};
use dataset::synthetic::ObjectCatalog;
use dataset::views::{ViewConfig, render_object_views};
use grasp_proposal::HandGeometry;
use grasp_sim::{GripperModel, TrialConfig};
use indicatif::{ProgressBar, ProgressStyle};
use nn::Par;

use crate::grasp_eval::{
    Completer, GraspItView, Method, Protocol, RestView, SuccessView, builtin_gripper, graspit_view,
    success_view, unfit_per_gripper,
};
use crate::grasp_eval_report::{EvalReport, write_report};
use crate::output::worker_pool;

#[derive(Args, Clone)]
#[command(after_help = "Examples:\n  \
cargo xtask eval-grasp --checkpoint models/transsc-cpu.safetensors --views 2 --out datasets/eval-grasp\n  \
cargo xtask eval-grasp --models ../shared/data/ycb --objects 004_sugar_box,006_mustard_bottle --checkpoint CKPT\n\n\
GraspIt!-style (the paper's Table V): each method's cloud is meshed (alpha hull), antipodal\n\
grasps are planned on the mesh, and each is closed (approach + close, no lift) on that mesh and\n\
on the true one; joint error = mean |dq| of the driven joints (degrees), pose error = |d| of\n\
where the approach stopped (mm). With vs without completion: GPG grasps on the partial, the\n\
completed and the true cloud, ranked by the analytic score, the top K run through the full\n\
trial (lift, shake, hold) on the true object with each gripper; success rates with 95 % Wilson\n\
intervals. Writes OUT/eval.json, graspit.{md,csv}, success.{md,csv}, success.png and\n\
graspit_errors.png. Lengths in metres unless a column says mm.")]
pub struct EvalGraspArgs {
    /// Completion checkpoint for the Ours rows; without it only Partial, Mirror and the ground truth run.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Objects: the procedural families (the default).
    #[arg(long, conflicts_with = "models")]
    pub procedural: bool,
    /// Objects: the meshes in DIR (one subdirectory per object, as `build-dataset --models`).
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Only these objects (comma-separated names).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub objects: Vec<String>,
    /// Held-out views per object.
    #[arg(long, default_value_t = 2)]
    pub views: usize,
    /// GraspIt!-style: grasps planned per object (split over its views; the paper: 100).
    #[arg(long, default_value_t = 100)]
    pub grasps: usize,
    /// With/without completion: top-ranked grasps tried per view and source.
    #[arg(long, default_value_t = 10)]
    pub top: usize,
    /// Gripper of the GraspIt!-style experiment (the paper: a Barrett hand).
    #[arg(long, default_value = "barrett", value_parser = ["parallel", "three-finger", "barrett"])]
    pub graspit_gripper: String,
    /// Grippers of the with/without-completion experiment.
    #[arg(long, value_delimiter = ',', default_value = "parallel,three-finger")]
    pub grippers: Vec<String>,
    /// Which experiments to run.
    #[arg(long, value_delimiter = ',', default_value = "graspit,success", value_parser = ["graspit", "success"])]
    pub experiments: Vec<String>,
    /// With/without completion: also try views where the object, as it came to rest, cannot
    /// fit the gripper (the antipodal sampler finds no grasp on the true mesh within the
    /// opening that clears the table); by default they are counted apart, with the reason,
    /// and not tried.
    #[arg(long)]
    pub include_unfit: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Output directory.
    #[arg(long, default_value = "datasets/eval-grasp")]
    pub out: PathBuf,
    /// Print the report as one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: EvalGraspArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.views == 0 {
        bail!("--views must be at least 1");
    }
    let pool = worker_pool(args.threads)?;
    let report = pool.install(|| evaluate(&args))?;
    write_report(&report, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json())?);
    } else {
        print!("{}", report.markdown());
        eprintln!(
            "wrote {}/{{eval.json,graspit.md,graspit.csv,success.md,success.csv,success.png,graspit_errors.png}}",
            args.out.display()
        );
    }
    Ok(())
}

/// Runs both experiments; also the demo's entry point.
pub fn evaluate(args: &EvalGraspArgs) -> anyhow::Result<EvalReport> {
    let catalog = match &args.models {
        Some(dir) => ObjectCatalog::load_dir(dir)
            .with_context(|| format!("loading the models in {}", dir.display()))?,
        None => ObjectCatalog::procedural(),
    };
    let names: Vec<String> = if args.objects.is_empty() {
        catalog.entries().iter().map(|e| e.name.clone()).collect()
    } else {
        catalog.select(&args.objects)?;
        args.objects.clone()
    };
    let completer = match &args.checkpoint {
        Some(path) => {
            let (net, meta) = CompletionNet::load(path, Par::rayon(args.threads))
                .with_context(|| format!("loading checkpoint {}", path.display()))?;
            let settings = InferenceSettings::from_metadata(&meta, path)?;
            Some(Completer { net, settings })
        }
        None => None,
    };
    let graspit = args.experiments.iter().any(|e| e == "graspit");
    let success = args.experiments.iter().any(|e| e == "success");
    let hand = HandGeometry::default();
    let protocol = Protocol {
        hand: &hand,
        trial: TrialConfig {
            seed: args.seed,
            ..TrialConfig::default()
        },
        seed: args.seed,
        try_unfit: args.include_unfit,
    };
    let graspit_gripper = builtin_gripper(&args.graspit_gripper)?;
    let success_grippers: Vec<(String, GripperModel)> = args
        .grippers
        .iter()
        .map(|n| Ok((n.clone(), builtin_gripper(n)?)))
        .collect::<anyhow::Result<_>>()?;
    let mut methods = vec![Method::Partial, Method::Mirror];
    if completer.is_some() {
        methods.extend([Method::OursCanonical, Method::OursCamera]);
    }
    methods.push(Method::GroundTruth);
    let sources: Vec<Method> = if completer.is_some() {
        vec![Method::Partial, Method::OursCamera, Method::GroundTruth]
    } else {
        vec![Method::Partial, Method::GroundTruth]
    };
    let per_view_grasps = args.grasps.div_ceil(args.views);

    let bar = ProgressBar::new((names.len() * args.views) as u64).with_style(
        ProgressStyle::with_template(
            "{spinner} eval-grasp [{bar:20}] {pos}/{len} views {msg} {eta}",
        )
        .context("progress template")?,
    );
    let mut report = EvalReport {
        objects: names.clone(),
        views_per_object: args.views,
        seed: args.seed,
        checkpoint: args.checkpoint.clone(),
        graspit_gripper: args.graspit_gripper.clone(),
        grasps_per_object: args.grasps,
        top_per_view: args.top,
        grippers: args.grippers.clone(),
        graspit: BTreeMap::new(),
        success: BTreeMap::new(),
    };
    for (o, name) in names.iter().enumerate() {
        bar.set_message(name.clone());
        let views = render_object_views(
            &catalog,
            name,
            args.views,
            &ViewConfig::default(),
            args.seed,
        )
        .with_context(|| format!("rendering views of {name}"))?;
        for (v, view) in views.iter().enumerate() {
            let rest = RestView::new(view)?;
            let seed = args.seed ^ ((o as u64) << 32 | v as u64);
            let view_protocol = Protocol { seed, ..protocol };
            let unfit = if success {
                unfit_per_gripper(&rest, &view_protocol, &success_grippers)?
            } else {
                Vec::new()
            };
            for &method in &methods {
                let Some(points) = rest.cloud(method, completer.as_ref(), seed)? else {
                    continue;
                };
                if graspit {
                    let result: GraspItView = graspit_view(
                        &rest,
                        &points,
                        &view_protocol,
                        &graspit_gripper,
                        per_view_grasps,
                    )
                    .with_context(|| format!("{name} view {v}, {}", method.name()))?;
                    report
                        .graspit
                        .entry((method, name.clone()))
                        .or_default()
                        .add(result);
                }
                if success && sources.contains(&method) {
                    let viewpoint = (method == Method::Partial).then(|| rest.viewpoint());
                    let result: SuccessView = success_view(
                        &rest,
                        &points,
                        viewpoint,
                        &view_protocol,
                        &success_grippers,
                        &unfit,
                        args.top,
                    )
                    .with_context(|| format!("{name} view {v}, {}", method.name()))?;
                    for (gripper, tally) in result.per_gripper {
                        report
                            .success
                            .entry((method, gripper, name.clone()))
                            .or_default()
                            .add(&tally);
                    }
                }
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(report)
}
