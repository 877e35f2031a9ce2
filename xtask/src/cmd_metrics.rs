//! `cargo xtask metrics A B`: every metric between two cloud files.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use cloud::PointCloud;
use metrics::emd::AuctionEmd;
use serde::Serialize;

use crate::output::MarkdownTable;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask metrics completed.ply ground_truth.pcd --json\n\n\
Units: chamfer_l2 is m² (mean squared nearest distance per side, summed: MSN/TransSC);\n\
chamfer_l1 is m (mean unsquared nearest distance per side, averaged: PCN's CD-L1);\n\
emd is m (mean unsquared distance of the optimal bijection, MSN's evaluation convention);\n\
emd_exact_gap_bound is m (proven bound on emd minus the exact optimum);\n\
fscore_0.01 is the F-score at a 0.01 m threshold. A is the prediction, B the reference."
)]
pub struct MetricsArgs {
    /// Predicted (or first) cloud: .ply .pcd .npy .xyz/.txt/.pts, or .obj/.stl vertices.
    a: PathBuf,
    /// Reference (ground-truth) cloud, same formats.
    b: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Auction accuracy ε in metres: the EMD printed exceeds the exact optimum by at
    /// most ε (the measured bound, usually far smaller, is emd_exact_gap_bound).
    /// Default 1e-4 m, raised for very large clouds to the finest ε that f32
    /// prices resolve (2^-18 of the largest point distance).
    #[arg(long)]
    epsilon: Option<f32>,
    /// Resample both clouds to this many points first (farthest point sampling when a
    /// cloud has more, seeded replication when fewer), as the paper does; needed for
    /// EMD when the files hold different counts.
    #[arg(long)]
    resample: Option<usize>,
    /// Seed for the replication step of --resample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// The JSON printed by `--json`; keys are an interface, keep them.
#[derive(Serialize)]
struct MetricsReport {
    n: usize,
    chamfer_l2: f64,
    chamfer_l1: f64,
    emd: f64,
    emd_exact_gap_bound: f64,
    #[serde(rename = "fscore_0.01")]
    fscore_001: f64,
    epsilon: f32,
    a: String,
    b: String,
    units: Units,
}

#[derive(Serialize)]
struct Units {
    chamfer_l2: &'static str,
    chamfer_l1: &'static str,
    emd: &'static str,
    emd_exact_gap_bound: &'static str,
    #[serde(rename = "fscore_0.01")]
    fscore_001: &'static str,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let mut a = read(&args.a)?;
    let mut b = read(&args.b)?;
    if let Some(n) = args.resample {
        a = cloud::fps::resample_to_count(&a, n, args.seed)
            .with_context(|| format!("resampling {}", args.a.display()))?;
        b = cloud::fps::resample_to_count(&b, n, args.seed)
            .with_context(|| format!("resampling {}", args.b.display()))?;
    }
    if a.len() != b.len() {
        bail!(
            "EMD needs clouds of equal size, but {} has {} points and {} has {}; \
             pass --resample N to bring both to N points",
            args.a.display(),
            a.len(),
            args.b.display(),
            b.len()
        );
    }
    let solver = match args.epsilon {
        Some(e) => AuctionEmd::new(e).context("--epsilon")?,
        None => AuctionEmd::default_for(a.points(), b.points()).context("EMD")?,
    };
    let report = compute(&a, &b, &solver, &args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let mut t = MarkdownTable::new(["metric", "value", "unit", "convention"]);
        t.push([
            "n".into(),
            report.n.to_string(),
            "points".into(),
            "per cloud".to_string(),
        ]);
        t.push([
            "chamfer_l2".into(),
            format!("{:.6e}", report.chamfer_l2),
            "m²".into(),
            "mean squared NN distance per side, summed (MSN/TransSC)".to_string(),
        ]);
        t.push([
            "chamfer_l1".into(),
            format!("{:.6e}", report.chamfer_l1),
            "m".into(),
            "mean NN distance per side, averaged (PCN CD-L1)".to_string(),
        ]);
        t.push([
            "emd".into(),
            format!("{:.6e}", report.emd),
            "m".into(),
            "mean distance of the optimal bijection (auction)".to_string(),
        ]);
        t.push([
            "emd_exact_gap_bound".into(),
            format!("{:.3e}", report.emd_exact_gap_bound),
            "m".into(),
            format!("emd − optimum ≤ this (ε = {:e})", report.epsilon),
        ]);
        t.push([
            "fscore_0.01".into(),
            format!("{:.4}", report.fscore_001),
            "".into(),
            "F-score at 0.01 m".to_string(),
        ]);
        print!("{}", t.render());
    }
    Ok(())
}

fn read(path: &std::path::Path) -> anyhow::Result<PointCloud> {
    let c = cloud::io::read_point_cloud(path)
        .with_context(|| format!("reading point cloud {}", path.display()))?;
    if c.is_empty() {
        bail!("{} holds no points", path.display());
    }
    Ok(c)
}

fn compute(
    a: &PointCloud,
    b: &PointCloud,
    solver: &AuctionEmd,
    args: &MetricsArgs,
) -> anyhow::Result<MetricsReport> {
    let (pa, pb) = (a.points(), b.points());
    let cd = metrics::chamfer::chamfer_distance(pa, pb).context("Chamfer distance")?;
    let emd = solver.solve(pa, pb).context("EMD")?;
    let f = metrics::fscore::fscore(pa, pb, 0.01).context("F-score")?;
    Ok(MetricsReport {
        n: a.len(),
        chamfer_l2: cd.l2(),
        chamfer_l1: cd.l1(),
        emd: emd.cost,
        emd_exact_gap_bound: emd.gap_bound,
        fscore_001: f.fscore,
        epsilon: solver.epsilon(),
        a: args.a.display().to_string(),
        b: args.b.display().to_string(),
        units: Units {
            chamfer_l2: "m^2",
            chamfer_l1: "m",
            emd: "m",
            emd_exact_gap_bound: "m",
            fscore_001: "1",
        },
    })
}
