//! `cargo xtask pool-demos`: several `demo` runs (one per seed) pooled into one
//! with/without-completion result (`eval::demo_pool`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use eval::demo_pool::{DemoRun, pool_demo_runs};

#[derive(Args)]
#[command(after_help = "Example:\n  \
for s in 11 12 13; do cargo xtask demo --seed $s --out runs/demo-s$s; done\n  \
cargo xtask pool-demos runs/demo-s11 runs/demo-s12 runs/demo-s13\n\n\
Each RUN is a `demo --out` directory or its demo.json. Runs of another checkpoint, object\n\
set, --top or --quick, and two runs of one seed, are refused. The gain is the completed\n\
cloud's success rate minus the partial's over the views both were tried on, with a 95 %\n\
interval from resampling those views of all runs together (a view's trials share its pose).")]
pub struct PoolDemosArgs {
    /// The runs: `demo --out` directories or their demo.json files.
    #[arg(required = true, value_name = "RUN")]
    runs: Vec<PathBuf>,
    /// Bootstrap resamples of the views.
    #[arg(long, default_value_t = 4000)]
    resamples: usize,
    /// Seeds the resampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also draw the success rates into this PNG: per gripper, all objects then each
    /// object; partial grey, completed blue, truth green, 95 % whiskers.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Print one JSON object `{runs, tallies, gains, resamples, seed}` instead of tables.
    #[arg(long)]
    json: bool,
}

pub fn run(args: PoolDemosArgs) -> anyhow::Result<()> {
    if args.resamples == 0 {
        bail!("--resamples must be at least 1");
    }
    let runs = args
        .runs
        .iter()
        .map(|p| DemoRun::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let pooled = pool_demo_runs(&runs, args.resamples, args.seed)?;
    if let Some(png) = &args.png {
        pooled
            .write_png(png)
            .with_context(|| format!("writing {}", png.display()))?;
        let groups: Vec<String> = pooled
            .png_groups()
            .into_iter()
            .map(|(g, o)| format!("{g} {}", o.as_deref().unwrap_or("all")))
            .collect();
        eprintln!("{}: groups {}", png.display(), groups.join(", "));
    }
    if args.json {
        println!("{}", serde_json::to_string(&pooled.to_json())?);
    } else {
        print!("{}", pooled.markdown());
    }
    Ok(())
}
