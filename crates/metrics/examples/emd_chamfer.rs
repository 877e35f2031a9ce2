//! EMD, Chamfer distances and F-score between two cloud files:
//!
//! ```text
//! cargo run --release -p transsc-metrics --example emd_chamfer -- a.ply b.ply [FSCORE_THRESHOLD_M]
//! ```
//!
//! Any format `cloud::io` reads (PLY, PCD, NPY, XYZ, ...), in one unit (metres for the
//! F-score threshold, default 0.01). EMD needs two clouds of the same size.

use std::path::PathBuf;

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b) = match args.as_slice() {
        [a, b, ..] => (PathBuf::from(a), PathBuf::from(b)),
        _ => return Err("usage: emd_chamfer A B [FSCORE_THRESHOLD_M]".into()),
    };
    let threshold: f32 = match args.get(2) {
        Some(t) => t
            .parse()
            .map_err(|e| format!("FSCORE_THRESHOLD_M {t:?}: expected metres: {e}"))?,
        None => 0.01,
    };
    let ca = cloud::io::read_point_cloud(&a)?;
    let cb = cloud::io::read_point_cloud(&b)?;
    let (pa, pb) = (ca.points(), cb.points());
    println!(
        "{}: {} points; {}: {} points",
        a.display(),
        pa.len(),
        b.display(),
        pb.len()
    );
    let cd = metrics::chamfer_distance(pa, pb)?;
    println!(
        "CD-L2      {:.6e} (mean squared NN distance per side, summed)",
        cd.l2()
    );
    println!(
        "CD-L1      {:.6e} (mean NN distance per side, averaged)",
        cd.l1()
    );
    let f = metrics::fscore(pa, pb, threshold)?;
    println!("F-score    {:.4} at {threshold}", f.fscore);
    if pa.len() == pb.len() {
        let emd = metrics::AuctionEmd::default_for(pa, pb)?.solve(pa, pb)?;
        println!(
            "EMD        {:.6e} (within {:.1e} of the optimum)",
            emd.cost, emd.gap_bound
        );
    } else {
        println!("EMD        - (it needs two clouds of one size; resample them first)");
    }
    Ok(())
}
