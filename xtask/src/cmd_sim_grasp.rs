//! `cargo xtask sim-grasp`: physical grasp trials of one object in rapier.
//!
//! The object is a mesh file or a procedural object; the grasps come from a
//! JSON file (`{"grasps": [{"position": [x, y, z], "rotation": [w, x, y, z],
//! "width": w, "score": s}]}`, object frame, metres, position = palm centre,
//! GPG hand frame) or, without one, from `grasp_proposal`'s antipodal sampler,
//! planned for the gripper's own hand (`GripperModel::planning_hand`) above
//! the table.
//! Each grasp is one trial of the `grasp_sim` protocol (approach from 20 cm,
//! close, lift 10 cm, shake, hold).
//!
//! `--record OUT.mcap` also writes the trials for Foxglove: they then run
//! one after another (not in parallel) on one continuous timeline of
//! simulated time, trial `i + 1` starting 0.5 s after trial `i` ended, with
//! the table, object and gripper meshes (`/sim/scene`), their poses at
//! 60 Hz (`/tf`), each planned grasp (`/sim/grasp`) and each outcome
//! (`/sim/trial`); see `grasp_sim::trial_record`. The reports are the same
//! as without it. The JSON then gives each trial's `record_start_s`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use cloud::procedural::ProceduralObject;
use grasp_proposal::Grasp;
use grasp_proposal::json::{GraspRecord, read_grasps_json};
use grasp_sim::{
    BuiltinGripper, GraspTrials, GripperModel, MAX_OBJECT_DIAGONAL_M, MIN_OBJECT_DIAGONAL_M,
    McapRecorder, ObjectOptions, TrialReport, object_diagonal_m,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::output::{MarkdownTable, check_threads};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  cargo xtask sim-grasp --procedural box --trials 50 --seed 1\n  \
cargo xtask sim-grasp --mesh mug.obj --grasps grasps.json --gripper three-finger --json\n  \
cargo xtask sim-grasp --procedural box --trials 5 --record box.mcap   (open in Foxglove)\n\n\
Lengths are metres. A trial passes when, after the lift, shake and hold, the object is\n\
still at least 5 cm above the table and touched by at least two fingers; slip (how far it\n\
moved in the hand) is reported per trial."
)]
pub struct SimGraspArgs {
    /// Object mesh (OBJ, STL or PLY; metres).
    #[arg(
        long,
        required_unless_present = "procedural",
        conflicts_with = "procedural"
    )]
    mesh: Option<PathBuf>,
    /// A procedural object instead of a mesh (shape drawn from --seed).
    #[arg(long)]
    procedural: Option<ProceduralObject>,
    /// Grasps JSON (see the command's doc); without it grasps are sampled.
    #[arg(long)]
    grasps: Option<PathBuf>,
    /// Which shipped gripper to simulate.
    #[arg(long, default_value = "parallel", value_parser = ["parallel", "three-finger", "barrett"])]
    gripper: String,
    /// Number of trials: grasps sampled, or the first N of --grasps (default: 20 / all).
    #[arg(long)]
    trials: Option<usize>,
    /// Seed of the procedural shape, the sampler and the shakes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Object density, kg/m³.
    #[arg(long, default_value_t = grasp_sim::object::DEFAULT_OBJECT_DENSITY_KG_M3)]
    density: f32,
    /// Also record the trials (meshes and poses over simulated time) into
    /// this MCAP file for Foxglove; trials then run one after another.
    #[arg(long, value_name = "OUT.mcap")]
    record: Option<PathBuf>,
    /// Pose samples per second of simulated time in --record.
    #[arg(long, default_value_t = 60.0, requires = "record")]
    record_hz: f32,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Worker threads (trials run side by side; the results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

#[derive(Serialize)]
struct TrialRecord {
    index: usize,
    grasp: GraspRecord,
    /// Where the trial starts in the --record file, seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    record_start_s: Option<f64>,
    #[serde(flatten)]
    report: TrialReport,
}

#[derive(Serialize)]
struct Output {
    object: String,
    gripper: String,
    seed: u64,
    trials: usize,
    passed: usize,
    success_rate: f64,
    /// The --record file.
    #[serde(skip_serializing_if = "Option::is_none")]
    recording: Option<PathBuf>,
    records: Vec<TrialRecord>,
}

pub fn run(args: SimGraspArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.trials == Some(0) {
        bail!("--trials 0: expected at least 1 trial");
    }
    check_threads(args.threads)?;
    let (name, mesh) = match (&args.mesh, args.procedural) {
        (Some(path), _) => (
            path.display().to_string(),
            cloud::io::read_triangle_mesh(path)
                .with_context(|| format!("reading {}", path.display()))?,
        ),
        (None, Some(p)) => (p.name().to_string(), p.generate(args.seed)),
        (None, None) => bail!("give --mesh FILE or --procedural NAME"),
    };
    let extent = object_diagonal_m(&mesh);
    if !(MIN_OBJECT_DIAGONAL_M..=MAX_OBJECT_DIAGONAL_M).contains(&extent) {
        bail!(
            "{name}: the mesh is {extent:.3e} m across; expected an object between \
             {MIN_OBJECT_DIAGONAL_M} m and {MAX_OBJECT_DIAGONAL_M} m in metres (in millimetres it would be \
             {:.3} m, in centimetres {:.3} m: scale it to metres)",
            extent * 1e-3,
            extent * 1e-2
        );
    }
    let kind = BuiltinGripper::from_name(&args.gripper)
        .with_context(|| format!("unknown gripper `{}`", args.gripper))?;
    let gripper = GripperModel::builtin(kind)?;
    let options = ObjectOptions {
        density_kg_m3: args.density,
        ..ObjectOptions::default()
    };
    let trials = GraspTrials::with_object_options(gripper, &mesh, &options)
        .with_context(|| format!("building the collider of {name}"))?
        .with_threads(args.threads)
        .context("starting the worker threads")?;

    // The grasps file is checked element by element (errors name `grasps[i].field`).
    let (records, grasps): (Vec<GraspRecord>, Vec<Grasp>) = match &args.grasps {
        Some(path) => {
            let file = read_grasps_json(path)?;
            let n = args
                .trials
                .unwrap_or(file.grasps.len())
                .min(file.grasps.len());
            let grasps = file.to_grasps();
            (
                file.grasps.into_iter().take(n).collect(),
                grasps.into_iter().take(n).collect(),
            )
        }
        None => {
            let n = args.trials.unwrap_or(20);
            let grasps = trials.sample_grasps(n, args.seed)?;
            (
                grasps
                    .iter()
                    .map(|g| GraspRecord::from_grasp(g, None))
                    .collect(),
                grasps,
            )
        }
    };
    if grasps.is_empty() {
        match &args.grasps {
            Some(path) => bail!("{}: the file lists no grasp to try", path.display()),
            None => bail!(
                "{name}: the antipodal sampler found no grasp the {} fits around ({extent:.3} m \
                 across; the hand opens {:.3} m): the object is too large or too small for it, \
                 or try another --seed",
                args.gripper,
                trials
                    .gripper()
                    .planning_hand()
                    .unwrap_or_default()
                    .max_width
            ),
        }
    }

    let bar = ProgressBar::new(grasps.len() as u64).with_style(
        ProgressStyle::with_template(
            "{spinner} sim-grasp [{bar:20}] {pos}/{len} trials {per_sec} {eta}",
        )
        .context("progress template")?,
    );
    let mut out = Vec::with_capacity(grasps.len());
    match &args.record {
        None => {
            let reports = trials.run_with_progress(&grasps, args.seed, &|| bar.inc(1));
            bar.finish_and_clear();
            for (i, (r, g)) in reports?.into_iter().zip(records).enumerate() {
                out.push(TrialRecord {
                    index: i,
                    grasp: g,
                    record_start_s: None,
                    report: r,
                });
            }
        }
        Some(path) => {
            let mut recorder = McapRecorder::create(path)?;
            let recorded = trials
                .run_recorded(&grasps, args.seed, &mut recorder, args.record_hz, &|| {
                    bar.inc(1)
                })
                .with_context(|| format!("recording the trials into {}", path.display()))?;
            recorder.finish()?;
            bar.finish_and_clear();
            for (i, (t, g)) in recorded.into_iter().zip(records).enumerate() {
                out.push(TrialRecord {
                    index: i,
                    grasp: g,
                    record_start_s: Some(t.start_ns as f64 * 1e-9),
                    report: t.report,
                });
            }
        }
    }
    let passed = out.iter().filter(|r| r.report.passed).count();
    let output = Output {
        object: name,
        gripper: kind.name().to_string(),
        seed: args.seed,
        trials: out.len(),
        passed,
        success_rate: passed as f64 / out.len() as f64,
        recording: args.record.clone(),
        records: out,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&output)?);
        return Ok(());
    }
    let mut table = MarkdownTable::new([
        "trial",
        "passed",
        "outcome",
        "phase",
        "slip (mm)",
        "max slip (mm)",
        "contacts",
        "fingers",
        "width (m)",
    ]);
    for r in &output.records {
        let rep = &r.report;
        table.push([
            r.index.to_string(),
            if rep.passed { "yes" } else { "no" }.to_string(),
            format!("{:?}", rep.outcome),
            format!("{:?}", rep.phase_reached),
            format!("{:.1}", rep.slip_m * 1e3),
            format!("{:.1}", rep.max_slip_m * 1e3),
            rep.contact_count.to_string(),
            format!("{}/{}", rep.fingers_in_contact, rep.contacts.len()),
            format!("{:.4}", r.grasp.width),
        ]);
    }
    print!("{}", table.render());
    println!(
        "\n{}: {} of {} trials passed ({:.1} %) with the {} gripper, seed {}",
        output.object,
        output.passed,
        output.trials,
        100.0 * output.success_rate,
        output.gripper,
        output.seed
    );
    if let Some(path) = &output.recording {
        println!("recording: {} (open in Foxglove)", path.display());
    }
    Ok(())
}
