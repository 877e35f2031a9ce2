//! `cargo xtask complete`: completes one partial cloud (metres) with a trained checkpoint and
//! writes the completion (metres), through `completion::complete_cloud`. The partial comes
//! from a cloud file or from one `sensor_msgs/msg/PointCloud2` message of a ROS 2 MCAP bag;
//! the completion goes to a cloud file or to an MCAP file as PointCloud2.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use cloud::PointCloud;
use cloud::io::ros2::{PointCloud2, Ros2Header, write_point_cloud2_messages_mcap};
use completion::{CompletionNet, InferenceSettings, complete_cloud};
use nn::Par;

#[derive(Args)]
#[command(after_help = "Examples:\n  \
cargo xtask complete --checkpoint runs/cpu/checkpoint.safetensors --input partial.ply --output full.ply\n  \
cargo xtask complete --checkpoint runs/cpu/checkpoint.safetensors --input bag.mcap --topic /camera/points --message 0 --output full.mcap\n\n\
The partial cloud is in metres (PLY, PCD, NPY, XYZ, ... or a ROS 2 MCAP bag, REP 103 metres).\n\
From a bag, message --message of --topic is read in its own frame (header.frame_id); points\n\
without a return (NaN) are dropped. The cloud should hold the object only: crop or segment it\n\
first (e.g. a pcl_ros CropBox topic). Its normalisation is estimated from the partial with the\n\
complete/partial scale ratio and offset measured on the training set (stored in the\n\
checkpoint), and the completion is mapped back to metres in the same frame.\n\n\
An .mcap output holds the input on TOPIC and the completion on TOPIC/completed, both\n\
sensor_msgs/msg/PointCloud2 with the input's header (stamp, frame), ready for Foxglove or\n\
`ros2 bag play`. Without an MCAP input, TOPIC is --topic or /transsc and the header is empty.")]
pub struct CompleteArgs {
    /// Trained checkpoint (`RUN/checkpoint.safetensors`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Partial cloud, metres: a cloud file, or a ROS 2 `.mcap` bag (with --topic).
    #[arg(long)]
    input: PathBuf,
    /// PointCloud2 topic to read from an `.mcap` input, e.g. `/camera/depth/points`.
    #[arg(long)]
    topic: Option<String>,
    /// Which message of --topic to complete (0-based, in file order).
    #[arg(long, default_value_t = 0)]
    message: usize,
    /// Output, metres: a cloud file (format from the extension) or an `.mcap` bag.
    #[arg(long)]
    output: PathBuf,
    /// Seeds the input resampling and the decoder's seed points.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

fn is_mcap(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Reads the partial cloud and, from a bag, the message header.
fn read_input(args: &CompleteArgs) -> anyhow::Result<(PointCloud, Option<Ros2Header>)> {
    if !is_mcap(&args.input) {
        if args.topic.is_some() || args.message != 0 {
            bail!(
                "--topic and --message select a message of an .mcap input; {} is a cloud file",
                args.input.display()
            );
        }
        let cloud = cloud::io::read_point_cloud(&args.input)
            .with_context(|| format!("reading {}", args.input.display()))?;
        return Ok((cloud, None));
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
    Ok((cloud, Some(header)))
}

pub fn run(args: CompleteArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let (partial, header) = read_input(&args)?;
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
    if let Some(i) = partial
        .points()
        .iter()
        .position(|p| p.coords.iter().any(|c| !c.is_finite()))
    {
        bail!(
            "{source}: point {i} has a non-finite coordinate ({:?}); completion needs finite points",
            partial.points()[i]
        );
    }
    let (net, meta) = CompletionNet::load(&args.checkpoint, Par::rayon(args.threads))
        .with_context(|| format!("loading checkpoint {}", args.checkpoint.display()))?;
    let settings = InferenceSettings::from_metadata(&meta, &args.checkpoint)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the worker threads")?;
    let completed = pool
        .install(|| complete_cloud(&net, &settings, &partial, args.seed))
        .with_context(|| format!("completing {source}"))?;
    if is_mcap(&args.output) {
        let topic = args.topic.as_deref().unwrap_or("/transsc");
        let header = header.unwrap_or_default();
        let input = PointCloud2::from_point_cloud(header.clone(), &partial)?;
        let output = PointCloud2::from_point_cloud(header, &completed)?;
        let completed_topic = format!("{}/completed", topic.trim_end_matches('/'));
        write_point_cloud2_messages_mcap(
            &args.output,
            &[(topic, &input), (completed_topic.as_str(), &output)],
        )
        .with_context(|| format!("writing {}", args.output.display()))?;
        eprintln!(
            "{} points ({source}) → {} points ({} topic {completed_topic}), metres, frame `{}`",
            partial.len(),
            completed.len(),
            args.output.display(),
            output.header.frame_id
        );
    } else {
        cloud::io::write_point_cloud(&args.output, &completed)
            .with_context(|| format!("writing {}", args.output.display()))?;
        eprintln!(
            "{} points ({source}) → {} points ({}), metres",
            partial.len(),
            completed.len(),
            args.output.display()
        );
    }
    Ok(())
}
