//! What `cargo xtask demo` measured and how it is shown: `report.md` with markdown tables and
//! PNG figures under `figures/`, and `demo.json` (the same numbers, unscaled).
//!
//! Units: the dataset table is in normalised units (complete object in the unit ball; EMD is
//! the mean unsquared matched distance, CD is CD-L2, the sum of both mean squared
//! nearest-neighbour distances) and printed ×10² / ×10³ as the paper's Tables I–II; the view
//! scores are metres (EMD, m) and square metres (CD-L2, m²). Success rates are passed / tried
//! with 95 % Wilson score intervals.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cloud::normalize::UnitSphereNormalization;
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::Point3;
use serde::Serialize;
use serde_json::{Value, json};

use crate::completion_eval::{ObjectScores, render_tables};
use crate::error::{Context, EvalError, Result};
use crate::grasp_eval::{Method, TrialTally, wilson_interval};
use crate::grasp_experiments::LeftOut;
use crate::plot::{Bar, render_clouds, write_bar_chart};
use crate::plot_grasps::render_grasps;
use crate::table::{MarkdownTable, write_text_atomically};
use crate::tally::{pair_views, paired_rate_difference};

/// The grippers of the with/without-completion trials.
pub const GRIPPERS: [&str; 2] = ["parallel", "three-finger"];
/// Where grasps are proposed: without completion, with it, and on the truth (the ceiling).
pub const SOURCES: [Method; 3] = [Method::Partial, Method::OursCamera, Method::GroundTruth];
pub(crate) const SOURCE_COLORS: [[u8; 3]; 3] = [[150, 150, 150], [31, 119, 180], [44, 160, 44]];

/// EMD (m) and CD-L2 (m²) of one cloud against the true shape.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CloudScores {
    /// EMD, the mean unsquared matched distance, metres.
    pub emd_m: f64,
    /// CD-L2, the sum of both mean squared nearest-neighbour distances, square metres.
    pub chamfer_l2_m2: f64,
}

/// The partial and the completed cloud of one held-out view, scored in metres.
#[derive(Debug, Clone, Serialize)]
pub struct ViewScores {
    /// Name of the object.
    pub object: String,
    /// Index of the held-out view of the object (0 first).
    pub view: usize,
    /// Scores of the partial cloud as seen.
    pub partial: CloudScores,
    /// Scores of the completed cloud the grasps were planned on: the completion snapped and
    /// fused with the seen points by visibility, the steps of `complete --fuse
    /// --whole-silhouette` (`grasp_eval::Method::OursCamera`).
    pub completed: CloudScores,
}

/// Trials of one source's top grasps with one gripper on one view.
#[derive(Debug, Clone, Serialize)]
pub struct SuccessRow {
    /// Name of the object.
    pub object: String,
    /// Index of the held-out view of the object (0 first).
    pub view: usize,
    /// The cloud the grasps were proposed on.
    pub source: Method,
    /// Name of the gripper that ran the trials (one of [`GRIPPERS`]).
    pub gripper: String,
    /// Trials passed and tried, and the per-view counts.
    #[serde(flatten)]
    pub tally: TrialTally,
}

/// Clouds (partial, completed, truth; rest frame, metres) and ranked grasps per source.
pub type ViewFigures = (Vec<Vec<Point3<f32>>>, Vec<Vec<Grasp>>);

/// Everything the demo measured.
pub struct DemoReport {
    /// The completion checkpoint used.
    pub checkpoint: PathBuf,
    /// Folder of the object meshes (`None`: the procedural objects).
    pub models: Option<PathBuf>,
    /// Seed of the scenes, views, completion and grasps.
    pub seed: u64,
    /// Whether this was the `--quick` smoke run.
    pub quick: bool,
    /// Names of the objects whose grasps were tried, in order.
    pub objects: Vec<String>,
    /// Objects left out of the grasps, with why: too few of their views kept enough points
    /// inside the image (`dataset::DatasetError::TooFewViews`). Not in `objects`.
    pub skipped: LeftOut,
    /// Held-out grasp views per object.
    pub views_per_object: usize,
    /// Top-ranked grasps tried per view, source and gripper.
    pub top: usize,
    /// Folder of the held-out completion dataset.
    pub dataset: PathBuf,
    /// (row name, per-object scores), normalised units.
    pub completion: Vec<(String, ObjectScores)>,
    /// Mean normalisation scale of the dataset samples, metres (metres = normalised · scale).
    pub mean_scale_m: f64,
    /// Completion scores of every held-out view, metres.
    pub view_scores: Vec<ViewScores>,
    /// Clouds and grasps for the figures, one entry per view, same order as `view_scores`.
    pub view_figures: Vec<ViewFigures>,
    /// Grasp trials per object, view, source and gripper.
    pub success: Vec<SuccessRow>,
    /// The planning hand of the first gripper (parallel jaw), for drawing grasps.
    pub hand: HandGeometry,
    /// Path of the Foxglove MCAP recording.
    pub mcap: PathBuf,
    /// Wall-clock time of the whole demo, seconds.
    pub elapsed_s: f64,
}

/// Bootstrap resamples of [`DemoReport::completion_gains`].
pub const GAIN_RESAMPLES: usize = 2000;

/// What completing the partial first did to one gripper's success ([`DemoReport::completion_gains`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompletionGain {
    /// Name of the gripper.
    pub gripper: String,
    /// Views tried with grasps on both the partial and the completed cloud.
    pub views: usize,
    /// Completed minus partial success rate over those views' trials, with its 95 % paired
    /// bootstrap interval; `None` when either has no trial.
    pub gain: Option<(f64, (f64, f64))>,
}

/// Files written by [`write_demo_report`], relative to the output folder.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DemoFiles {
    /// The markdown report (`report.md`).
    pub report: String,
    /// The JSON of every number (`demo.json`).
    pub json: String,
    /// File name of the MCAP recording.
    pub mcap: String,
    /// The PNG figures (`figures/*.png`).
    pub figures: Vec<String>,
}

/// A table cell: passed/tried = rate [95 % interval], then the views whose top grasp held.
fn tally_cell(t: &TrialTally) -> String {
    if t.views == 0 && t.views_unfit > 0 {
        return format!(
            "unfit ({} views: the object cannot fit the gripper)",
            t.views_unfit
        );
    }
    let (lo, hi) = wilson_interval(t.passed, t.trials);
    let (vlo, vhi) = wilson_interval(t.views_top_held, t.views);
    format!(
        "{}/{} = {:.0} % [{:.0}, {:.0}]; views {}/{} = {:.0} % [{:.0}, {:.0}], {} without a grasp, {} unfit",
        t.passed,
        t.trials,
        100.0 * t.passed as f64 / t.trials.max(1) as f64,
        100.0 * lo,
        100.0 * hi,
        t.views_top_held,
        t.views,
        100.0 * t.views_top_held as f64 / t.views.max(1) as f64,
        100.0 * vlo,
        100.0 * vhi,
        t.views_without_grasp,
        t.views_unfit
    )
}

/// A cell with no trial (the object did not fit, or no grasp was found) has no bar and
/// no whisker: the 0–100 % interval of 0/0 would read as a measurement.
fn tally_bar(t: &TrialTally) -> Bar {
    Bar {
        value: t.passed as f64 / t.trials.max(1) as f64,
        interval: (t.trials > 0).then(|| wilson_interval(t.passed, t.trials)),
    }
}

/// A file-name-safe form of an object name.
fn file_stem(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl DemoReport {
    /// Trials summed over views: (object or `all`, source, gripper) → tally.
    fn tallies(&self) -> BTreeMap<(String, Method, String), TrialTally> {
        let mut out: BTreeMap<(String, Method, String), TrialTally> = BTreeMap::new();
        for r in &self.success {
            for object in [r.object.clone(), "all".to_string()] {
                out.entry((object, r.source, r.gripper.clone()))
                    .or_default()
                    .add(&r.tally);
            }
        }
        out
    }

    fn success_table(&self) -> String {
        let tallies = self.tallies();
        let mut header = vec!["object".to_string(), "gripper".to_string()];
        header.extend(SOURCES.iter().map(|s| s.name().to_string()));
        let mut table = MarkdownTable::new(header);
        let mut objects = self.objects.clone();
        objects.push("all".into());
        for object in &objects {
            for gripper in GRIPPERS {
                let mut row = vec![object.clone(), gripper.to_string()];
                for source in SOURCES {
                    let t = tallies
                        .get(&(object.clone(), source, gripper.to_string()))
                        .cloned()
                        .unwrap_or_default();
                    row.push(tally_cell(&t));
                }
                table.push(row);
            }
        }
        table.render()
    }

    /// Per gripper: the views both the partial and the completion were tried on, and the
    /// completion's gain in success rate over the partial on them with its paired 95 %
    /// bootstrap interval ([`paired_rate_difference`], [`GAIN_RESAMPLES`] resamples seeded
    /// by the run's seed); `None` without trials.
    pub fn completion_gains(&self) -> Vec<CompletionGain> {
        GRIPPERS
            .iter()
            .map(|&gripper| {
                let tried = |source: Method| {
                    self.success
                        .iter()
                        .filter(move |r| r.gripper == gripper && r.source == source)
                        .filter(|r| r.tally.views > 0)
                        .map(|r| {
                            (
                                (r.object.as_str(), r.view),
                                (r.tally.passed, r.tally.trials),
                            )
                        })
                };
                let views = pair_views(tried(Method::Partial), tried(Method::OursCamera));
                CompletionGain {
                    gripper: gripper.to_string(),
                    views: views.len(),
                    gain: paired_rate_difference(&views, GAIN_RESAMPLES, self.seed),
                }
            })
            .collect()
    }

    fn gain_table(&self) -> String {
        let mut table = MarkdownTable::new([
            "gripper",
            "views tried by both",
            "completed − partial, points of success rate [95 % paired interval]",
        ]);
        for g in self.completion_gains() {
            let cell = match g.gain {
                Some((d, (lo, hi))) => {
                    format!("{:+.1} [{:+.1}, {:+.1}]", d * 100.0, lo * 100.0, hi * 100.0)
                }
                None => "no trials".into(),
            };
            table.push([g.gripper, g.views.to_string(), cell]);
        }
        table.render()
    }

    fn view_table(&self) -> String {
        let mut table = MarkdownTable::new([
            "object",
            "view",
            "partial EMD (mm)",
            "completed EMD (mm)",
            "partial CD-L2 (mm²)",
            "completed CD-L2 (mm²)",
        ]);
        let cells = |object: String, view: String, s: [&CloudScores; 2]| {
            [
                object,
                view,
                format!("{:.1}", s[0].emd_m * 1e3),
                format!("{:.1}", s[1].emd_m * 1e3),
                format!("{:.1}", s[0].chamfer_l2_m2 * 1e6),
                format!("{:.1}", s[1].chamfer_l2_m2 * 1e6),
            ]
        };
        for v in &self.view_scores {
            let s = [&v.partial, &v.completed];
            table.push(cells(v.object.clone(), v.view.to_string(), s));
        }
        let mean = self.mean_view_scores();
        table.push(cells(
            "mean".into(),
            self.view_scores.len().to_string(),
            [&mean[0], &mean[1]],
        ));
        table.render()
    }

    /// Mean over the views of the partial's and the completed cloud's scores (NaN without
    /// views).
    pub fn mean_view_scores(&self) -> [CloudScores; 2] {
        let n = self.view_scores.len() as f64;
        let mean = |f: &dyn Fn(&ViewScores) -> &CloudScores| CloudScores {
            emd_m: self.view_scores.iter().map(|v| f(v).emd_m).sum::<f64>() / n,
            chamfer_l2_m2: self
                .view_scores
                .iter()
                .map(|v| f(v).chamfer_l2_m2)
                .sum::<f64>()
                / n,
        };
        [mean(&|v| &v.partial), mean(&|v| &v.completed)]
    }

    /// The short summary printed to stdout.
    pub fn summary(&self) -> String {
        format!(
            "demo: {} objects, {} views each, top {} grasps, {:.0} s\n\n\
             Completion on the held-out dataset:\n\n{}\n\
             Grasp success on the true objects (passed/tried, 95 % interval):\n\n{}\n{}",
            self.objects.len(),
            self.views_per_object,
            self.top,
            self.elapsed_s,
            render_tables(&self.completion, self.mean_scale_m),
            self.success_table(),
            self.gain_table()
        )
    }

    /// `demo.json`: every number of the report, unscaled.
    pub fn to_json(&self, files: &DemoFiles) -> Value {
        let completion: BTreeMap<&str, &ObjectScores> = self
            .completion
            .iter()
            .map(|(n, s)| (n.as_str(), s))
            .collect();
        let success: Vec<Value> = self
            .tallies()
            .into_iter()
            .map(|((object, source, gripper), t)| {
                let mut cell = t.to_json();
                cell["object"] = json!(object);
                cell["source"] = json!(source);
                cell["gripper"] = json!(gripper);
                cell["ranking_auc"] = json!(t.auc());
                cell
            })
            .collect();
        json!({
            "checkpoint": self.checkpoint,
            "models": self.models,
            "seed": self.seed,
            "quick": self.quick,
            "objects": self.objects,
            "skipped_objects": self.skipped.to_json(),
            "views_per_object": self.views_per_object,
            "top": self.top,
            "dataset": self.dataset,
            "completion_normalised": completion,
            "mean_scale_m": self.mean_scale_m,
            "view_scores": self.view_scores,
            "success": success,
            "success_per_view": self.success,
            "completion_gain": self.completion_gains().iter().map(|g| json!({
                "gripper": g.gripper,
                "views": g.views,
                "difference": g.gain.map(|(d, _)| d),
                "ci95": g.gain.map(|(_, ci)| [ci.0, ci.1]),
            })).collect::<Vec<_>>(),
            "elapsed_s": self.elapsed_s,
            "files": files,
        })
    }
}

/// Writes `figures/*.png`, `report.md` and `demo.json` into `out`; returns what it wrote.
pub fn write_demo_report(report: &DemoReport, out: &Path) -> Result<DemoFiles> {
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| EvalError::io(&fig_dir, e))?;
    let mut files = DemoFiles {
        report: "report.md".into(),
        json: "demo.json".into(),
        mcap: report
            .mcap
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        figures: Vec::new(),
    };
    let mut md = String::new();
    md.push_str("# transsc-rs demo\n\n");
    md.push_str(&format!(
        "Checkpoint `{}`; objects: {} ({}); seed {}; {} held-out views per object; top {} \
         grasps per source and gripper; {:.0} s on this machine. Recording for Foxglove: \
         `{}` (clouds on `/demo/*`, grasps on `/demo/grasps/<source>/<gripper>`, the best grasp's trial per \
         source and gripper on `/sim/*` and `/tf`; for ROS 2, the clouds as PointCloud2 on \
         `/demo/<source>/points` and the ranked grasps as PoseArray and GraspArray on \
         `/demo/grasps/<source>/<gripper>/poses` and `.../grasp_array`, frame `world`).\n\n",
        report.checkpoint.display(),
        report.objects.join(", "),
        match &report.models {
            Some(d) => format!("meshes in {}", d.display()),
            None => "procedural".into(),
        },
        report.seed,
        report.views_per_object,
        report.top,
        report.elapsed_s,
        files.mcap,
    ));
    md.push_str(&report.skipped.markdown("Left out of the grasps"));

    md.push_str("## Completion on the held-out dataset\n\n");
    md.push_str(&format!(
        "Every camera-frame pair of `{}` (scenes seeded apart from training).\n\n",
        report.dataset.display()
    ));
    md.push_str(&render_tables(&report.completion, report.mean_scale_m));
    md.push_str(
        "The paper (Tables I–II, YCB objects, 2048 points): TransSC (flat) average EMD ×10² 5.9, \
         CD ×10³ 1.88; Oracle 2.7 / 0.23. Ours are 512-point clouds of the cpu config on \
         procedural or given objects, so compare the rows here with each other.\n\n",
    );
    let objects_with_scores: Vec<String> = report
        .completion
        .iter()
        .flat_map(|(_, s)| s.keys().cloned())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    for (metric, pick, name) in [
        (
            "EMD",
            (|s: &crate::completion_eval::Score| s.emd) as fn(&_) -> f64,
            "emd",
        ),
        ("CD-L2", |s: &crate::completion_eval::Score| s.cd, "cd"),
    ] {
        let values: Vec<Vec<Bar>> = objects_with_scores
            .iter()
            .map(|o| {
                report
                    .completion
                    .iter()
                    .map(|(_, s)| Bar {
                        value: s.get(o).map(pick).unwrap_or(f64::NAN),
                        interval: None,
                    })
                    .collect()
            })
            .collect();
        let y_max = values
            .iter()
            .flatten()
            .map(|b| b.value)
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            * 1.1;
        let file = format!("completion-{name}.png");
        write_bar_chart(&fig_dir.join(&file), &SOURCE_COLORS, &values, y_max)?;
        md.push_str(&format!(
            "![{metric} per object](figures/{file})\n\n{metric} per object (normalised units), \
             groups left to right: {}; bars: partial input (grey), ours (blue), Oracle (green).\n\n",
            objects_with_scores.join(", "),
        ));
        files.figures.push(format!("figures/{file}"));
    }

    md.push_str("## Held-out views: partial, completed, ground truth\n\n");
    md.push_str(
        "Each object's first view in its rest frame, scaled into the unit ball of the true \
         shape, seen from the front (x right, z up): partial (grey) | completed (blue) | \
         ground truth (green).\n\n",
    );
    for (scores, (clouds, grasps)) in report.view_scores.iter().zip(&report.view_figures) {
        if scores.view != 0 || clouds.len() != 3 {
            continue;
        }
        let stem = file_stem(&scores.object);
        let norm = UnitSphereNormalization::fit(&clouds[2])
            .with_context(|| format!("normalising the clouds of {}", scores.object))?;
        let normalised: Vec<Vec<Point3<f32>>> = clouds
            .iter()
            .map(|c| c.iter().map(|p| norm.apply_point(p)).collect())
            .collect();
        let refs: Vec<&[Point3<f32>]> = normalised.iter().map(|c| c.as_slice()).collect();
        let file = format!("{stem}-clouds.png");
        render_clouds(&fig_dir.join(&file), &refs, 256)?;
        md.push_str(&format!(
            "**{}**\n\n![{}](figures/{file})\n\n",
            scores.object, scores.object
        ));
        files.figures.push(format!("figures/{file}"));
        for (s, label) in [(0usize, "partial"), (1, "completed")] {
            let file = format!("{stem}-grasps-{label}.png");
            render_grasps(
                &fig_dir.join(&file),
                &clouds[s],
                &grasps[s],
                &report.hand,
                256,
            )?;
            files.figures.push(format!("figures/{file}"));
        }
        md.push_str(&format!(
            "Top {} parallel-jaw grasps proposed on the partial cloud (left pair: front, top) \
             and on the completed cloud (right pair); the best in red.\n\n\
             ![grasps on the partial](figures/{stem}-grasps-partial.png) \
             ![grasps on the completed](figures/{stem}-grasps-completed.png)\n\n",
            report.top
        ));
    }
    md.push_str(
        "Completion scored in metres on every view (512 FPS points against 512 of the truth): \
         the partial, and the completed cloud the grasps below were planned on: the \
         completion snapped onto the seen points and fused with them by visibility, as \
         `complete --fuse --whole-silhouette` gives it (the seen points, and the completion \
         only where the camera could not see):\n\n",
    );
    md.push_str(&report.view_table());

    md.push_str("\n## Grasp success with and without completion\n\n");
    md.push_str(
        "GPG grasps proposed on each source cloud, ranked by the analytic score; the top K run \
         in the simulator on the true object (approach from 20 cm, close, lift, shake, hold). \
         A trial passes when, after the hold, the object is at least 5 cm above the table and \
         touched by at least two fingers. Cells: passed/tried = rate [95 % Wilson interval] \
         over the trials tried, then the views whose top-ranked grasp held (a view without a \
         grasp is a failed view, and adds no trial).\n\n",
    );
    md.push_str(&report.success_table());
    md.push_str(
        "\nWhat completing first changed, on the views both clouds were tried on: the \
         difference of the pooled rates, and a 95 % interval from resampling the views \
         (their trials share the object's pose, so they move together):\n\n",
    );
    md.push_str(&report.gain_table());
    md.push_str(
        "\nThe paper (Table VI, real UR5 + Robotiq 3-finger, six YCB objects, 10 tries each): \
         PointNetGPD 71.67 % without completion, 83.33 % with TransSC.\n\n",
    );
    let tallies = report.tallies();
    let mut groups = report.objects.clone();
    groups.push("all".into());
    for gripper in GRIPPERS {
        let values: Vec<Vec<Bar>> = groups
            .iter()
            .map(|o| {
                SOURCES
                    .iter()
                    .map(|&s| {
                        tally_bar(
                            &tallies
                                .get(&(o.clone(), s, gripper.to_string()))
                                .cloned()
                                .unwrap_or_default(),
                        )
                    })
                    .collect()
            })
            .collect();
        let file = format!("success-{gripper}.png");
        write_bar_chart(&fig_dir.join(&file), &SOURCE_COLORS, &values, 1.0)?;
        md.push_str(&format!(
            "![success, {gripper}](figures/{file})\n\nSuccess rate with the {gripper} gripper \
             (0 to 1, whiskers: 95 % intervals), groups left to right: {}; bars: partial \
             (grey), completed (blue), ground truth (green).\n\n",
            groups.join(", ")
        ));
        files.figures.push(format!("figures/{file}"));
    }
    write_text_atomically(&out.join("report.md"), &md)?;
    let json = serde_json::to_string_pretty(&report.to_json(&files))?;
    write_text_atomically(&out.join("demo.json"), &json)?;
    Ok(files)
}
