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

/// The most points `--resample` makes.
const MAX_RESAMPLE: usize = 1_000_000;

/// Clouds above this size get a time estimate and a line per auction phase.
const EMD_REPORT_ABOVE: usize = 20_000;

/// Seconds the EMD of two `n`-point clouds takes, about: the auction's work grows as `n²`,
/// and two 100k-point clouds took 49 s on this project's 2-core machine.
fn emd_seconds_estimate(n: usize) -> f64 {
    49.0 * (n as f64 / 1e5).powi(2)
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
    /// Points of each file dropped for a NaN or infinite coordinate before measuring.
    non_finite_dropped: NonFiniteDropped,
    units: Units,
}

#[derive(Serialize, Default)]
struct NonFiniteDropped {
    a: usize,
    b: usize,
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
    let (mut a, dropped_a) = read(&args.a, "A")?;
    let (mut b, dropped_b) = read(&args.b, "B")?;
    if let Some(n) = args.resample {
        if n == 0 || n > MAX_RESAMPLE {
            bail!(
                "--resample {n}: expected 1 to {MAX_RESAMPLE} points (12 MB a cloud; the EMD of \
                 two clouds of a million points already takes over an hour)"
            );
        }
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
    let mut report = compute(&a, &b, &solver, &args)?;
    report.non_finite_dropped = NonFiniteDropped {
        a: dropped_a,
        b: dropped_b,
    };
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

fn read(path: &std::path::Path, what: &str) -> anyhow::Result<(PointCloud, usize)> {
    let input = crate::input::read_cloud_checked(path, what, crate::input::ExtentPolicy::Warn)?;
    Ok((input.cloud, input.non_finite_dropped))
}

fn compute(
    a: &PointCloud,
    b: &PointCloud,
    solver: &AuctionEmd,
    args: &MetricsArgs,
) -> anyhow::Result<MetricsReport> {
    let (pa, pb) = (a.points(), b.points());
    let cd = metrics::chamfer::chamfer_distance(pa, pb).context("Chamfer distance")?;
    let emd = if a.len() > EMD_REPORT_ABOVE {
        let estimate = emd_seconds_estimate(a.len());
        eprintln!(
            "EMD of two {}-point clouds: the auction's work grows about as n², expect \
             roughly {} (2048 points take 0.03 s); --resample N makes it faster",
            a.len(),
            human_seconds(estimate)
        );
        let start = std::time::Instant::now();
        solver
            .solve_with_progress(pa, pb, &mut |p| {
                eprintln!(
                    "EMD phase {} of about {} (ε {:.1e} m) done after {:.0} s",
                    p.phase,
                    p.planned_phases,
                    p.epsilon_m,
                    start.elapsed().as_secs_f64()
                )
            })
            .context("EMD")?
    } else {
        solver.solve(pa, pb).context("EMD")?
    };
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
        non_finite_dropped: NonFiniteDropped::default(),
        units: Units {
            chamfer_l2: "m^2",
            chamfer_l1: "m",
            emd: "m",
            emd_exact_gap_bound: "m",
            fscore_001: "1",
        },
    })
}

fn human_seconds(s: f64) -> String {
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}
