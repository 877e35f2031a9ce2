//! `cargo xtask complete`: completes one partial cloud (metres) with a trained checkpoint and
//! writes the completion (metres), through `completion::complete_cloud`. The partial comes
//! from a cloud file or from one `sensor_msgs/msg/PointCloud2` message of a ROS 2 MCAP bag;
//! the completion goes to a cloud file or to an MCAP file as PointCloud2.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use cloud::PointCloud;
use cloud::io::ros2::{PointCloud2, Ros2Header, write_point_cloud2_messages_mcap};
use cloud::nalgebra::Point3;
use cloud::segmentation::{PlaneRansac, TabletopSegmentation, crop_box, segment_tabletop_object};
use completion::{Completer, Silhouette};

use crate::input::{check_metric, ensure_finite, parse_point, read_metric_cloud};
use crate::output::{refuse_overwriting_input, worker_pool};

#[derive(Args)]
#[command(after_help = "Examples:\n  \
cargo xtask complete --input bag.mcap --topic /camera/points     # shipped model; writes bag.completed.mcap\n  \
cargo xtask complete --checkpoint runs/cpu/checkpoint.safetensors --input partial.ply --output full.ply\n  \
cargo xtask complete --checkpoint runs/cpu/checkpoint.safetensors --input bag.mcap --topic /camera/points --message 0 --output full.mcap\n  \
cargo xtask complete --checkpoint models/transsc-cpu.safetensors --input bag.mcap --topic /camera/depth/points --segment --crop-box=-0.5,-0.5,0.2,0.5,0.5,1.5 --output full.mcap\n\n\
The partial cloud is in metres (PLY, PCD, NPY, XYZ, ... or a ROS 2 MCAP bag, REP 103 metres).\n\
From a bag, message --message of --topic is read in its own frame (header.frame_id); points\n\
without a return (NaN) are dropped. The network completes one object: a whole camera view\n\
needs --crop-box (a box around the object, in the cloud's frame) and/or --segment (table-top\n\
segmentation: the dominant plane out, the largest cluster kept). The object's normalisation\n\
is estimated from it with the complete/partial scale ratio and offset measured on the\n\
training set (stored in the checkpoint), and the completion is mapped back to metres in the\n\
same frame.\n\n\
An .mcap output holds the input on TOPIC, the object cut out of it (with --crop-box or\n\
--segment) on TOPIC/object and the completion on TOPIC/completed, all of them\n\
sensor_msgs/msg/PointCloud2 with the input's header (stamp, frame), ready for Foxglove or\n\
`ros2 bag play`. Without an MCAP input, TOPIC is --topic or /transsc and the header is empty.")]
pub struct CompleteArgs {
    /// Trained checkpoint (`RUN/checkpoint.safetensors`; default: the shipped
    /// models/transsc-cpu.safetensors).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Partial cloud, metres: a cloud file, or a ROS 2 `.mcap` bag (with --topic).
    #[arg(long)]
    input: PathBuf,
    /// PointCloud2 topic to read from an `.mcap` input, e.g. `/camera/depth/points`.
    #[arg(long)]
    topic: Option<String>,
    /// Which message of --topic to complete (0-based, in file order).
    #[arg(long, default_value_t = 0)]
    message: usize,
    /// Output, metres: a cloud file (format from the extension) or an `.mcap` bag (default:
    /// INPUT_STEM.completed.mcap for a bag, INPUT_STEM.completed.ply otherwise, in the
    /// current directory).
    #[arg(long)]
    output: Option<PathBuf>,
    /// Seeds the input resampling and the decoder's seed points.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Keep only the points inside this box before anything else: XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX
    /// in metres, in the input's frame (a pcl_ros CropBox).
    #[arg(
        long,
        value_name = "BOX",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    crop_box: Option<Vec<f32>>,
    /// Cut the object out of a whole camera view: remove the dominant plane (the table, if it
    /// holds at least 10 % of the points) and all behind it, then keep the largest cluster of
    /// points closer than --cluster-tolerance. The cloud must be in the camera's frame
    /// (origin at the sensor).
    #[arg(long)]
    segment: bool,
    /// --segment: RANSAC's inlier distance to the table, metres; the band removed above the
    /// table is the larger of this and three times the table's measured depth noise.
    #[arg(
        long,
        default_value_t = TabletopSegmentation::default().plane.distance_threshold_m,
        requires = "segment"
    )]
    plane_threshold: f32,
    /// --segment: points closer than this are one object, metres.
    #[arg(
        long,
        default_value_t = TabletopSegmentation::default().cluster_tolerance_m,
        requires = "segment"
    )]
    cluster_tolerance: f32,
    /// Keep the seen points as measured and add the completion only where the camera could
    /// not see: snapped onto the seen points, then each completion point dropped when it lies
    /// in front of the seen surface on its ray from --viewpoint (space the camera saw through)
    /// or within 1 cm of it (a blurred copy of it). The completion is drawn as densely as the
    /// object's points.
    #[arg(long)]
    fuse: bool,
    /// --fuse: the camera's position `X,Y,Z` in the cloud's frame, metres (default the origin,
    /// a camera-frame cloud's sensor).
    #[arg(long, value_parser = parse_point, requires = "fuse")]
    viewpoint: Option<[f32; 3]>,
    /// --fuse: the object stood alone and wholly inside the image, so the camera saw past it
    /// on every other ray: also drop the completion points outside the seen silhouette
    /// (`completion::Silhouette::Whole`). Not for an object cut by the image edge or partly
    /// hidden by another.
    #[arg(long, requires = "fuse")]
    whole_silhouette: bool,
    /// Print one JSON object (input, output, point counts, frame, topics, bounds in metres,
    /// what --crop-box and --segment kept, what --fuse kept).
    #[arg(long)]
    json: bool,
}

fn is_mcap(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Reads the partial cloud and, from a bag, the message header, checked to be metres
/// ([`crate::input`]); also the count of non-finite points dropped from a cloud file.
fn read_input(args: &CompleteArgs) -> anyhow::Result<(PointCloud, Option<Ros2Header>, usize)> {
    if !is_mcap(&args.input) {
        if args.topic.is_some() || args.message != 0 {
            bail!(
                "--topic and --message select a message of an .mcap input; {} is a cloud file",
                args.input.display()
            );
        }
        let input = read_metric_cloud(&args.input, "--input")?;
        return Ok((input.cloud, None, input.non_finite_dropped));
    }
    let Some(topic) = &args.topic else {
        let topics = cloud::io::list_point_cloud2_topics(&args.input)
            .with_context(|| format!("reading {}", args.input.display()))?;
        let names: Vec<String> = topics
            .iter()
            .map(|t| format!("{} ({} messages)", t.topic, t.message_count))
            .collect();
        bail!(
            "{} is an MCAP bag: choose its PointCloud2 topic with --topic; it has {}",
            args.input.display(),
            if names.is_empty() {
                "none".to_owned()
            } else {
                names.join(", ")
            }
        );
    };
    let (cloud, header) = cloud::io::read_point_cloud2_mcap(&args.input, topic, args.message)
        .with_context(|| format!("reading {}", args.input.display()))?;
    if !cloud.is_empty() {
        check_metric(&cloud, &args.input)
            .with_context(|| format!("topic {topic} message {}", args.message))?;
    }
    Ok((cloud, Some(header), 0))
}

/// Applies --crop-box and --segment to the input: the object cloud to complete and a JSON
/// account of what each kept; `None` when neither was asked for (the input is the object).
fn cut_object(
    args: &CompleteArgs,
    scene: &PointCloud,
    source: &str,
) -> anyhow::Result<Option<(PointCloud, serde_json::Value)>> {
    if args.crop_box.is_none() && !args.segment {
        return Ok(None);
    }
    let mut cloud = std::borrow::Cow::Borrowed(scene);
    let mut account = serde_json::Map::new();
    if let Some(b) = &args.crop_box {
        if b.len() != 6 {
            bail!(
                "--crop-box takes six numbers XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX (metres), got {}: {b:?}",
                b.len()
            );
        }
        let (min, max) = (Point3::new(b[0], b[1], b[2]), Point3::new(b[3], b[4], b[5]));
        let (cropped, _) = crop_box(&cloud, &min, &max).context("--crop-box")?;
        eprintln!(
            "crop box [{}, {}, {}]..[{}, {}, {}] m kept {} of {} points",
            b[0],
            b[1],
            b[2],
            b[3],
            b[4],
            b[5],
            cropped.len(),
            cloud.len()
        );
        if cropped.is_empty() {
            bail!(
                "{source}: no point lies inside --crop-box {b:?} (the cloud spans {})",
                bounds(&cloud)
            );
        }
        account.insert("crop_box_points".into(), cropped.len().into());
        cloud = std::borrow::Cow::Owned(cropped);
    }
    if args.segment {
        let defaults = TabletopSegmentation::default();
        let settings = TabletopSegmentation {
            plane: PlaneRansac {
                distance_threshold_m: args.plane_threshold,
                ..defaults.plane
            },
            cluster_tolerance_m: args.cluster_tolerance,
            ..defaults
        };
        let found = segment_tabletop_object(&cloud, &settings)
            .with_context(|| format!("segmenting {source}"))?;
        let Some(found) = found else {
            bail!(
                "{source}: --segment found no cluster of at least {} points once the table \
                 was removed; crop closer to the object with --crop-box, or drop --segment if \
                 the cloud is the object already",
                settings.min_cluster_points
            );
        };
        let plane = found.plane.as_ref().map(|p| {
            serde_json::json!({
                "normal": [p.normal.x, p.normal.y, p.normal.z],
                "d_m": p.d,
                "inliers": p.inliers.len(),
            })
        });
        match &found.plane {
            Some(p) => eprintln!(
                "segment: table plane n = [{:.3}, {:.3}, {:.3}], d = {:.3} m ({} points) removed \
                 with a {:.1} mm band; {} clusters, the largest ({} points) is the object",
                p.normal.x,
                p.normal.y,
                p.normal.z,
                p.d,
                p.inliers.len(),
                found.table_band_m * 1e3,
                found.cluster_sizes.len(),
                found.indices.len()
            ),
            None => eprintln!(
                "segment: no plane holds {:.0} % of the points, none removed; {} clusters, the \
                 largest ({} points) is the object",
                settings.min_plane_fraction * 100.0,
                found.cluster_sizes.len(),
                found.indices.len()
            ),
        }
        account.insert("plane".into(), plane.into());
        account.insert("plane_threshold_m".into(), args.plane_threshold.into());
        account.insert("table_band_m".into(), found.table_band_m.into());
        account.insert("cluster_tolerance_m".into(), args.cluster_tolerance.into());
        account.insert("cluster_sizes".into(), found.cluster_sizes.clone().into());
        cloud = std::borrow::Cow::Owned(cloud.select(&found.indices));
    }
    Ok(Some((cloud.into_owned(), account.into())))
}

/// --output, or `INPUT_STEM.completed.mcap` (bag input) / `.ply` in the current directory.
fn output_path(args: &CompleteArgs) -> PathBuf {
    if let Some(p) = &args.output {
        return p.clone();
    }
    let stem = args
        .input
        .file_stem()
        .map_or_else(|| "input".into(), |s| s.to_string_lossy().into_owned());
    let ext = if is_mcap(&args.input) { "mcap" } else { "ply" };
    PathBuf::from(format!("{stem}.completed.{ext}"))
}

/// The message index read, for a bag input.
fn header_message(args: &CompleteArgs) -> Option<usize> {
    is_mcap(&args.input).then_some(args.message)
}

/// `{min: [x, y, z], max: [x, y, z]}` of a cloud, metres (`null` when it is empty).
fn bounds(cloud: &PointCloud) -> serde_json::Value {
    cloud.aabb().map_or(serde_json::Value::Null, |(min, max)| {
        serde_json::json!({"min": [min.x, min.y, min.z], "max": [max.x, max.y, max.z]})
    })
}

pub fn run(args: CompleteArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let output_path = output_path(&args);
    refuse_overwriting_input(&args.input, &output_path)?;
    let (partial, header, non_finite_dropped) = read_input(&args)?;
    let source = match (&args.topic, &header) {
        (Some(topic), Some(_)) => format!(
            "{} topic {topic} message {}",
            args.input.display(),
            args.message
        ),
        _ => args.input.display().to_string(),
    };
    if partial.is_empty() {
        bail!("{source}: the cloud has no finite points to complete");
    }
    // read_input has checked the points finite (`input::check_metric`).
    let pool = worker_pool(args.threads)?;
    let scene = partial;
    let cut = pool.install(|| cut_object(&args, &scene, &source))?;
    let partial = cut.as_ref().map_or(&scene, |(object, _)| object);
    let checkpoint = eval::shipped::checkpoint_or_shipped(args.checkpoint.as_deref())?;
    let completer = Completer::load(&checkpoint)
        .and_then(|c| c.with_threads(args.threads))
        .with_context(|| format!("loading checkpoint {}", checkpoint.display()))?;
    let (completed, fusion) = if args.fuse {
        let [x, y, z] = args.viewpoint.unwrap_or_default();
        let viewpoint = Point3::new(x, y, z);
        let silhouette = if args.whole_silhouette {
            Silhouette::Whole
        } else {
            Silhouette::Partial
        };
        let fused = completer
            .complete_fused_in(partial, &viewpoint, silhouette, args.seed)
            .with_context(|| format!("completing and fusing {source}"))?;
        let v = fused.visibility;
        eprintln!(
            "fused from viewpoint [{x}, {y}, {z}]: {} seen points, {} completion points kept \
             ({} behind the seen surface, {} outside its silhouette), {} dropped in seen free \
             space ({} of them outside the silhouette), {} on the seen surface; completion \
             snapped by {:.1} mm",
            partial.len(),
            v.occluded_kept + v.outside_kept,
            v.occluded_kept,
            v.outside_kept,
            v.free_space_dropped + v.outside_dropped,
            v.outside_dropped,
            v.on_surface_dropped,
            fused.snap.translation.norm() * 1e3
        );
        let summary = serde_json::json!({
            "viewpoint_m": [x, y, z],
            "seen_points": partial.len(),
            "occluded_kept": v.occluded_kept,
            "outside_kept": v.outside_kept,
            "outside_dropped": v.outside_dropped,
            "free_space_dropped": v.free_space_dropped,
            "on_surface_dropped": v.on_surface_dropped,
            "snap_translation_m": fused.snap.translation.as_slice(),
        });
        (fused.cloud, Some(summary))
    } else {
        let completed = completer
            .complete(partial, args.seed)
            .with_context(|| format!("completing {source}"))?;
        (completed, None)
    };
    ensure_finite(completed.points(), "the completion")?;
    let mut output_topic = None;
    let mut frame_id = header.as_ref().map(|h| h.frame_id.clone());
    if is_mcap(&output_path) {
        let topic = args.topic.as_deref().unwrap_or("/transsc");
        let header = header.unwrap_or_default();
        let input = PointCloud2::from_point_cloud(header.clone(), &scene)?;
        let object = match &cut {
            Some((object, _)) => Some(PointCloud2::from_point_cloud(header.clone(), object)?),
            None => None,
        };
        let output = PointCloud2::from_point_cloud(header, &completed)?;
        let base = topic.trim_end_matches('/');
        let completed_topic = format!("{base}/completed");
        let object_topic = format!("{base}/object");
        let mut messages = vec![(topic, &input)];
        if let Some(object) = &object {
            messages.push((object_topic.as_str(), object));
        }
        messages.push((completed_topic.as_str(), &output));
        write_point_cloud2_messages_mcap(&output_path, &messages)
            .with_context(|| format!("writing {}", output_path.display()))?;
        eprintln!(
            "{} points ({source}) → {} points ({} topic {completed_topic}), metres, frame `{}`",
            partial.len(),
            completed.len(),
            output_path.display(),
            output.header.frame_id
        );
        frame_id = Some(output.header.frame_id);
        output_topic = Some(completed_topic);
    } else {
        cloud::io::write_point_cloud(&output_path, &completed)
            .with_context(|| format!("writing {}", output_path.display()))?;
        eprintln!(
            "{} points ({source}) → {} points ({}), metres",
            partial.len(),
            completed.len(),
            output_path.display()
        );
    }
    if args.json {
        let summary = serde_json::json!({
            "input": args.input,
            "topic": args.topic,
            "message": header_message(&args),
            "frame_id": frame_id,
            "input_points": scene.len(),
            "non_finite_dropped": non_finite_dropped,
            "object_points": partial.len(),
            "cut": cut.as_ref().map(|(_, account)| account),
            "checkpoint": checkpoint,
            "output": output_path,
            "output_topic": output_topic,
            "output_points": completed.len(),
            "input_bounds_m": bounds(&scene),
            "object_bounds_m": bounds(partial),
            "output_bounds_m": bounds(&completed),
            "fusion": fusion,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    Ok(())
}
