//! Tables, JSON and figures of `cargo xtask eval-grasp` (and the demo's grasp section).
//!
//! Conventions: joint errors in degrees over the driven revolute joints and, apart, in
//! millimetres over the driven prismatic joints (a parallel jaw has only the latter), each
//! absent (JSON null, `–`) where the gripper has no such joint; pose errors in millimetres, success rates as fractions
//! in [0, 1] in JSON and percentages in tables, 95 % intervals by Wilson's score method.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::grasp_eval::{Method, TrialTally, wilson_interval};
use crate::grasp_experiments::LeftOut;
use crate::graspit_eval::{GraspItRecord, GraspItView};

/// How a trial passes, as the tables say it.
pub const PASS_RULE: &str = "A trial passes when, after the hold, the object is at least 5 cm above \
     the table and touched by at least two fingers (grasp_sim::PassRule::Lifted).";

/// `passed/tried = rate [95 % Wilson interval]`, or `–` without trials.
fn rate_cell(passed: usize, tried: usize) -> String {
    if tried == 0 {
        return "–".into();
    }
    let (lo, hi) = wilson_interval(passed, tried);
    format!(
        "{:.1} % [{:.1}, {:.1}] ({passed}/{tried})",
        100.0 * passed as f64 / tried as f64,
        100.0 * lo,
        100.0 * hi
    )
}
use crate::error::{EvalError, Result};
use crate::plot::{Bar, write_bar_chart};
use crate::table::{MarkdownTable, write_text_atomically};

/// The paper's real-robot table (PointNetGPD without / with TransSC, 10 trials each).
pub const PAPER_SUCCESS: [(&str, f64, f64); 6] = [
    ("cracker box", 0.7, 0.8),
    ("mug", 0.7, 1.0),
    ("meat can", 0.8, 1.0),
    ("pitcher base", 0.8, 0.8),
    ("bleach cleanser", 0.9, 0.9),
    ("power drill", 0.4, 0.5),
];

/// Everything one method did on one object in the GraspIt!-style experiment.
#[derive(Debug, Clone, Default)]
pub struct GraspItCell {
    /// Every executed grasp of the method on the object, over its views.
    pub records: Vec<GraspItRecord>,
    /// Grasps closed on the method's meshes, summed over the views.
    pub planned: usize,
    /// Views added to the cell.
    pub views: usize,
    /// Views whose cloud could not be meshed or gave no grasp, with why.
    pub failures: Vec<String>,
}

impl GraspItCell {
    /// Adds one view's result.
    pub fn add(&mut self, view: GraspItView) {
        self.views += 1;
        self.planned += view.planned;
        if let Some(why) = view.failed {
            self.failures.push(why);
        }
        self.records.extend(view.records);
    }

    fn summary(records: &[&GraspItRecord]) -> Summary {
        let n = records.len();
        // Mean and 95 % half interval (normal approximation) over the records that have
        // the value: a joint error exists only for the joint kinds the gripper drives.
        let stats = |f: &dyn Fn(&GraspItRecord) -> Option<f64>| {
            let values: Vec<f64> = records.iter().filter_map(|r| f(r)).collect();
            let k = values.len();
            if k == 0 {
                return (f64::NAN, f64::NAN);
            }
            let m = values.iter().sum::<f64>() / k as f64;
            if k < 2 {
                return (m, f64::NAN);
            }
            let var = values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (k - 1) as f64;
            (m, 1.96 * (var / k as f64).sqrt())
        };
        let (joint_error_deg, joint_ci) = stats(&|r| r.joint_error_deg);
        let (joint_error_mm, joint_mm_ci) = stats(&|r| r.joint_error_mm);
        let (pose_error_mm, pose_ci) = stats(&|r| Some(r.pose_error_mm));
        Summary {
            grasps: n,
            joint_error_deg,
            joint_ci,
            joint_error_mm,
            joint_mm_ci,
            pose_error_mm,
            pose_ci,
            held: records.iter().filter(|r| r.held).count(),
        }
    }
}

struct Summary {
    grasps: usize,
    /// Driven revolute joints, degrees; NaN when no record has one.
    joint_error_deg: f64,
    /// Half width of the 95 % interval of the mean (normal approximation).
    joint_ci: f64,
    /// Driven prismatic joints, millimetres; NaN when no record has one.
    joint_error_mm: f64,
    joint_mm_ci: f64,
    pose_error_mm: f64,
    pose_ci: f64,
    held: usize,
}

impl Summary {
    fn json(&self) -> Value {
        let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        json!({
            "grasps": self.grasps,
            "joint_error_deg": num(self.joint_error_deg),
            "joint_error_ci95_half_deg": num(self.joint_ci),
            "joint_error_mm": num(self.joint_error_mm),
            "joint_error_ci95_half_mm": num(self.joint_mm_ci),
            "pose_error_mm": num(self.pose_error_mm),
            "pose_error_ci95_half_mm": num(self.pose_ci),
            "held": self.held,
            "held_rate": num(self.held as f64 / self.grasps as f64),
        })
    }
}

/// Trials of one source's grasps with one gripper on one object.
pub type SuccessCell = TrialTally;

/// The whole evaluation.
#[derive(Debug, Clone)]
pub struct EvalReport {
    /// Names of the objects, in order.
    pub objects: Vec<String>,
    /// Held-out views per object.
    pub views_per_object: usize,
    /// Seed of the views, planners and trials.
    pub seed: u64,
    /// Completion checkpoint of the Ours rows (`None`: no Ours rows).
    pub checkpoint: Option<PathBuf>,
    /// Gripper of the GraspIt!-style experiment.
    pub graspit_gripper: String,
    /// GraspIt!-style: grasps planned per object, split over its views.
    pub grasps_per_object: usize,
    /// With/without completion: top-ranked grasps tried per view and source.
    pub top_per_view: usize,
    /// Grippers of the with/without-completion experiment.
    pub grippers: Vec<String>,
    /// (method, object) → GraspIt!-style results.
    pub graspit: BTreeMap<(Method, String), GraspItCell>,
    /// (source, gripper, object) → trials.
    pub success: BTreeMap<(Method, String, String), SuccessCell>,
    /// Objects left out, with why: too few of their views kept enough points inside the
    /// image (`dataset::DatasetError::TooFewViews`). Not in `objects`.
    pub skipped: LeftOut,
}

impl EvalReport {
    fn graspit_methods(&self) -> Vec<Method> {
        let mut m: Vec<Method> = self.graspit.keys().map(|(m, _)| *m).collect();
        m.dedup();
        m
    }

    fn success_sources(&self) -> Vec<Method> {
        let mut m: Vec<Method> = self.success.keys().map(|(m, _, _)| *m).collect();
        m.dedup();
        m
    }

    fn graspit_summary(&self, method: Method, object: Option<&str>) -> Summary {
        let records: Vec<&GraspItRecord> = self
            .graspit
            .iter()
            .filter(|((m, o), _)| *m == method && object.is_none_or(|x| x == o))
            .flat_map(|(_, c)| c.records.iter())
            .collect();
        GraspItCell::summary(&records)
    }

    /// Totals of one (source, gripper) over all objects.
    pub fn success_total(&self, source: Method, gripper: &str) -> SuccessCell {
        let mut total = SuccessCell::default();
        for ((m, g, _), c) in &self.success {
            if *m == source && g == gripper {
                total.add(c);
            }
        }
        total
    }

    /// AUC of the ranking score against the trial outcome over every trial of `gripper`.
    pub fn ranking_auc(&self, gripper: &str) -> Option<f64> {
        let mut all = SuccessCell::default();
        for ((_, g, _), c) in &self.success {
            if g == gripper {
                all.add(c);
            }
        }
        all.auc()
    }

    /// The JSON of every number (errors in degrees / mm, success rates as fractions 0–1).
    pub fn to_json(&self) -> Value {
        let mut graspit = serde_json::Map::new();
        for method in self.graspit_methods() {
            let mut objects = serde_json::Map::new();
            for object in &self.objects {
                if let Some(cell) = self.graspit.get(&(method, object.clone())) {
                    let mut s = self.graspit_summary(method, Some(object)).json();
                    s["planned"] = json!(cell.planned);
                    s["views"] = json!(cell.views);
                    s["failed_views"] = json!(cell.failures);
                    objects.insert(object.clone(), s);
                }
            }
            let paper = method
                .paper_graspit()
                .map(|(j, p)| json!({"joint_error_deg": j, "pose_error_mm": p}))
                .unwrap_or(Value::Null);
            graspit.insert(
                method.name().into(),
                json!({"objects": objects, "all": self.graspit_summary(method, None).json(), "paper": paper}),
            );
        }
        let mut success = serde_json::Map::new();
        for source in self.success_sources() {
            let mut per_gripper = serde_json::Map::new();
            for gripper in &self.grippers {
                let mut objects = serde_json::Map::new();
                for object in &self.objects {
                    if let Some(c) = self.success.get(&(source, gripper.clone(), object.clone())) {
                        objects.insert(object.clone(), c.to_json());
                    }
                }
                per_gripper.insert(
                    gripper.clone(),
                    json!({"objects": objects, "all": self.success_total(source, gripper).to_json()}),
                );
            }
            success.insert(source.name().into(), Value::Object(per_gripper));
        }
        let auc: serde_json::Map<String, Value> = self
            .grippers
            .iter()
            .map(|g| {
                (
                    g.clone(),
                    self.ranking_auc(g).map_or(Value::Null, |a| json!(a)),
                )
            })
            .collect();
        let paper_success: Vec<Value> = PAPER_SUCCESS
            .iter()
            .map(|(o, without, with)| json!({"object": o, "without_completion": without, "with_completion": with}))
            .collect();
        json!({
            "objects": self.objects,
            "skipped_objects": self.skipped.to_json(),
            "views_per_object": self.views_per_object,
            "seed": self.seed,
            "checkpoint": self.checkpoint,
            "units": {"joint_error": "degrees (driven revolute joints; null without any)", "joint_error_mm": "mm (driven prismatic joints; null without any)", "pose_error": "mm", "success_rate": "fraction"},
            "graspit": {"gripper": self.graspit_gripper, "grasps_per_object": self.grasps_per_object, "methods": graspit},
            "success": {"top_per_view": self.top_per_view, "grippers": self.grippers, "pass_rule": PASS_RULE, "ranking_auc": auc, "sources": success, "paper": paper_success},
        })
    }

    fn graspit_table(&self) -> MarkdownTable {
        let mut t = MarkdownTable::new([
            "method",
            "object",
            "grasps",
            "joint error (°)",
            "joint error (mm)",
            "pose error (mm)",
            "held on the true object",
            "paper joint (°)",
            "paper pose (mm)",
        ]);
        let f = |v: f64, ci: f64| match (v.is_finite(), ci.is_finite()) {
            (true, true) => format!("{v:.2} ± {ci:.2}"),
            (true, false) => format!("{v:.2}"),
            _ => "–".into(),
        };
        for method in self.graspit_methods() {
            let mut rows: Vec<(String, Summary)> = self
                .objects
                .iter()
                .filter(|o| self.graspit.contains_key(&(method, (*o).clone())))
                .map(|o| (o.clone(), self.graspit_summary(method, Some(o))))
                .collect();
            rows.push(("**all**".into(), self.graspit_summary(method, None)));
            for (object, s) in rows {
                let paper = method.paper_graspit().filter(|_| object == "**all**");
                t.push([
                    method.name().to_string(),
                    object,
                    s.grasps.to_string(),
                    f(s.joint_error_deg, s.joint_ci),
                    f(s.joint_error_mm, s.joint_mm_ci),
                    f(s.pose_error_mm, s.pose_ci),
                    if s.grasps > 0 {
                        format!("{:.0} %", 100.0 * s.held as f64 / s.grasps as f64)
                    } else {
                        "–".into()
                    },
                    paper.map_or("".into(), |(j, _)| format!("{j:.2}")),
                    paper.map_or("".into(), |(_, p)| format!("{p:.1}")),
                ]);
            }
        }
        t
    }

    /// Which objects had views not tried with which gripper, and why (the ground truth's
    /// cells; every source shares the view).
    fn unfit_lines(&self) -> String {
        let mut lines = String::new();
        for ((source, gripper, object), c) in &self.success {
            if *source != Method::GroundTruth || c.views_unfit == 0 {
                continue;
            }
            let mut reasons = c.unfit_reasons.clone();
            reasons.dedup();
            lines.push_str(&format!(
                "- {object}, {gripper}: {} of {} views not tried: {}\n",
                c.views_unfit,
                c.views + c.views_unfit,
                reasons.join("; ")
            ));
        }
        if lines.is_empty() {
            return lines;
        }
        format!(
            "\nViews where the object, as it came to rest, cannot fit the gripper (not tried; \
             `--include-unfit` tries them):\n\n{lines}"
        )
    }

    /// One line per gripper: the ranking score's AUC over all its trials.
    fn auc_lines(&self) -> String {
        let mut s = String::new();
        for g in &self.grippers {
            match self.ranking_auc(g) {
                Some(a) => s.push_str(&format!(
                    "- {g}: AUC of the ranking score against the trial outcome {a:.3}\n"
                )),
                None => s.push_str(&format!("- {g}: AUC undefined (one outcome only)\n")),
            }
        }
        s
    }

    fn success_table(&self) -> MarkdownTable {
        let mut header = vec!["source".to_string(), "gripper".to_string()];
        header.extend(self.objects.iter().cloned());
        header.extend([
            "all trials (95 % CI)".to_string(),
            "views: top grasp held (95 % CI)".to_string(),
            "views with no grasp".to_string(),
            "views unfit".to_string(),
            "mean slip, held (mm)".to_string(),
        ]);
        let mut t = MarkdownTable::new(header);
        for source in self.success_sources() {
            for gripper in &self.grippers {
                let mut row = vec![source.name().to_string(), gripper.clone()];
                for object in &self.objects {
                    row.push(
                        match self.success.get(&(source, gripper.clone(), object.clone())) {
                            Some(c) if c.trials > 0 => {
                                format!("{:.0} % ({}/{})", 100.0 * c.rate(), c.passed, c.trials)
                            }
                            Some(c) if c.views == 0 && c.views_unfit > 0 => "unfit".into(),
                            _ => "–".into(),
                        },
                    );
                }
                let total = self.success_total(source, gripper);
                row.push(rate_cell(total.passed, total.trials));
                row.push(rate_cell(total.views_top_held, total.views));
                row.push(format!("{}/{}", total.views_without_grasp, total.views));
                row.push(format!(
                    "{}/{}",
                    total.views_unfit,
                    total.views + total.views_unfit
                ));
                let slip = total.mean_held_slip_mm();
                row.push(if slip.is_finite() {
                    format!("{slip:.1}")
                } else {
                    "–".into()
                });
                t.push(row);
            }
        }
        t
    }

    /// Both tables with their headers and the paper's numbers.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        s.push_str(&self.skipped.markdown("Left out"));
        if !self.graspit.is_empty() {
            s.push_str(&format!(
                "## GraspIt!-style errors ({} gripper, {} grasps planned per object over {} views)\n\n\
                 Joint error: mean |Δq| of the driven joints between the grasp closed on the method's \
                 mesh and on the true mesh (degrees; ± is the 95 % interval of the mean). Pose error: \
                 difference of where the approach stopped (mm). The paper's numbers (GraspIt!, \
                 Barrett hand, four YCB objects) are in the last columns of the **all** rows.\n\n",
                self.graspit_gripper, self.grasps_per_object, self.views_per_object
            ));
            s.push_str(&self.graspit_table().render());
            s.push('\n');
        }
        if !self.success.is_empty() {
            s.push_str(&format!(
                "## Grasp success with and without completion (top {} GPG grasps per view, {} views per object)\n\n\
                 Full trials (approach, close, lift 10 cm, shake, hold) on the true object. {PASS_RULE} \
                 Rates are over the trials tried (a view without a grasp adds none) and over views \
                 (a view passes when its top-ranked grasp held; a view without a grasp fails).\n\n",
                self.top_per_view, self.views_per_object
            ));
            s.push_str(&self.success_table().render());
            s.push_str(&self.unfit_lines());
            s.push_str("\nRanking (grasp_quality::ranking):\n\n");
            s.push_str(&self.auc_lines());
            s.push_str(
                "\nThe paper (real UR5 + Robotiq 3-finger, PointNetGPD, 10 trials per object):\n\n",
            );
            let mut t = MarkdownTable::new(["object", "without completion", "with TransSC"]);
            for (o, a, b) in PAPER_SUCCESS {
                t.push([
                    o.to_string(),
                    format!("{:.0} %", 100.0 * a),
                    format!("{:.0} %", 100.0 * b),
                ]);
            }
            s.push_str(&t.render());
        }
        s
    }

    fn graspit_csv(&self) -> String {
        let mut s = String::from(
            "method,object,grasps,joint_error_deg,joint_error_mm,pose_error_mm,held_rate\n",
        );
        for ((method, object), cell) in &self.graspit {
            let sum = self.graspit_summary(*method, Some(object));
            s.push_str(&format!(
                "{},{},{},{},{},{},{}\n",
                method.name(),
                object,
                sum.grasps,
                sum.joint_error_deg,
                sum.joint_error_mm,
                sum.pose_error_mm,
                if cell.records.is_empty() {
                    f64::NAN
                } else {
                    sum.held as f64 / sum.grasps as f64
                }
            ));
        }
        s
    }

    fn success_csv(&self) -> String {
        let mut s = String::from(
            "source,gripper,object,trials,passed,success_rate,ci95_low,ci95_high,views,views_without_grasp,views_top_held,view_success_rate,mean_held_slip_mm\n",
        );
        for ((source, gripper, object), c) in &self.success {
            let (lo, hi) = wilson_interval(c.passed, c.trials);
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                source.name(),
                gripper,
                object,
                c.trials,
                c.passed,
                c.rate(),
                lo,
                hi,
                c.views,
                c.views_without_grasp,
                c.views_top_held,
                c.view_rate(),
                c.mean_held_slip_mm()
            ));
        }
        s
    }
}

/// Series colours: partial grey, mirror orange, ours blue (canonical) / purple (camera),
/// ground truth green; a second gripper gets the lighter shade.
fn method_color(method: Method, light: bool) -> [u8; 3] {
    let (dark, lighter) = match method {
        Method::Partial => ([110, 110, 110], [180, 180, 180]),
        Method::Mirror => ([230, 120, 20], [250, 190, 120]),
        Method::OursCanonical => ([31, 119, 180], [140, 190, 230]),
        Method::OursCamera => ([120, 60, 170], [190, 150, 220]),
        Method::GroundTruth => ([44, 160, 44], [150, 220, 150]),
    };
    if light { lighter } else { dark }
}

/// Writes eval.json, the markdown and CSV tables and the two bar charts into `out`.
pub fn write_report(report: &EvalReport, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| EvalError::io(out, e))?;
    write_text_atomically(
        &out.join("eval.json"),
        &serde_json::to_string_pretty(&report.to_json())?,
    )?;
    let mut md = String::from("# Grasp evaluation\n\n");
    md.push_str(&report.markdown());
    if !report.success.is_empty() {
        let sources = report.success_sources();
        let mut legend = Vec::new();
        for s in &sources {
            for (i, g) in report.grippers.iter().enumerate() {
                legend.push(format!(
                    "{} / {}{}",
                    s.name(),
                    g,
                    if i > 0 { " (lighter)" } else { "" }
                ));
            }
        }
        md.push_str(&format!(
            "\n![success](success.png)\n\nBars: success rate per object, then all objects; whiskers: 95 % \
             Wilson interval; y from 0 to 100 %. Colour squares, left to right: {}.\n",
            legend.join(", ")
        ));
        let mut colors = Vec::new();
        for s in &sources {
            for i in 0..report.grippers.len() {
                colors.push(method_color(*s, i > 0));
            }
        }
        let mut groups: Vec<Vec<Bar>> = Vec::new();
        for object in report.objects.iter().map(Some).chain([None]) {
            let mut bars = Vec::new();
            for s in &sources {
                for g in &report.grippers {
                    let c = match object {
                        Some(o) => report
                            .success
                            .get(&(*s, g.clone(), o.clone()))
                            .cloned()
                            .unwrap_or_default(),
                        None => report.success_total(*s, g),
                    };
                    let interval = (c.trials > 0).then(|| wilson_interval(c.passed, c.trials));
                    bars.push(Bar {
                        value: c.rate(),
                        interval,
                    });
                }
            }
            groups.push(bars);
        }
        write_bar_chart(&out.join("success.png"), &colors, &groups, 1.0)?;
        write_text_atomically(&out.join("success.csv"), &report.success_csv())?;
        write_text_atomically(&out.join("success.md"), &report.success_table().render())?;
    }
    if !report.graspit.is_empty() {
        let methods = report.graspit_methods();
        let colors: Vec<[u8; 3]> = methods.iter().map(|m| method_color(*m, false)).collect();
        let summaries: Vec<Summary> = methods
            .iter()
            .map(|m| report.graspit_summary(*m, None))
            .collect();
        let bar = |v: f64, ci: f64| Bar {
            value: v,
            interval: ci.is_finite().then(|| ((v - ci).max(0.0), v + ci)),
        };
        // Two groups: joint error and pose error (mm), on one axis. The joint error is in
        // degrees, or in mm for a gripper that drives only prismatic joints.
        let prismatic_only = summaries.iter().all(|s| !s.joint_error_deg.is_finite())
            && summaries.iter().any(|s| s.joint_error_mm.is_finite());
        let joint_unit = if prismatic_only { "mm" } else { "°" };
        let groups = vec![
            summaries
                .iter()
                .map(|s| {
                    if prismatic_only {
                        bar(s.joint_error_mm, s.joint_mm_ci)
                    } else {
                        bar(s.joint_error_deg, s.joint_ci)
                    }
                })
                .collect::<Vec<_>>(),
            summaries
                .iter()
                .map(|s| bar(s.pose_error_mm, s.pose_ci))
                .collect(),
        ];
        let y_max = groups
            .iter()
            .flatten()
            .filter_map(|b| b.interval.map(|(_, hi)| hi).or(Some(b.value)))
            .filter(|v| v.is_finite())
            .fold(1.0_f64, f64::max)
            * 1.1;
        write_bar_chart(&out.join("graspit_errors.png"), &colors, &groups, y_max)?;
        let names: Vec<&str> = methods.iter().map(|m| m.name()).collect();
        md.push_str(&format!(
            "\n![graspit errors](graspit_errors.png)\n\nLeft group: joint error ({joint_unit}); right group: \
             pose error (mm); y from 0 to {y_max:.1}; whiskers: 95 % interval of the mean. Colour \
             squares, left to right: {}.\n",
            names.join(", ")
        ));
        write_text_atomically(&out.join("graspit.csv"), &report.graspit_csv())?;
        write_text_atomically(&out.join("graspit.md"), &report.graspit_table().render())?;
    }
    write_text_atomically(&out.join("report.md"), &md)?;
    Ok(())
}
