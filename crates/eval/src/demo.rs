//! The main job end to end (`cargo xtask demo`), with the shipped checkpoint, on real scans:
//! by default the simplified YCB validation objects the repository ships
//! (`datasets/ycb-val`, never trained on), or the meshes in `--models DIR`; `--procedural`
//! runs on the project's procedural objects instead.
//!
//! 1. **Dataset**: a small synthetic dataset (camera-frame pairs) of the chosen objects,
//!    seeded apart from training (`--seed` feeds the scenes; training used seed 0), so its
//!    views are held out. It is built under `OUT/dataset/<fingerprint>` and resumed if a run
//!    with the same settings was killed.
//! 2. **Completion**: the checkpoint completes every pair; EMD and CD per object against the
//!    ground truth, beside the partial input itself and the Oracle (normalised units, as
//!    `eval-completion`).
//! 3. **Grasps**: for held-out single-object views (`dataset::views`), GPG grasps proposed on
//!    the partial, the completed and the true cloud, ranked by the analytic score; the top K
//!    of each run through full trials (approach from 20 cm, close, lift, shake, hold) on the
//!    true object with the parallel-jaw and the 3-finger gripper. The completion is snapped
//!    onto the partial first (`completion::snap_to_partial`: the seen surface says where the
//!    object is better than the estimated normalisation), then fused with the seen points by
//!    visibility (`grasp_eval::RestView::cloud`). Success rates carry 95 % Wilson intervals.
//!    That completed cloud is also scored in metres on these views.
//! 4. **Report**: `OUT/report.md` with tables and PNGs (renders, top grasps, success bars,
//!    EMD/CD bars), `OUT/demo.json`, and `OUT/demo.mcap`: the clouds, grasps and the best
//!    grasp's trial per source and gripper of every object's first view, for Foxglove, and
//!    the same clouds and ranked grasps as ROS 2 messages (`/demo/SOURCE/points`:
//!    PointCloud2; `/demo/grasps/SOURCE/GRIPPER/poses` and `.../grasp_array`: PoseArray and
//!    `transsc_msgs/msg/GraspArray`, see `grasp_proposal::ros2`), all in frame `world`.
//!
//! Frames: clouds and grasps of step 3 are in each view's rest frame (table top z = 0, z up,
//! object over the origin), metres. Determinism: same flags and threads ⇒ same numbers.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cloud::PointCloud;
use cloud::fps::farthest_point_down_sample;
use cloud::io::ros2::{Ros2Header, Ros2Time};
use completion::Completer;
use dataset::build::{BuildConfig, Source, build_dataset};
use dataset::pairs::{PairConfig, PairFrame};
use dataset::reader::DatasetReader;
use dataset::synthetic::{ObjectCatalog, SceneConfig, SensorModel};
use grasp_proposal::ros2::GraspArray;
use grasp_proposal::{Grasp, HandGeometry};
use grasp_sim::{GripperModel, McapRecorder, TrialConfig, TrialRecording, simulate_grasp_recorded};
use metrics::emd::AuctionEmd;
use nalgebra::Point3;

use crate::completion_eval::{
    LoadedNet, ObjectScores, evaluate_net, evaluate_oracle, score_partial_inputs,
};
use crate::demo_report::{CloudScores, DemoReport, GRIPPERS, SOURCES, SuccessRow, ViewScores};
use crate::error::{Context, EvalError, Result};
use crate::grasp_eval::{
    Method, RestView, TrialTally, builtin_gripper, planning_hand, try_gpg_grasps, unfit_reason,
};
use crate::grasp_experiments::{HeldOutViews, LeftOut, held_out_views};
use crate::progress::Progress;
use crate::shipped::{shipped_checkpoint, shipped_scans};

/// The frame of every cloud and grasp in the recording (each view's rest frame).
const DEMO_FRAME: &str = "world";

/// What the demo runs: `cargo xtask demo`'s flags.
#[derive(Clone, Debug)]
pub struct DemoConfig {
    /// Completion checkpoint (`None`: the shipped model).
    pub checkpoint: Option<PathBuf>,
    /// Objects: the meshes in this folder, one subfolder per object (`None` and not
    /// `procedural`: the shipped simplified YCB validation scans).
    pub models: Option<PathBuf>,
    /// The procedural families instead of real scans.
    pub procedural: bool,
    /// Only these objects (`quick` defaults to the first two).
    pub objects: Vec<String>,
    /// The smoke version: two objects, one scene, one view, the top 4 grasps.
    pub quick: bool,
    /// Held-out grasp views per object (default 4; `quick` 1).
    pub views: Option<usize>,
    /// Top-ranked grasps tried per view, source and gripper (default 10; `quick` 4).
    pub top: Option<usize>,
    /// Scenes of the held-out dataset (default 4; `quick` 1).
    pub scenes: Option<usize>,
    /// Seeds scenes, views, completion and grasps (training used 0).
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
    /// Output folder.
    pub out: PathBuf,
}

/// The settings after the --quick defaults.
struct Plan {
    names: Vec<String>,
    views: usize,
    top: usize,
    scenes: usize,
    frames: u32,
}

fn plan(args: &DemoConfig, catalog: &ObjectCatalog) -> Result<Plan> {
    let all: Vec<String> = catalog.entries().iter().map(|e| e.name.clone()).collect();
    let names = if !args.objects.is_empty() {
        catalog.select(&args.objects)?;
        args.objects.clone()
    } else if args.quick {
        all.into_iter().take(2).collect()
    } else {
        all
    };
    let plan = Plan {
        names,
        // Four views of each object: at two, grasp success swung by ±15 points between seeds.
        views: args.views.unwrap_or(if args.quick { 1 } else { 4 }),
        top: args.top.unwrap_or(if args.quick { 4 } else { 10 }),
        scenes: args.scenes.unwrap_or(if args.quick { 1 } else { 4 }),
        frames: if args.quick { 10 } else { 20 },
    };
    for (setting, v) in [
        ("views", plan.views),
        ("top", plan.top),
        ("scenes", plan.scenes),
        ("threads", args.threads),
    ] {
        if v == 0 {
            return Err(EvalError::ZeroCount { setting });
        }
    }
    Ok(plan)
}

/// FNV-1a of the settings that decide the dataset's bytes: a run with other settings gets its
/// own directory instead of resuming someone else's shards.
fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Runs every stage (dataset, completion scores, grasps, trials, the recording); the report
/// files are written by [`crate::demo_report::write_demo_report`]. Run it inside the
/// caller's rayon pool.
pub fn run_demo(args: &DemoConfig, progress: &dyn Progress) -> Result<DemoReport> {
    let start = Instant::now();
    let mut args = args.clone();
    if !args.procedural && args.models.is_none() {
        args.models = Some(shipped_scans());
    }
    let args = &args;
    let catalog = match &args.models {
        Some(dir) => ObjectCatalog::load_dir(dir)
            .with_context(|| format!("loading the models in {}", dir.display()))?,
        None => ObjectCatalog::procedural(),
    };
    let plan = plan(args, &catalog)?;
    let checkpoint = args.checkpoint.clone().unwrap_or_else(shipped_checkpoint);
    if !checkpoint.is_file() {
        return Err(EvalError::CheckpointNotFound { path: checkpoint });
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| EvalError::io(&args.out, e))
        .with_context(|| format!("creating output folder {}", args.out.display()))?;
    // What a killed run left half-written (figures, recordings); a live run's are kept.
    cloud::io::remove_stale_temp_files(&args.out)
        .with_context(|| format!("cleaning {}", args.out.display()))?;

    let completer = Completer::load(&checkpoint)
        .and_then(|c| c.with_threads(args.threads))
        .with_context(|| format!("loading checkpoint {}", checkpoint.display()))?;

    let dataset_dir = build_heldout_dataset(args, &plan, progress)?;
    let sizes = (
        completer.settings().input_points,
        completer.net().output_points(),
    );
    let (completion_scores, mean_scale_m) =
        score_completion(&dataset_dir, &completer, sizes, progress)?;
    let hand = HandGeometry::default();
    let grippers: Vec<(&str, GripperModel)> = GRIPPERS
        .iter()
        .map(|&name| Ok((name, builtin_gripper(name)?)))
        .collect::<Result<_>>()?;
    let trial = TrialConfig {
        seed: args.seed,
        ..TrialConfig::default()
    };
    let mcap = args.out.join("demo.mcap");
    let mut recorder = McapRecorder::create(&mcap)?;
    let mut clock_ns: u64 = 0;
    let auction = AuctionEmd::new(1e-3)?;

    let mut views_out = Vec::new();
    let mut success = Vec::new();
    let mut skipped = LeftOut::default();
    progress.begin("grasps", plan.names.len() * plan.views);
    for (o, name) in plan.names.iter().enumerate() {
        progress.item(name);
        let views = match held_out_views(&catalog, name, plan.views, args.seed ^ 0xDE30)? {
            HeldOutViews::Views(views) => views,
            HeldOutViews::LeftOut(reason) => {
                progress.note(&format!("left out of the grasps: {reason}"));
                progress.advance(plan.views);
                skipped.0.push((name.clone(), reason));
                continue;
            }
        };
        for (v, view) in views.iter().enumerate() {
            let rest = RestView::new(view)?;
            let seed = args.seed ^ ((o as u64) << 32 | v as u64);
            let mut clouds = Vec::new();
            for method in SOURCES {
                let points = rest
                    .cloud(method, Some(&completer), seed)?
                    .with_context(|| format!("{name} view {v}: {} gave no cloud", method.name()))?;
                clouds.push(points);
            }
            let [partial, completed, truth] = [&clouds[0], &clouds[1], &clouds[2]];
            let n = completer.net().output_points();
            let scores = ViewScores {
                object: name.clone(),
                view: v,
                partial: cloud_scores(&auction, partial, truth, n)?,
                completed: cloud_scores(&auction, completed, truth, n)?,
            };
            let record = v == 0;
            if record {
                let t = clock_ns;
                let topics = ["/demo/partial", "/demo/completed", "/demo/ground_truth"];
                for (topic, points) in topics.iter().zip(&clouds) {
                    recorder.log_point_cloud(topic, t, points, DEMO_FRAME)?;
                    recorder.log_point_cloud2(&format!("{topic}/points"), t, points, DEMO_FRAME)?;
                }
            }
            // Figures show the parallel jaw's grasps (the first gripper).
            let mut grasps_per_source: Vec<Vec<Grasp>> = Vec::new();
            // One fit test per view and gripper, shared by the three source clouds.
            let unfit = grippers
                .iter()
                .map(|(_, gripper)| unfit_reason(&rest, &planning_hand(gripper, &hand)))
                .collect::<Result<Vec<_>>>()?;
            for (s, method) in SOURCES.iter().enumerate() {
                let viewpoint = (*method == Method::Partial).then(|| rest.viewpoint());
                for (g, (gripper_name, gripper)) in grippers.iter().enumerate() {
                    // A view whose object cannot fit this gripper as it rests is counted
                    // apart and not tried, as in eval-grasp.
                    if let Some(why) = unfit[g].clone() {
                        success.push(SuccessRow {
                            object: name.clone(),
                            view: v,
                            source: *method,
                            gripper: gripper_name.to_string(),
                            tally: TrialTally::unfit(why),
                        });
                        if g == 0 {
                            grasps_per_source.push(Vec::new());
                        }
                        continue;
                    }
                    // Each gripper plans for its own open fingers.
                    let trials = try_gpg_grasps(
                        &rest, &clouds[s], viewpoint, &hand, gripper, &trial, plan.top, seed,
                    )
                    .with_context(|| {
                        format!(
                            "{name} view {v}: {gripper_name} grasps on {}",
                            method.name()
                        )
                    })?;
                    let grasps = trials.grasps.clone();
                    if record {
                        let topic = format!("/demo/grasps/{}/{gripper_name}", method.name());
                        recorder.log_grasps(&topic, clock_ns, &grasps, &trials.hand, DEMO_FRAME)?;
                        let header = Ros2Header {
                            stamp: Ros2Time::from_nanos(clock_ns)?,
                            frame_id: DEMO_FRAME.into(),
                        };
                        let scores: Vec<Option<f32>> =
                            trials.scores.iter().map(|&s| Some(s)).collect();
                        let array =
                            GraspArray::from_grasps(header, &grasps, &scores, &trials.hand)?;
                        recorder.log_ros2_grasps(&topic, clock_ns, &array)?;
                    }
                    success.push(SuccessRow {
                        object: name.clone(),
                        view: v,
                        source: *method,
                        gripper: gripper_name.to_string(),
                        // A view without a grasp adds no trial and fails as a view.
                        tally: trials.tally(),
                    });
                    if record && let Some(best) = grasps.first() {
                        let recording = TrialRecording {
                            start_ns: clock_ns,
                            rate_hz: 30.0,
                            label: format!("{name}: {} grasp, {gripper_name}", method.name()),
                        };
                        let config = TrialConfig {
                            seed: grasp_sim::trial_seed(trial.seed, 0),
                            ..trial
                        };
                        let report = simulate_grasp_recorded(
                            &rest.truth,
                            best,
                            gripper,
                            &config,
                            &mut recorder,
                            &recording,
                        )?;
                        clock_ns =
                            recording.end_ns(&report, &config) + grasp_sim::batch::RECORDING_GAP_NS;
                    }
                    if g == 0 {
                        grasps_per_source.push(grasps);
                    }
                }
            }
            views_out.push((scores, clouds, grasps_per_source));
            progress.advance(1);
        }
    }
    progress.end();
    let objects = skipped.objects_tried(&plan.names)?;
    let mcap = recorder.finish()?;
    let (view_scores, view_figures): (Vec<_>, Vec<_>) =
        views_out.into_iter().map(|(s, c, g)| (s, (c, g))).unzip();
    Ok(DemoReport {
        checkpoint,
        models: args.models.clone(),
        seed: args.seed,
        quick: args.quick,
        objects,
        skipped,
        views_per_object: plan.views,
        top: plan.top,
        dataset: dataset_dir,
        completion: completion_scores,
        mean_scale_m,
        view_scores,
        view_figures,
        success,
        hand: planning_hand(&grippers[0].1, &hand),
        mcap,
        elapsed_s: start.elapsed().as_secs_f64(),
    })
}

/// Builds (or resumes) the held-out dataset; returns its directory.
fn build_heldout_dataset(
    args: &DemoConfig,
    plan: &Plan,
    progress: &dyn Progress,
) -> Result<PathBuf> {
    let source = match &args.models {
        Some(dir) => Source::Models { dir: dir.clone() },
        None => Source::Procedural,
    };
    // Objects running off the image are skipped, as in the grasp views; the key says so,
    // so that a held-out set built before the rule is not resumed.
    let key = format!(
        "{source:?}|{:?}|{}|{}|{}|skip_off_image",
        plan.names, plan.scenes, plan.frames, args.seed
    );
    let dir = args.out.join("dataset").join(fingerprint(&key));
    let config = BuildConfig {
        out: dir.clone(),
        source,
        scenes: plan.scenes,
        every: 5,
        variants: vec![PairFrame::Camera],
        seed: args.seed,
        pair: PairConfig {
            skip_off_image: true,
            ..PairConfig::default()
        },
        scene: SceneConfig {
            frames: plan.frames,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        objects: plan.names.clone(),
        jobs: args.threads,
    };
    progress.begin("dataset", plan.scenes);
    let report = build_dataset(&config, &|| progress.advance(1))
        .with_context(|| format!("building the held-out dataset in {}", dir.display()))?;
    progress.end();
    if report.samples == 0 {
        return Err(EvalError::Invalid(format!(
            "the held-out dataset in {} has no pairs (objects never visible enough)",
            dir.display()
        )));
    }
    Ok(dir)
}

/// Per-object EMD/CD of the partial input, the checkpoint and the Oracle on every pair of
/// the held-out dataset (normalised units), and the mean normalisation scale (metres).
fn score_completion(
    dir: &Path,
    completer: &Completer,
    sizes: (usize, usize),
    progress: &dyn Progress,
) -> Result<(Vec<(String, ObjectScores)>, f64)> {
    let mut reader = DatasetReader::open(dir)
        .with_context(|| format!("opening the held-out dataset {}", dir.display()))?;
    let samples: Vec<usize> = (0..reader.samples().len()).collect();
    let mean_scale = samples
        .iter()
        .map(|&i| reader.samples()[i].scale as f64)
        .sum::<f64>()
        / samples.len().max(1) as f64;
    let epsilon = 1e-3;
    let loaded = LoadedNet {
        net: completer.net(),
        settings: completer.settings(),
        estimated_frame: completer.trained_in_estimated_frame(),
        label: "completion",
        dense: None,
    };
    let ours = evaluate_net(&loaded, &mut reader, &samples, epsilon, None, progress)?;
    let oracle = evaluate_oracle(&mut reader, &samples, epsilon)?;
    let partial = score_partial_inputs(&mut reader, &samples, sizes, epsilon)?;
    Ok((
        vec![
            ("Partial (input)".to_string(), partial),
            ("Ours".to_string(), ours),
            ("Oracle (resampled GT)".to_string(), oracle),
        ],
        mean_scale,
    ))
}

/// EMD (m) and CD-L2 (m²) of `cloud` against `truth`, both FPS-sampled to `n` points.
fn cloud_scores(
    auction: &AuctionEmd,
    cloud: &[Point3<f32>],
    truth: &[Point3<f32>],
    n: usize,
) -> Result<CloudScores> {
    let sample = |points: &[Point3<f32>]| -> Result<Vec<Point3<f32>>> {
        if points.len() >= n {
            let idx = farthest_point_down_sample(points, n)?;
            Ok(idx.into_iter().map(|i| points[i]).collect())
        } else {
            let c = cloud::fps::resample_to_count(&PointCloud::new(points.to_vec()), n, 0)?;
            Ok(c.points().to_vec())
        }
    };
    let (a, b) = (sample(cloud)?, sample(truth)?);
    let cd = metrics::chamfer::chamfer_distance(&a, &b)?;
    Ok(CloudScores {
        emd_m: auction.solve(&a, &b)?.cost,
        chamfer_l2_m2: cd.l2(),
    })
}
