//! `cargo xtask demo`: the main job on the project's own procedural objects.
//!
//! Today the pipeline is: a procedural object, a simulated single-view partial
//! scan of it, and the metrics between the partial cloud and the complete shape,
//! beside the "Oracle" floor (a second, independent sampling of the true surface),
//! exactly the comparison a completion network has to win. Later stages
//! (completion, grasps, simulation) join as their crates land.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use cloud::PointCloud;
use cloud::procedural::ProceduralObject;
use indicatif::{ProgressBar, ProgressStyle};
use metrics::emd::AuctionEmd;
use serde::Serialize;

use crate::output::{MarkdownTable, write_text_atomically};

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask demo --objects mug,banana --seed 7\n\n\
Writes DIR/<object>_{partial,complete}.ply, DIR/metrics.json and DIR/report.md\n\
(default DIR: datasets/demo). Distances are metres; chamfer_l2 is m²."
)]
pub struct DemoArgs {
    /// Comma-separated procedural objects (default: all of them).
    #[arg(long, value_delimiter = ',')]
    objects: Vec<ProceduralObject>,
    /// Seed for shapes, views, noise and sampling; same seed ⇒ same outputs.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Points per cloud, as the paper (2048).
    #[arg(long, default_value_t = 2048)]
    points: usize,
    /// Axial depth noise of the simulated sensor, metres (1σ).
    #[arg(long, default_value_t = 0.002)]
    depth_noise: f32,
    /// Output folder.
    #[arg(long, default_value = "datasets/demo")]
    out: PathBuf,
    /// Print the results as one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// One object's measurements; all distances in metres (chamfer_l2 in m²).
#[derive(Serialize, Clone)]
struct ObjectResult {
    object: String,
    partial_points_raw: usize,
    outliers_removed: usize,
    /// Partial view vs the complete shape: what completion must improve.
    partial: Scores,
    /// Independent resampling of the true surface vs the complete shape: the floor.
    oracle: Scores,
}

#[derive(Serialize, Clone)]
struct Scores {
    chamfer_l2: f64,
    chamfer_l1: f64,
    emd: f64,
    emd_exact_gap_bound: f64,
    #[serde(rename = "fscore_0.01")]
    fscore_001: f64,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let objects = if args.objects.is_empty() {
        ProceduralObject::ALL.to_vec()
    } else {
        args.objects.clone()
    };
    anyhow::ensure!(args.points > 0, "--points must be positive");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output folder {}", args.out.display()))?;

    let bar = ProgressBar::new(objects.len() as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
            .expect("static progress template is valid"),
    );
    bar.set_prefix("demo");
    let mut results = Vec::new();
    for (k, object) in objects.iter().enumerate() {
        bar.set_message(object.name());
        let seed = args.seed.wrapping_mul(1_000_003).wrapping_add(k as u64);
        results.push(
            run_object(*object, seed, &args)
                .with_context(|| format!("demo on procedural {}", object.name()))?,
        );
        bar.inc(1);
    }
    bar.finish_and_clear();

    let json = serde_json::to_string_pretty(&serde_json::json!({
        "seed": args.seed,
        "points": args.points,
        "units": {"chamfer_l2": "m^2", "chamfer_l1": "m", "emd": "m", "fscore_0.01": "1"},
        "objects": results,
    }))?;
    write_text_atomically(&args.out.join("metrics.json"), &json)?;
    let table = render_table(&results);
    let report = format!(
        "# transsc-rs demo\n\nSeed {}, {} points per cloud, depth noise σ = {} m.\n\
         Partial: a simulated single-view scan; Oracle: an independent resampling of the\n\
         true surface (the floor any completion can reach). Lower is better except F-score.\n\n{}",
        args.seed, args.points, args.depth_noise, table
    );
    write_text_atomically(&args.out.join("report.md"), &report)?;

    if args.json {
        println!("{json}");
    } else {
        print!("{table}");
        eprintln!(
            "wrote {} (clouds as <object>_partial.ply / <object>_complete.ply, metrics.json, report.md)",
            args.out.display()
        );
    }
    Ok(())
}

fn run_object(
    object: ProceduralObject,
    seed: u64,
    args: &DemoArgs,
) -> anyhow::Result<ObjectResult> {
    let mesh = object.generate(seed);
    // Ground truth as the paper: FPS of a dense uniform surface sampling.
    let dense = cloud::sampling::sample_points_uniformly(&mesh, 16 * args.points, seed)?;
    let complete = fps_subset(&dense, args.points)?;
    let oracle_dense =
        cloud::sampling::sample_points_uniformly(&mesh, 16 * args.points, seed ^ 0x5eed)?;
    let oracle = fps_subset(&oracle_dense, args.points)?;

    let aabb = mesh.aabb().context("procedural mesh has no vertices")?;
    let mut view = cloud::partial_view::random_view_around(aabb, (0.5, 0.9), seed)?;
    view.depth_noise_std_m = args.depth_noise;
    let raw = cloud::partial_view::simulate_partial_view(&mesh, &view)?;
    // The same radius outlier removal the dataset builder applies to every scan
    // (the paper: "a certain radius is used to remove partial outliers").
    let pair = dataset::pairs::PairConfig::default();
    let (filtered, _) =
        cloud::filters::remove_radius_outlier(&raw, pair.outlier_nb_points, pair.outlier_radius_m)?;
    anyhow::ensure!(
        !filtered.is_empty(),
        "the simulated view saw no point of the object"
    );
    let partial = cloud::fps::resample_to_count(&filtered, args.points, seed)?;

    save(
        &args.out.join(format!("{}_partial.ply", object.name())),
        &partial,
    )?;
    save(
        &args.out.join(format!("{}_complete.ply", object.name())),
        &complete,
    )?;
    Ok(ObjectResult {
        object: object.name().to_string(),
        partial_points_raw: raw.len(),
        outliers_removed: raw.len() - filtered.len(),
        partial: scores(&partial, &complete)?,
        oracle: scores(&oracle, &complete)?,
    })
}

fn fps_subset(c: &PointCloud, n: usize) -> anyhow::Result<PointCloud> {
    let idx = cloud::fps::farthest_point_down_sample(c.points(), n)?;
    Ok(c.select(&idx))
}

fn save(path: &Path, c: &PointCloud) -> anyhow::Result<()> {
    cloud::io::write_point_cloud(path, c).with_context(|| format!("writing {}", path.display()))
}

fn scores(pred: &PointCloud, gt: &PointCloud) -> anyhow::Result<Scores> {
    let cd = metrics::chamfer::chamfer_distance(pred.points(), gt.points())?;
    let emd = AuctionEmd::default().solve(pred.points(), gt.points())?;
    let f = metrics::fscore::fscore(pred.points(), gt.points(), 0.01)?;
    Ok(Scores {
        chamfer_l2: cd.l2(),
        chamfer_l1: cd.l1(),
        emd: emd.cost,
        emd_exact_gap_bound: emd.gap_bound,
        fscore_001: f.fscore,
    })
}

fn render_table(results: &[ObjectResult]) -> String {
    let mut t = MarkdownTable::new([
        "object",
        "scan pts",
        "EMD partial (mm)",
        "EMD oracle (mm)",
        "CD-L2 partial (mm²)",
        "CD-L2 oracle (mm²)",
        "CD-L1 partial (mm)",
        "F@1cm partial",
        "F@1cm oracle",
    ]);
    for r in results {
        t.push([
            r.object.clone(),
            r.partial_points_raw.to_string(),
            format!("{:.2}", r.partial.emd * 1e3),
            format!("{:.2}", r.oracle.emd * 1e3),
            format!("{:.2}", r.partial.chamfer_l2 * 1e6),
            format!("{:.3}", r.oracle.chamfer_l2 * 1e6),
            format!("{:.2}", r.partial.chamfer_l1 * 1e3),
            format!("{:.3}", r.partial.fscore_001),
            format!("{:.3}", r.oracle.fscore_001),
        ]);
    }
    t.render()
}
