//! `cargo xtask bench-pipeline`: the latency of the main job on one partial cloud — normalise,
//! complete (`CompletionNet::infer`), propose 1000 grasps with GPG on the completion, score
//! them with the analytic cloud scorer, rank — per stage and in total, median, min and max of
//! repeated runs on a fixed thread count. The goal is 0.5 s in total on 2 cores.
//!
//! The stages replay `completion::complete_cloud` step by step so that inference is timed on
//! its own; the test suite checks that they give the same completion.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use cloud::PointCloud;
use cloud::procedural::ProceduralObject;
use completion::{CompletionNet, InferenceSettings};
use grasp_proposal::{GpgConfig, Grasp, GraspProposals, HandGeometry, propose_gpg};
use grasp_quality::{Scorer, rank_order};
use indicatif::{ProgressBar, ProgressStyle};
use nn::Par;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::output::{MarkdownTable, worker_pool};
use eval::shipped::checkpoint_or_shipped;

/// Grasps the pipeline delivers, ranked.
const GRASPS_WANTED: usize = 1000;

/// The latency goal in seconds (a published GPU pipeline takes about 1 s).
const GOAL_S: f64 = 0.5;

const STAGES: [&str; 5] = [
    "load_normalise",
    "completion_infer",
    "gpg_proposal",
    "scoring",
    "ranking",
];

#[derive(Args)]
#[command(after_help = "Examples:\n  \
cargo xtask bench-pipeline --json\n  \
cargo xtask bench-pipeline --checkpoint runs/cpu/checkpoint.safetensors --input partial.ply --repeats 9\n\n\
Stages, each timed in seconds (wall clock, --threads worker threads):\n  \
load_normalise    read the partial (--input; the procedural partial is made once, untimed),\n                    \
estimate the normalisation, resample to the network's input size\n  \
completion_infer  CompletionNet::infer and the mapping back to metres\n  \
gpg_proposal      GPG on the completed cloud, seeds (then hand orientations per seed) enough\n                    \
for 1000 kept grasps (chosen once, untimed; fewer are noted when the cloud cannot give 1000)\n  \
scoring           the analytic cloud scorer of `cargo xtask grasps` on every kept grasp\n  \
ranking           best first, ties in GPG order\n\
total is the sum per run. The median, min and max over --repeats runs (after --warmup) are\n\
printed; the goal is 0.5 s in total. Without --checkpoint the shipped checkpoint\n\
models/transsc-cpu.safetensors is used.")]
pub struct BenchPipelineArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Completion checkpoint (default: the shipped models/transsc-cpu.safetensors).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Partial cloud file (metres); default a procedural object's simulated single view.
    #[arg(long)]
    input: Option<PathBuf>,
    /// Procedural object for the default partial.
    #[arg(long, default_value = "mug")]
    object: ProceduralObject,
    /// Seeds the procedural object, its view, the resampling, the decoder and GPG.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Timed runs (median, min, max are printed).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Untimed runs before the timed ones.
    #[arg(long, default_value_t = 1)]
    warmup: usize,
    /// Worker threads (rayon pool and matrix products).
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

#[derive(Serialize, Clone, Copy)]
struct Summary {
    median_s: f64,
    min_s: f64,
    max_s: f64,
}

#[derive(Serialize)]
struct Report {
    stages: std::collections::BTreeMap<&'static str, Summary>,
    total: Summary,
    goal_total_s: f64,
    grasps: usize,
    grasps_wanted: usize,
    gpg_samples: usize,
    gpg_orientations: usize,
    partial_points: usize,
    completed_points: usize,
    threads: usize,
    repeats: usize,
    checkpoint: String,
    input: String,
}

/// One run's outputs, kept so that the caller can check them.
pub struct PipelineRun {
    pub seconds: [f64; 5],
    pub completed: PointCloud,
    pub ranked: Vec<(Grasp, f32)>,
}

/// The procedural partial the demo makes: one simulated view, radius outliers removed.
fn procedural_partial(object: ProceduralObject, seed: u64) -> anyhow::Result<PointCloud> {
    let mesh = object.generate(seed);
    let aabb = mesh.aabb().context("procedural mesh has no vertices")?;
    let view = cloud::partial_view::random_view_around(aabb, (0.5, 0.9), seed)?;
    let raw = cloud::partial_view::simulate_partial_view(&mesh, &view)?;
    let pair = dataset::pairs::PairConfig::default();
    let (partial, _) =
        cloud::filters::remove_radius_outlier(&raw, pair.outlier_nb_points, pair.outlier_radius_m)?;
    anyhow::ensure!(
        !partial.is_empty(),
        "the simulated view of {} saw no point",
        object.name()
    );
    Ok(partial)
}

/// How much GPG searches: seed points and hand orientations per seed.
#[derive(Clone, Copy, Debug)]
struct GpgSize {
    samples: usize,
    orientations: usize,
}

struct Pipeline<'a> {
    net: &'a CompletionNet,
    settings: &'a InferenceSettings,
    hand: HandGeometry,
    gpg: GpgConfig,
    seed: u64,
}

impl Pipeline<'_> {
    fn propose(&self, completed: &PointCloud, gpg: GpgSize) -> anyhow::Result<GraspProposals> {
        let config = GpgConfig {
            num_samples: gpg.samples,
            num_orientations: gpg.orientations,
            ..self.gpg.clone()
        };
        Ok(propose_gpg(completed, &self.hand, &config)?)
    }

    /// One pass; `load` yields the partial (a file read, or a copy of the procedural one).
    fn run(
        &self,
        load: &dyn Fn() -> anyhow::Result<PointCloud>,
        gpg: GpgSize,
    ) -> anyhow::Result<PipelineRun> {
        let mut seconds = [0.0; 5];
        let mut clock = Instant::now();
        let mut lap = |stage: usize| {
            seconds[stage] = clock.elapsed().as_secs_f64();
            clock = Instant::now();
        };

        let partial = load()?;
        let normalization = self.settings.estimate(partial.points())?;
        let positions = PointCloud::new(partial.points().to_vec());
        let resampled =
            cloud::fps::resample_to_count(&positions, self.settings.input_points, self.seed)?;
        let input: Vec<f32> = resampled
            .points()
            .iter()
            .flat_map(|p| normalization.apply_point(p).coords.data.0[0])
            .collect();
        lap(0);

        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let output = self
            .net
            .infer(&input, 1, self.settings.input_points, &mut rng)?;
        let completed = normalization.undo(&PointCloud::from_flat(&output)?);
        lap(1);

        let mut proposals = self.propose(&completed, gpg)?;
        proposals.grasps.truncate(GRASPS_WANTED);
        lap(2);

        let scores =
            Scorer::Analytic.score(&proposals.grasps, completed.points(), &self.hand, self.seed)?;
        lap(3);

        let ranked: Vec<(Grasp, f32)> = rank_order(&scores)
            .into_iter()
            .map(|i| (proposals.grasps[i], scores[i].unwrap_or(0.0)))
            .collect();
        lap(4);
        Ok(PipelineRun {
            seconds,
            completed,
            ranked,
        })
    }

    /// The fewest GPG seeds that keep `GRASPS_WANTED` grasps on `completed`; when every
    /// point is a seed and that is still short (a 512-point completion), the hand
    /// orientations per seed double (8, 16, 32) until it is not.
    fn calibrate(&self, completed: &PointCloud) -> anyhow::Result<GpgSize> {
        let most = completed.len().max(1);
        let mut gpg = GpgSize {
            samples: self.gpg.num_samples.clamp(1, most),
            orientations: self.gpg.num_orientations,
        };
        loop {
            let kept = self.propose(completed, gpg)?.grasps.len();
            if kept >= GRASPS_WANTED {
                return Ok(gpg);
            }
            if gpg.samples >= most {
                if gpg.orientations >= 4 * self.gpg.num_orientations {
                    return Ok(gpg);
                }
                gpg.orientations *= 2;
                continue;
            }
            let samples = gpg.samples;
            // Kept grasps grow about linearly with the seeds; aim a little past the goal.
            let scaled = samples as f64 * GRASPS_WANTED as f64 * 1.2 / kept.max(1) as f64;
            gpg.samples = (scaled.ceil() as usize).clamp(samples + 1, most);
        }
    }
}

fn summary(values: &[f64]) -> Summary {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    Summary {
        median_s: median,
        min_s: v[0],
        max_s: v[n - 1],
    }
}

pub fn run(args: BenchPipelineArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    let checkpoint = checkpoint_or_shipped(args.checkpoint.as_deref())?;
    let (net, meta) = CompletionNet::load(&checkpoint, Par::rayon(args.threads))
        .with_context(|| format!("loading checkpoint {}", checkpoint.display()))?;
    let settings = InferenceSettings::from_metadata(&meta, &checkpoint)?;
    let pool = worker_pool(args.threads)?;

    let (load, input_name): (Box<dyn Fn() -> anyhow::Result<PointCloud> + Sync>, String) =
        match &args.input {
            Some(path) => {
                let path = path.clone();
                let name = path.display().to_string();
                (
                    Box::new(move || {
                        cloud::io::read_point_cloud(&path)
                            .with_context(|| format!("reading {}", path.display()))
                    }),
                    name,
                )
            }
            None => {
                let partial = procedural_partial(args.object, args.seed)?;
                (
                    Box::new(move || Ok(partial.clone())),
                    format!("procedural {} (seed {})", args.object.name(), args.seed),
                )
            }
        };
    let partial_points = load()?.len();
    let pipeline = Pipeline {
        net: &net,
        settings: &settings,
        hand: HandGeometry::default(),
        gpg: GpgConfig {
            seed: args.seed,
            ..GpgConfig::default()
        },
        seed: args.seed,
    };

    let report = pool.install(|| -> anyhow::Result<Report> {
        let default = GpgSize {
            samples: pipeline.gpg.num_samples,
            orientations: pipeline.gpg.num_orientations,
        };
        let first = pipeline.run(&*load, default)?;
        let gpg = pipeline.calibrate(&first.completed)?;
        let bar = ProgressBar::new((args.warmup + args.repeats) as u64).with_style(
            ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} runs")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_message("bench-pipeline");
        let mut runs = Vec::with_capacity(args.repeats);
        for k in 0..args.warmup + args.repeats {
            let run = pipeline.run(&*load, gpg)?;
            if k >= args.warmup {
                runs.push(run);
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        let mut stages = std::collections::BTreeMap::new();
        for (s, name) in STAGES.iter().enumerate() {
            let v: Vec<f64> = runs.iter().map(|r| r.seconds[s]).collect();
            stages.insert(*name, summary(&v));
        }
        let totals: Vec<f64> = runs.iter().map(|r| r.seconds.iter().sum()).collect();
        let last = runs.last().context("no timed run")?;
        Ok(Report {
            stages,
            total: summary(&totals),
            goal_total_s: GOAL_S,
            grasps: last.ranked.len(),
            grasps_wanted: GRASPS_WANTED,
            gpg_samples: gpg.samples,
            gpg_orientations: gpg.orientations,
            partial_points,
            completed_points: last.completed.len(),
            threads: args.threads,
            repeats: args.repeats,
            checkpoint: checkpoint.display().to_string(),
            input: input_name.clone(),
        })
    })?;

    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let mut t = MarkdownTable::new(["stage", "median (s)", "min (s)", "max (s)"]);
    let row = |name: &str, s: &Summary| {
        [
            name.to_owned(),
            format!("{:.4}", s.median_s),
            format!("{:.4}", s.min_s),
            format!("{:.4}", s.max_s),
        ]
    };
    for name in STAGES {
        t.push(row(name, &report.stages[name]));
    }
    t.push(row("total", &report.total));
    println!("{}", t.render());
    println!(
        "{} → {} completed points → {} ranked grasps (GPG {} seeds × {} orientations), {} threads, \
         {} runs; goal {GOAL_S} s total: {}",
        report.input,
        report.completed_points,
        report.grasps,
        report.gpg_samples,
        report.gpg_orientations,
        report.threads,
        report.repeats,
        if report.total.median_s <= GOAL_S {
            "met"
        } else {
            "not met"
        }
    );
    if report.grasps < GRASPS_WANTED {
        println!(
            "note: GPG kept only {} grasps on the completed cloud ({} points) with every point \
             as a seed and {} orientations each",
            report.grasps, report.completed_points, report.gpg_orientations
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use completion::{EncoderKind, ModelConfig, NetConfig, SeedKind, complete_cloud};

    fn tiny_net() -> CompletionNet {
        let mut model = ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat);
        model.encoder_widths.point = vec![8, 16];
        model.encoder_widths.latent = 16;
        model.encoder_widths.heads = 2;
        model.encoder_widths.feed_forward = 16;
        model.decoder.surfaces = 2;
        model.decoder.widths = [16, 16, 8];
        model.decoder.output_points = 32;
        CompletionNet::new(NetConfig::transsc(model), 3, Par::Seq).unwrap()
    }

    #[test]
    fn stages_replay_complete_cloud_and_rank_best_first() {
        let net = tiny_net();
        let settings = InferenceSettings {
            input_points: 64,
            scale_ratio: 1.3,
            center_offset: nalgebra::Vector3::new(0.0, 0.0, 0.1),
        };
        let partial = procedural_partial(ProceduralObject::Mug, 4).unwrap();
        let pipeline = Pipeline {
            net: &net,
            settings: &settings,
            hand: HandGeometry::default(),
            gpg: GpgConfig::default(),
            seed: 9,
        };
        let run = pipeline
            .run(
                &|| Ok(partial.clone()),
                GpgSize {
                    samples: 32,
                    orientations: 8,
                },
            )
            .unwrap();
        let expected = complete_cloud(&net, &settings, &partial, 9).unwrap();
        assert_eq!(run.completed, expected);
        assert!(run.ranked.len() <= GRASPS_WANTED);
        assert!(run.ranked.windows(2).all(|w| w[0].1 >= w[1].1));
        assert!(run.seconds.iter().all(|s| *s >= 0.0));
    }

    #[test]
    fn summary_is_median_min_max() {
        let s = summary(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.median_s, s.min_s, s.max_s), (2.5, 1.0, 10.0));
        let s = summary(&[4.0]);
        assert_eq!((s.median_s, s.min_s, s.max_s), (4.0, 4.0, 4.0));
    }
}
