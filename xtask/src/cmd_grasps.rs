//! `cargo xtask grasps`: proposes grasps on a cloud with GPG, scores them, and prints or
//! writes the top K (metres, the cloud's frame) with the count each filter removed: as JSON,
//! or with an `.mcap` `--output` as ROS 2 messages (`grasp_proposal::ros2`). The hand is a
//! box model: a `--hand` file, or with `--gripper` a shipped gripper's own (the one the
//! experiments plan with), whose fingers the analytic score then reads one by one.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use cloud::io::ros2::{Ros2Header, Ros2Time};
use grasp_proposal::json::{GraspRecord, GraspsFile, write_grasps_json};
use grasp_proposal::ros2::{
    CLOUD_TOPIC, GRASPS_TOPIC, GraspArray, grasp_topics, write_grasps_mcap,
};
use grasp_proposal::{GpgConfig, Grasp, HandGeometry, NormalOrientation, SupportPlane};
use grasp_quality::pointnetgpd::PointNetGpd;
use grasp_quality::{GraspPlanner, ObjectForQuality};
use grasp_sim::{BuiltinGripper, GripperModel, GripperPlanning};

use crate::input::{parse_plane, parse_point, read_metric_cloud};
use crate::output::{MarkdownTable, check_threads, is_mcap, refuse_overwriting_input};

/// `--scorer`: which `grasp_quality::Scorer` ranks the candidates.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scorer {
    /// A continuous score from force closure over PointNetGPD's friction steps, Ferrari–Canny
    /// ε, the object centre's distance from the grasp axis, the contacts' depth between the
    /// fingers and the contact count (`grasp_quality::ranking`), from contacts found on the
    /// cloud (or on `--mesh` when given; with `--gripper` each finger's contact where it is).
    Analytic,
    /// A PointNetGPD classifier trained by `cargo xtask train-grasp` (`--checkpoint`).
    Pointnetgpd,
    /// No scoring: GPG's order.
    None,
}

#[derive(Args)]
#[command(after_help = "Examples:\n  \
cargo xtask grasps --input completed.ply --top 10 --json\n  \
cargo xtask grasps --input object.ply --table 0,0,1,0 --top 10   # standing on z = 0\n  \
cargo xtask grasps --input object.ply --table 0,0,1,0 --fill-below 0.004 --gripper three-finger --output g.json\n  \
cargo xtask grasps --input partial.pcd --viewpoint 0,0,0 --scorer pointnetgpd --checkpoint runs/gpd/pointnetgpd.safetensors --png grasps.png\n\n\
Grasp position is the palm centre between the finger bases, rotation the hand frame\n\
(x approach, y closing) as a [w, x, y, z] quaternion, width the finger opening; metres.\n\n\
An .mcap --output is a ROS 2 bag: the cloud as sensor_msgs/msg/PointCloud2 on /transsc/cloud,\n\
the grasps as geometry_msgs/msg/PoseArray on /transsc/grasps/poses and as\n\
transsc_msgs/msg/GraspArray (poses, widths, scores, finger length; its definition is in the\n\
file) on /transsc/grasps/grasp_array, all with header.frame_id --frame-id. The poses follow\n\
the JSON's convention; quaternions are x, y, z, w there, as in every ROS message.\n\
See README \"Handing grasps to MoveIt\".")]
pub struct GraspsArgs {
    /// Object cloud, metres (PLY, PCD, NPY, XYZ, ...).
    #[arg(long)]
    input: PathBuf,
    /// Number of best grasps to keep.
    #[arg(long, default_value_t = 10)]
    top: usize,
    /// How to rank the candidates.
    #[arg(long, value_enum, default_value_t = Scorer::Analytic)]
    scorer: Scorer,
    /// PointNetGPD checkpoint for `--scorer pointnetgpd`.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Mesh (metres, same frame) to find the analytic contacts on instead of the cloud.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Hand geometry file (PointNetGPD `params.json`); default Robotiq 2F-85.
    #[arg(long, conflicts_with = "gripper")]
    hand: Option<PathBuf>,
    /// Plan for a shipped gripper as the experiments do (`parallel`, `three-finger`,
    /// `barrett`; `sim-grasp --gripper` runs the grasps with it): its open fingers' box
    /// model, the height its points must span so that every finger meets them, and the
    /// analytic score reading each finger's contact where that finger is (the 3-finger
    /// pair at z = ±3 cm, the lone finger between). Not with `--hand` or `--mesh`.
    #[arg(long, value_parser = ["parallel", "three-finger", "barrett"], conflicts_with = "mesh")]
    gripper: Option<String>,
    /// Camera position `X,Y,Z` (metres) for single-view clouds: normals are turned towards it.
    /// Without it normals point away from the cloud's centroid (complete clouds).
    #[arg(long, value_parser = parse_point)]
    viewpoint: Option<[f32; 3]>,
    /// The table the object stands on, `A,B,C,D`: the plane A·x + B·y + C·z + D = 0 in the
    /// cloud's frame, its normal (A, B, C) pointing to the free side. GPG places and deepens
    /// the hand around it and approaches only from that side; candidates it removes count as
    /// `table`.
    #[arg(long, value_parser = parse_plane, allow_hyphen_values = true)]
    table: Option<[f32; 4]>,
    /// With `--table`: largest angle (radians) between the direction the hand comes from and
    /// the table normal; the default π/2 allows the whole free half-space.
    #[arg(long, requires = "table")]
    approach_cone: Option<f32>,
    /// With `--table`: plan and score on the cloud filled down to the table, a column of
    /// points under each point this many metres apart (0.004 in the experiments): the space
    /// under the object, which no camera above the table sees, is an obstacle. The outputs
    /// show the cloud as given.
    #[arg(long, requires = "table")]
    fill_below: Option<f32>,
    /// GPG seed points.
    #[arg(long, default_value_t = 100)]
    samples: usize,
    /// Seeds GPG's sampling and the scorer's resampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the grasps file here: `.mcap` gives a ROS 2 bag of the cloud and the grasps (see
    /// below), any other extension the same JSON as `--json`.
    #[arg(long)]
    output: Option<PathBuf>,
    /// The tf frame the input cloud's coordinates are in (a cloud file names none), written
    /// as header.frame_id of every message of an `.mcap` `--output` [default: cloud].
    #[arg(long)]
    frame_id: Option<String>,
    /// Draw the cloud and the top grasps into this PNG.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Print one JSON object `{grasps: [...], rejected: {FILTER: count}}` instead of a table.
    #[arg(long)]
    json: bool,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// The largest cloud `grasps` plans on, and the size above which it warns.
const MAX_INPUT_POINTS: usize = 2_000_000;
const WARN_INPUT_POINTS: usize = 200_000;
/// The most GPG seed points `--samples` asks for.
const MAX_SAMPLES: usize = 100_000;

pub fn run(args: GraspsArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.top == 0 {
        bail!("--top must be at least 1");
    }
    if args.scorer == Scorer::Pointnetgpd && args.checkpoint.is_none() {
        bail!("--scorer pointnetgpd needs --checkpoint (train one with `cargo xtask train-grasp`)");
    }
    let gripper = match &args.gripper {
        Some(name) => Some(gripper_planning(name)?),
        None => None,
    };
    let hand = match (&gripper, &args.hand) {
        (Some(g), _) => g.hand,
        (None, Some(p)) => HandGeometry::from_json_file(p)?,
        (None, None) => HandGeometry::default(),
    };
    for out in args.output.iter().chain(&args.png) {
        refuse_overwriting_input(&args.input, out)?;
    }
    let mcap_output = args.output.as_deref().filter(|p| is_mcap(p));
    if args.frame_id.is_some() && mcap_output.is_none() {
        bail!("--frame-id names the frame of an .mcap --output; there is none");
    }
    if args.samples == 0 || args.samples > MAX_SAMPLES {
        bail!(
            "--samples {}: expected 1 to {MAX_SAMPLES} GPG seed points",
            args.samples
        );
    }
    let input = read_metric_cloud(&args.input, "--input")?;
    let cloud = input.cloud;
    if cloud.len() > MAX_INPUT_POINTS {
        bail!(
            "{}: {} points; `grasps` takes at most {MAX_INPUT_POINTS}: voxel-downsample the \
             cloud first",
            args.input.display(),
            cloud.len()
        );
    }
    if cloud.len() > WARN_INPUT_POINTS {
        eprintln!(
            "{}: {} points; GPG's kd-tree and collision tests cover every point, so a cloud \
             this large is slow to plan on (voxel-downsampling it first is faster)",
            args.input.display(),
            cloud.len()
        );
    }
    let support = match args.table {
        Some(plane) => {
            let mut t = SupportPlane::from_coefficients(plane).context("--table")?;
            if let Some(cone) = args.approach_cone {
                t.approach_cone_rad = cone;
            }
            t.validate().context("--table / --approach-cone")?;
            Some(t)
        }
        None => None,
    };
    let config = GpgConfig {
        support,
        num_samples: args.samples,
        normal_orientation: match args.viewpoint {
            Some(v) => NormalOrientation::TowardsViewpoint(v),
            None => NormalOrientation::AwayFromCentroid,
        },
        min_closing_height: gripper.as_ref().map_or(0.0, |g| g.min_closing_height),
        ..GpgConfig::default()
    };
    check_threads(args.threads)?;
    let mut planner = GraspPlanner::new(hand)
        .with_gpg(config)
        .with_scorer(scorer(&args, gripper)?);
    if let Some(step) = args.fill_below {
        planner = planner.with_fill_below(step);
    }
    let mut planner = planner
        .with_threads(args.threads)
        .context("starting the worker threads")?;
    let planned = planner.plan(&cloud, args.seed)?;
    let proposals = &planned.proposals;
    let top: Vec<Grasp> = proposals.grasps.iter().take(args.top).copied().collect();
    let file = GraspsFile {
        grasps: top
            .iter()
            .zip(&planned.scores)
            .map(|(g, &score)| GraspRecord::from_grasp(g, score))
            .collect(),
        rejected: proposals.rejected.clone(),
        input_non_finite_dropped: input.non_finite_dropped,
    };
    if let Some(out) = mcap_output {
        let header = Ros2Header {
            stamp: Ros2Time::default(),
            frame_id: args.frame_id.clone().unwrap_or_else(|| "cloud".into()),
        };
        let scores: Vec<Option<f32>> = planned.scores.iter().take(top.len()).copied().collect();
        let array = GraspArray::from_grasps(header, &top, &scores, planner.hand())?;
        write_grasps_mcap(out, &cloud, &array)
            .with_context(|| format!("writing {}", out.display()))?;
        let (poses, grasps) = grasp_topics(GRASPS_TOPIC);
        eprintln!(
            "{}: {} grasps on {poses} (PoseArray) and {grasps} (GraspArray), the cloud on \
             {CLOUD_TOPIC}, frame `{}`",
            out.display(),
            top.len(),
            array.header.frame_id
        );
    } else if let Some(out) = &args.output {
        write_grasps_json(out, &file)?;
    }
    if let Some(png) = &args.png {
        eval::plot_grasps::render_grasps(png, cloud.points(), &top, planner.hand(), 400)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&file)?);
    } else {
        print_table(&file, proposals.candidates, proposals.grasps.len());
    }
    if proposals.grasps.is_empty() {
        eprintln!(
            "no grasp survived GPG's filters on {} ({} points); see the rejected counts",
            args.input.display(),
            cloud.len()
        );
    }
    Ok(())
}

/// The shipped gripper `--gripper` names, as a planner sees it.
fn gripper_planning(name: &str) -> anyhow::Result<GripperPlanning> {
    let kind = BuiltinGripper::from_name(name)
        .with_context(|| format!("--gripper: unknown gripper `{name}`"))?;
    GripperModel::builtin(kind)
        .and_then(|model| model.planning())
        .with_context(|| format!("--gripper {name}: the shipped gripper's planning model"))
}

/// The library's scorer for `--scorer` (with `--mesh` / `--checkpoint` loaded, and with
/// `--gripper` the analytic score per finger).
fn scorer(
    args: &GraspsArgs,
    gripper: Option<GripperPlanning>,
) -> anyhow::Result<grasp_quality::Scorer> {
    Ok(match args.scorer {
        Scorer::None => grasp_quality::Scorer::None,
        Scorer::Pointnetgpd => {
            let path = args
                .checkpoint
                .as_deref()
                .context("--scorer pointnetgpd needs --checkpoint")?;
            let net = PointNetGpd::load(path)
                .with_context(|| format!("loading PointNetGPD checkpoint {}", path.display()))?;
            grasp_quality::Scorer::PointNetGpd(Box::new(net))
        }
        Scorer::Analytic => match (&args.mesh, gripper) {
            // clap refuses --gripper with --mesh: the mesh score reads one contact a side.
            (_, Some(g)) => grasp_quality::Scorer::AnalyticPerFinger(g.fingers),
            (Some(path), None) => {
                let mesh = cloud::io::read_triangle_mesh(path)
                    .with_context(|| format!("reading mesh {}", path.display()))?;
                let object = ObjectForQuality::new(&mesh)
                    .with_context(|| format!("preparing mesh {}", path.display()))?;
                grasp_quality::Scorer::AnalyticOnMesh(Box::new(object))
            }
            (None, None) => grasp_quality::Scorer::Analytic,
        },
    })
}

fn print_table(file: &GraspsFile, candidates: usize, kept: usize) {
    let mut t = MarkdownTable::new([
        "rank",
        "position (m)",
        "rotation (w,x,y,z)",
        "width (m)",
        "score",
    ]);
    for (k, g) in file.grasps.iter().enumerate() {
        let [x, y, z] = g.position;
        let [qw, qx, qy, qz] = g.rotation;
        t.push([
            (k + 1).to_string(),
            format!("{x:.4}, {y:.4}, {z:.4}"),
            format!("{qw:.3}, {qx:.3}, {qy:.3}, {qz:.3}"),
            format!("{:.4}", g.width),
            g.score.map_or("-".into(), |s| format!("{s:.4}")),
        ]);
    }
    println!("{}", t.render());
    let mut r = MarkdownTable::new(["filter", "candidates removed"]);
    for (name, n) in &file.rejected {
        r.push([name.clone(), n.to_string()]);
    }
    println!("{candidates} candidates, {kept} kept\n\n{}", r.render());
}
