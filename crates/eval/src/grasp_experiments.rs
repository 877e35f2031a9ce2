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

use crate::error::{Context, EvalError, Result};
use crate::grasp_eval::{
    GraspItView, Method, Protocol, RestView, SuccessView, builtin_gripper, graspit_view,
    success_view, unfit_per_gripper,
};
use crate::grasp_report::EvalReport;
use crate::progress::Progress;

/// The held-out views of one object, or why it is left out.
pub enum HeldOutViews {
    /// The views asked for (`dataset::views::render_object_views`, default settings).
    Views(Vec<ObjectView>),
    /// Too few of its views kept enough points inside the image
    /// (`dataset::DatasetError::TooFewViews`, its message): a property of the object (a toy
    /// airplane wider than the image), so a run over many objects leaves it out and goes on.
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
        skipped: Vec::new(),
    };
    for (o, name) in names.iter().enumerate() {
        progress.item(name);
        let views = match held_out_views(&catalog, name, args.views, args.seed)? {
            HeldOutViews::Views(views) => views,
            HeldOutViews::LeftOut(reason) => {
                progress.note(&format!("left out: {reason}"));
                progress.advance(args.views);
                report.skipped.push((name.clone(), reason));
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
    if report.skipped.len() == names.len() {
        let reasons: Vec<&str> = report.skipped.iter().map(|(_, r)| r.as_str()).collect();
        return Err(EvalError::Invalid(format!(
            "no object gave its views: {}",
            reasons.join("; ")
        )));
    }
    report
        .objects
        .retain(|o| !report.skipped.iter().any(|(s, _)| s == o));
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
}
