//! Both grasp experiments over many objects and views (`cargo xtask eval-grasp`): the
//! GraspIt!-style errors and success with and without completion, added up into an
//! [`EvalReport`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use completion::Completer;
use dataset::DatasetError;
use dataset::synthetic::ObjectCatalog;
use dataset::views::{ObjectView, ViewConfig, render_object_views};
use grasp_proposal::HandGeometry;
use grasp_sim::{GripperModel, TrialConfig};
use serde_json::{Value, json};

use crate::error::{Context, EvalError, Result};
use crate::grasp_eval::{
    Method, Protocol, RestView, SuccessView, builtin_gripper, success_view, unfit_per_gripper,
};
use crate::grasp_report::EvalReport;
use crate::graspit_eval::{GraspItView, graspit_view};
use crate::progress::Progress;

/// The held-out views of one object, or why it is left out.
pub enum HeldOutViews {
    /// The views asked for (`dataset::views::render_object_views`, default settings).
    Views(Vec<ObjectView>),
    /// Too few of its views kept enough points inside the image, or it fell off the table in
    /// the draws (`dataset::DatasetError::TooFewViews`, its message): a property of the
    /// object (a toy airplane wider than the image, a board larger than the table), so a run
    /// over many objects leaves it out and goes on.
    LeftOut(String),
}

/// `count` held-out views of `name` from `seed` ([`HeldOutViews`]); every other error of the
/// views is an error.
pub fn held_out_views(
    catalog: &ObjectCatalog,
    name: &str,
    count: usize,
    seed: u64,
) -> Result<HeldOutViews> {
    match render_object_views(catalog, name, count, &ViewConfig::default(), seed) {
        Ok(views) => Ok(HeldOutViews::Views(views)),
        Err(e @ DatasetError::TooFewViews { .. }) => Ok(HeldOutViews::LeftOut(e.to_string())),
        Err(e) => Err(e).with_context(|| format!("rendering views of {name}")),
    }
}

/// The objects a run over many objects left out, each with why (the message of
/// [`HeldOutViews::LeftOut`]), in the order met; the demo and eval-grasp report them alike.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LeftOut(pub Vec<(String, String)>);

impl LeftOut {
    /// The names of `names` not left out, in order; an error naming every reason when all
    /// of them are.
    pub fn objects_tried(&self, names: &[String]) -> Result<Vec<String>> {
        let tried: Vec<String> = names
            .iter()
            .filter(|n| !self.0.iter().any(|(o, _)| o == *n))
            .cloned()
            .collect();
        if tried.is_empty() && !names.is_empty() {
            let reasons: Vec<&str> = self.0.iter().map(|(_, r)| r.as_str()).collect();
            return Err(EvalError::Invalid(format!(
                "no object gave its views: {}",
                reasons.join("; ")
            )));
        }
        Ok(tried)
    }

    /// `[{object, reason}]`, the `skipped_objects` of `eval.json` and `demo.json`.
    pub fn to_json(&self) -> Value {
        self.0
            .iter()
            .map(|(object, reason)| json!({"object": object, "reason": reason}))
            .collect()
    }

    /// `what` (too few views kept: seen whole inside the image with enough points, and
    /// resting on the table), then one line per object; empty when nothing was left out.
    pub fn markdown(&self, what: &str) -> String {
        if self.0.is_empty() {
            return String::new();
        }
        let mut s = format!(
            "{what} (too few views kept: each needs enough points inside the image, and the \
             object resting on the table):\n\n"
        );
        for (_, reason) in &self.0 {
            s.push_str(&format!("- {reason}\n"));
        }
        s.push('\n');
        s
    }
}

/// What [`run_grasp_experiments`] runs: `cargo xtask eval-grasp`'s flags.
#[derive(Clone, Debug)]
pub struct GraspExperiments {
    /// Completion checkpoint for the Ours rows; without it only Partial, Mirror and the
    /// ground truth run.
    pub checkpoint: Option<PathBuf>,
    /// Objects: the meshes in this folder, one subfolder per object (`None`: procedural).
    pub models: Option<PathBuf>,
    /// Only these objects (empty: all).
    pub objects: Vec<String>,
    /// Held-out views per object.
    pub views: usize,
    /// GraspIt!-style: grasps planned per object, split over its views.
    pub grasps: usize,
    /// With/without completion: top-ranked grasps tried per view and source.
    pub top: usize,
    /// Gripper of the GraspIt!-style experiment.
    pub graspit_gripper: String,
    /// Grippers of the with/without-completion experiment.
    pub grippers: Vec<String>,
    /// Which experiments: `graspit`, `success`.
    pub experiments: Vec<String>,
    /// Also try views where the object, as it rests, cannot fit the gripper.
    pub include_unfit: bool,
    /// Seeds views, planners and trials.
    pub seed: u64,
    /// Worker threads of the completion network.
    pub threads: usize,
}

/// Runs the experiments `config` asks for over its objects and views; run it inside the
/// caller's rayon pool.
pub fn run_grasp_experiments(
    args: &GraspExperiments,
    progress: &dyn Progress,
) -> Result<EvalReport> {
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
            let completer = Completer::load(path)
                .and_then(|c| c.with_threads(args.threads))
                .with_context(|| format!("loading checkpoint {}", path.display()))?;
            Some(completer)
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
        .collect::<Result<_>>()?;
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

    progress.begin("views", names.len() * args.views);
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
        skipped: LeftOut::default(),
    };
    for (o, name) in names.iter().enumerate() {
        progress.item(name);
        let views = match held_out_views(&catalog, name, args.views, args.seed)? {
            HeldOutViews::Views(views) => views,
            HeldOutViews::LeftOut(reason) => {
                progress.note(&format!("left out: {reason}"));
                progress.advance(args.views);
                report.skipped.0.push((name.clone(), reason));
                continue;
            }
        };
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
            progress.advance(1);
        }
    }
    progress.end();
    report.objects = report.skipped.objects_tried(&names)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An object the camera never sees whole is left out with the views' own message; one
    /// it sees is rendered.
    #[test]
    fn held_out_views_leave_out_an_object_never_seen_whole() {
        let dir = tempfile::tempdir().unwrap();
        for (name, size) in [("board", [0.6, 0.4, 0.03]), ("small", [0.05, 0.05, 0.08])] {
            std::fs::create_dir_all(dir.path().join(name)).unwrap();
            let mesh = cloud::mesh::TriangleMesh::cuboid(size).unwrap();
            let path = dir.path().join(name).join(format!("{name}.stl"));
            cloud::io::stl::write_stl(&path, &mesh).unwrap();
        }
        let catalog = ObjectCatalog::load_dir(dir.path()).unwrap();
        match held_out_views(&catalog, "board", 1, 0).unwrap() {
            HeldOutViews::LeftOut(reason) => assert!(
                reason.starts_with("board: only 0 of 1 views")
                    && reason.contains("inside the image"),
                "{reason}"
            ),
            HeldOutViews::Views(v) => panic!("{} views of the board", v.len()),
        }
        match held_out_views(&catalog, "small", 1, 0).unwrap() {
            HeldOutViews::Views(v) => assert_eq!(v.len(), 1),
            HeldOutViews::LeftOut(reason) => panic!("{reason}"),
        }
        let unknown = held_out_views(&catalog, "teapot", 1, 0).err().unwrap();
        assert!(unknown.to_string().contains("teapot"), "{unknown}");
    }

    /// The objects tried are the others in order; with all left out, an error names each
    /// reason; the JSON and markdown list every one, and nothing when none.
    #[test]
    fn left_out_objects_are_named_and_the_rest_kept_in_order() {
        let names: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let mut left = LeftOut::default();
        assert_eq!(left.objects_tried(&names).unwrap(), names);
        assert!(left.markdown("Left out").is_empty());
        assert_eq!(left.to_json(), json!([]));
        left.0.push(("b".into(), "b: only 0 of 1 views".into()));
        assert_eq!(left.objects_tried(&names).unwrap(), ["a", "c"]);
        assert_eq!(
            left.to_json(),
            json!([{"object": "b", "reason": "b: only 0 of 1 views"}])
        );
        let md = left.markdown("Left out");
        assert!(
            md.starts_with("Left out (") && md.contains("- b: only 0 of 1 views\n"),
            "{md}"
        );
        left.0.push(("a".into(), "a: why".into()));
        left.0.push(("c".into(), "c: why".into()));
        let e = left.objects_tried(&names).unwrap_err().to_string();
        assert!(
            e.contains("no object gave its views") && e.contains("a: why") && e.contains("c: why"),
            "{e}"
        );
    }
}
