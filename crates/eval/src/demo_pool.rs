//! Several `demo` runs pooled: the with/without-completion trials of many seeds taken as one
//! experiment (`cargo xtask pool-demos`). One seed's 24 views are too few to tell a gain of a
//! few points from the scatter; 24 seeds' 576 are not. Each run's `demo.json` is read back
//! ([`DemoRun::read`]); [`pool_demo_runs`] sums the trials per gripper and source, and gives
//! the completion's gain over the partial with the views of every run resampled together
//! ([`paired_rate_difference`]), as each run gives its own.
//!
//! Not for runs of different models, object sets or grasp budgets, nor the same seed twice:
//! those are refused, naming the files ([`pool_demo_runs`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::demo_report::{GRIPPERS, SOURCE_COLORS, SOURCES};
use crate::error::{EvalError, Result};
use crate::grasp_eval::Method;
use crate::plot::{Bar, write_bar_chart};
use crate::table::MarkdownTable;
use crate::tally::{
    PairedView, pair_views, paired_rate_difference, rate_difference, wilson_interval,
};

/// One view's trials in one run (`demo.json`'s `success_per_view` row).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewTrials {
    /// The object's name.
    pub object: String,
    /// The view's index among the object's.
    pub view: u64,
    /// `parallel` or `three-finger`.
    pub gripper: String,
    /// Where the grasps were planned (`partial`, `ours-camera`, `ground-truth`).
    pub source: String,
    /// Trials that held.
    pub passed: usize,
    /// Trials run.
    pub trials: usize,
    /// Whether the view was tried (it fits the gripper); an untried view adds no trial.
    pub tried: bool,
}

/// One `demo` run as its `demo.json` records it.
#[derive(Debug, Clone)]
pub struct DemoRun {
    /// The `demo.json` read.
    pub path: PathBuf,
    /// `--seed` of the run.
    pub seed: u64,
    /// The checkpoint it completed with.
    pub checkpoint: String,
    /// `--models` (`None`: the procedural objects).
    pub models: Option<String>,
    /// Grasps tried per view, source and gripper (`--top`).
    pub top: u64,
    /// Whether it was a `--quick` run.
    pub quick: bool,
    /// Every view's trials.
    pub views: Vec<ViewTrials>,
}

impl DemoRun {
    /// Reads `path`: a `demo.json`, or a `demo --out` directory holding one. Errors name the
    /// file and the field that is missing or of the wrong type.
    pub fn read(path: &Path) -> Result<DemoRun> {
        let file = if path.is_dir() {
            path.join("demo.json")
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&file).map_err(|source| EvalError::Io {
            path: file.clone(),
            source,
        })?;
        let bad = |what: String| EvalError::Invalid(format!("{}: {what}", file.display()));
        let root: Value = serde_json::from_str(&text)
            .map_err(|e| bad(format!("not JSON ({e}); expected a `demo` run's demo.json")))?;
        let field = |v: &Value, name: &str, want: &str| -> Result<Value> {
            v.get(name).cloned().ok_or_else(|| {
                bad(format!(
                    "no `{name}` ({want}); is it a `demo` run's demo.json?"
                ))
            })
        };
        let uint = |v: &Value, name: &str, at: &str| -> Result<u64> {
            field(v, name, "a count")?
                .as_u64()
                .ok_or_else(|| bad(format!("{at}`{name}` is not a non-negative integer")))
        };
        let text_of = |v: &Value, name: &str, at: &str| -> Result<String> {
            field(v, name, "a string")?
                .as_str()
                .map(str::to_string)
                .ok_or_else(|| bad(format!("{at}`{name}` is not a string")))
        };
        let rows = field(&root, "success_per_view", "the per-view trials")?;
        let rows = rows
            .as_array()
            .ok_or_else(|| bad("`success_per_view` is not an array".into()))?;
        let mut views = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let at = format!("success_per_view[{i}].");
            let (passed, trials) = (uint(r, "passed", &at)?, uint(r, "trials", &at)?);
            if passed > trials {
                return Err(bad(format!("{at}passed {passed} > trials {trials}")));
            }
            views.push(ViewTrials {
                object: text_of(r, "object", &at)?,
                view: uint(r, "view", &at)?,
                gripper: text_of(r, "gripper", &at)?,
                source: text_of(r, "source", &at)?,
                passed: passed as usize,
                trials: trials as usize,
                tried: uint(r, "views", &at)? > 0,
            });
        }
        let models = match field(&root, "models", "the objects' directory, or null")? {
            Value::Null => None,
            Value::String(s) => Some(s),
            _ => return Err(bad("`models` is neither a string nor null".into())),
        };
        Ok(DemoRun {
            seed: uint(&root, "seed", "")?,
            checkpoint: text_of(&root, "checkpoint", "")?,
            models,
            top: uint(&root, "top", "")?,
            quick: field(&root, "quick", "true or false")?
                .as_bool()
                .ok_or_else(|| bad("`quick` is not true or false".into()))?,
            views,
            path: file,
        })
    }
}

/// Trials of one gripper and source, pooled.
#[derive(Debug, Clone, PartialEq)]
pub struct PooledTally {
    /// `parallel` or `three-finger`.
    pub gripper: String,
    /// `partial`, `ours-camera` or `ground-truth`.
    pub source: String,
    /// `None`: every object; else one object.
    pub object: Option<String>,
    /// Trials that held.
    pub passed: usize,
    /// Trials run.
    pub trials: usize,
}

impl PooledTally {
    /// The success rate with its 95 % Wilson interval.
    pub fn rate(&self) -> (f64, (f64, f64)) {
        let rate = self.passed as f64 / self.trials.max(1) as f64;
        (rate, wilson_interval(self.passed, self.trials))
    }
}

/// The completion's gain over the partial for one gripper, pooled over runs.
#[derive(Debug, Clone, PartialEq)]
pub struct PooledGain {
    /// `parallel` or `three-finger`.
    pub gripper: String,
    /// Views both sources were tried on, over all runs.
    pub views: usize,
    /// Completed − partial success rate over those views, with its 95 % paired interval.
    pub gain: Option<(f64, (f64, f64))>,
    /// Per run, its own gain over its paired views (`None` where it has none), in the order
    /// of the runs.
    pub per_run: Vec<Option<f64>>,
}

impl PooledGain {
    /// Runs whose own gain is above, at and below zero.
    pub fn run_signs(&self) -> [usize; 3] {
        let mut signs = [0; 3];
        for g in self.per_run.iter().flatten() {
            signs[if *g > 0.0 {
                0
            } else if *g == 0.0 {
                1
            } else {
                2
            }] += 1;
        }
        signs
    }
}

/// What [`pool_demo_runs`] gives.
#[derive(Debug, Clone)]
pub struct PooledDemos {
    /// The runs' files and seeds, in the order given.
    pub runs: Vec<(PathBuf, u64)>,
    /// Per gripper and source: every object (`object: None`) and then each object.
    pub tallies: Vec<PooledTally>,
    /// Per gripper.
    pub gains: Vec<PooledGain>,
    /// Bootstrap resamples and their seed.
    pub resamples: usize,
    /// Seed of the resampling.
    pub seed: u64,
}

/// Pools `runs` (at least one): trials summed per gripper and source, the gain with the
/// views of all runs resampled together `resamples` times (ChaCha8 of `seed`; a view is
/// one run's one object pose, so its trials move together). Refused: no run, two runs of
/// one seed (the same views counted twice), and runs that differ in checkpoint, objects,
/// `--top` or `--quick` (one experiment's trials only).
pub fn pool_demo_runs(runs: &[DemoRun], resamples: usize, seed: u64) -> Result<PooledDemos> {
    let first = runs
        .first()
        .ok_or_else(|| EvalError::Invalid("no demo run to pool".into()))?;
    for r in &runs[1..] {
        let differ = |what: &str, a: String, b: String| {
            EvalError::Invalid(format!(
                "{} and {} differ in {what} ({a} against {b}): pooled runs must be one \
                 experiment's",
                first.path.display(),
                r.path.display()
            ))
        };
        if r.checkpoint != first.checkpoint {
            return Err(differ(
                "checkpoint",
                first.checkpoint.clone(),
                r.checkpoint.clone(),
            ));
        }
        if r.models != first.models {
            let name = |m: &Option<String>| m.clone().unwrap_or_else(|| "procedural".into());
            return Err(differ("objects", name(&first.models), name(&r.models)));
        }
        if r.top != first.top {
            return Err(differ("--top", first.top.to_string(), r.top.to_string()));
        }
        if r.quick != first.quick {
            return Err(differ(
                "--quick",
                first.quick.to_string(),
                r.quick.to_string(),
            ));
        }
    }
    let mut seeds = BTreeMap::new();
    for r in runs {
        if let Some(other) = seeds.insert(r.seed, &r.path) {
            return Err(EvalError::Invalid(format!(
                "{} and {} are both of seed {}: the same views would count twice",
                other.display(),
                r.path.display(),
                r.seed
            )));
        }
    }
    let mut totals: BTreeMap<(String, String, Option<String>), [usize; 2]> = BTreeMap::new();
    for r in runs {
        for v in r.views.iter().filter(|v| v.tried) {
            for object in [None, Some(v.object.clone())] {
                let t = totals
                    .entry((v.gripper.clone(), v.source.clone(), object))
                    .or_default();
                t[0] += v.passed;
                t[1] += v.trials;
            }
        }
    }
    let tallies = totals
        .into_iter()
        .map(
            |((gripper, source, object), [passed, trials])| PooledTally {
                gripper,
                source,
                object,
                passed,
                trials,
            },
        )
        .collect();
    let gains = GRIPPERS
        .iter()
        .map(|&gripper| {
            let per_run: Vec<Vec<PairedView>> =
                runs.iter().map(|r| paired_views(r, gripper)).collect();
            let all: Vec<PairedView> = per_run.iter().flatten().copied().collect();
            PooledGain {
                gripper: gripper.to_string(),
                views: all.len(),
                gain: paired_rate_difference(&all, resamples, seed),
                per_run: per_run.iter().map(rate_difference).collect(),
            }
        })
        .collect();
    Ok(PooledDemos {
        runs: runs.iter().map(|r| (r.path.clone(), r.seed)).collect(),
        tallies,
        gains,
        resamples,
        seed,
    })
}

/// The views of `run` that both the partial and the completion were tried on with
/// `gripper`, paired as the run's own `completion_gain` pairs them (in its order).
fn paired_views(run: &DemoRun, gripper: &str) -> Vec<PairedView> {
    let tried = |source: Method| {
        run.views
            .iter()
            .filter(move |v| v.gripper == gripper && v.source == source.name() && v.tried)
            .map(|v| ((v.object.as_str(), v.view), (v.passed, v.trials)))
    };
    pair_views(tried(Method::Partial), tried(Method::OursCamera))
}

impl PooledDemos {
    /// Every object with trials, by name.
    fn objects(&self) -> std::collections::BTreeSet<&str> {
        self.tallies
            .iter()
            .filter_map(|t| t.object.as_deref())
            .collect()
    }

    fn tally(&self, gripper: &str, source: &str, object: Option<&str>) -> Option<&PooledTally> {
        self.tallies
            .iter()
            .find(|t| t.gripper == gripper && t.source == source && t.object.as_deref() == object)
    }

    /// The tables: per gripper the three sources with Wilson intervals and the paired gain,
    /// then per object.
    pub fn markdown(&self) -> String {
        let seeds: Vec<String> = self.runs.iter().map(|r| r.1.to_string()).collect();
        let mut out = format!(
            "{} demo runs pooled (seeds {}); gain = completed − partial over the views both \
             were tried on, points, 95 % paired interval ({} resamples of the views, seed {})\n\n",
            self.runs.len(),
            seeds.join(", "),
            self.resamples,
            self.seed
        );
        let cell = |t: Option<&PooledTally>| match t {
            Some(t) if t.trials > 0 => {
                let (r, (lo, hi)) = t.rate();
                format!(
                    "{}/{} = {:.0} % [{:.0}, {:.0}]",
                    t.passed,
                    t.trials,
                    100.0 * r,
                    100.0 * lo,
                    100.0 * hi
                )
            }
            _ => "–".into(),
        };
        let mut table = MarkdownTable::new([
            "gripper",
            "views paired",
            "partial",
            "completed",
            "truth",
            "gain [paired 95 %]",
            "runs better / tied / worse",
        ]);
        for g in &self.gains {
            let [up, tie, down] = g.run_signs();
            table.push([
                g.gripper.clone(),
                g.views.to_string(),
                cell(self.tally(&g.gripper, SOURCES[0].name(), None)),
                cell(self.tally(&g.gripper, SOURCES[1].name(), None)),
                cell(self.tally(&g.gripper, SOURCES[2].name(), None)),
                match g.gain {
                    Some((d, (lo, hi))) => {
                        format!("{:+.1} [{:+.1}, {:+.1}]", 100.0 * d, 100.0 * lo, 100.0 * hi)
                    }
                    None => "–".into(),
                },
                format!("{up} / {tie} / {down}"),
            ]);
        }
        out.push_str(&table.render());
        let mut per_object =
            MarkdownTable::new(["gripper", "object", "partial", "completed", "truth"]);
        for g in GRIPPERS {
            for o in self.objects() {
                let counts = SOURCES.map(|s| self.tally(g, s.name(), Some(o)));
                if counts.iter().all(Option::is_none) {
                    continue;
                }
                let [p, c, t] = counts
                    .map(|t| t.map_or("–".into(), |t| format!("{}/{}", t.passed, t.trials)));
                per_object.push([g.to_string(), o.to_string(), p, c, t]);
            }
        }
        out.push_str("\n\nPer object (trials that held):\n\n");
        out.push_str(&per_object.render());
        out.push('\n');
        out
    }

    /// The groups of [`PooledDemos::write_png`], in order: per gripper, every object and
    /// then each object (`None`: every object).
    pub fn png_groups(&self) -> Vec<(String, Option<String>)> {
        let objects = self.objects();
        GRIPPERS
            .iter()
            .flat_map(|g| {
                std::iter::once(None)
                    .chain(objects.iter().map(|o| Some(o.to_string())))
                    .map(move |o| (g.to_string(), o))
            })
            .collect()
    }

    /// A bar chart of the success rates: one group per [`PooledDemos::png_groups`] entry,
    /// bars for the partial (grey), the completed (blue) and the true cloud (green) with
    /// their Wilson intervals, y from 0 to 1; a source without trials there has no bar.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let groups: Vec<Vec<Bar>> = self
            .png_groups()
            .iter()
            .map(|(gripper, object)| {
                SOURCES
                    .iter()
                    .map(|s| match self.tally(gripper, s.name(), object.as_deref()) {
                        Some(t) if t.trials > 0 => {
                            let (rate, interval) = t.rate();
                            Bar {
                                value: rate,
                                interval: Some(interval),
                            }
                        }
                        _ => Bar {
                            value: 0.0,
                            interval: None,
                        },
                    })
                    .collect()
            })
            .collect();
        write_bar_chart(path, &SOURCE_COLORS, &groups, 1.0)
    }

    /// The same as one JSON object: `runs`, `tallies`, `gains`, `resamples`, `seed`.
    pub fn to_json(&self) -> Value {
        json!({
            "runs": self.runs.iter().map(|(p, s)| json!({"path": p, "seed": s})).collect::<Vec<_>>(),
            "tallies": self.tallies.iter().map(|t| {
                let (rate, (lo, hi)) = t.rate();
                json!({
                    "gripper": t.gripper, "source": t.source, "object": t.object,
                    "passed": t.passed, "trials": t.trials,
                    "success_rate": rate, "ci95": [lo, hi],
                })
            }).collect::<Vec<_>>(),
            "gains": self.gains.iter().map(|g| json!({
                "gripper": g.gripper, "views": g.views,
                "difference": g.gain.map(|x| x.0),
                "ci95": g.gain.map(|x| [x.1.0, x.1.1]),
                "per_run": g.per_run,
                "runs_better_tied_worse": g.run_signs(),
            })).collect::<Vec<_>>(),
            "resamples": self.resamples,
            "seed": self.seed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `demo.json` of `seed` with `rows`: (object, view, gripper, source, passed, trials,
    /// tried).
    fn demo_json(
        seed: u64,
        checkpoint: &str,
        rows: &[(&str, u64, &str, &str, u64, u64, bool)],
    ) -> String {
        let rows: Vec<Value> = rows
            .iter()
            .map(|&(object, view, gripper, source, passed, trials, tried)| {
                json!({"object": object, "view": view, "gripper": gripper, "source": source,
                       "passed": passed, "trials": trials, "views": u64::from(tried)})
            })
            .collect();
        json!({"seed": seed, "checkpoint": checkpoint, "models": "datasets/ycb-val", "top": 10,
               "quick": false, "success_per_view": rows})
        .to_string()
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    fn two_runs(dir: &Path) -> Vec<DemoRun> {
        let a = demo_json(
            1,
            "m.safetensors",
            &[
                ("mug", 0, "parallel", "partial", 3, 10, true),
                ("mug", 0, "parallel", "ours-camera", 6, 10, true),
                ("mug", 0, "parallel", "ground-truth", 9, 10, true),
                // Tried by the partial only: in its tally, not in the gain.
                ("mug", 1, "parallel", "partial", 2, 10, true),
                ("mug", 1, "parallel", "ours-camera", 0, 0, false),
                // Not tried: adds nothing.
                ("box", 0, "parallel", "partial", 0, 0, false),
            ],
        );
        let b = demo_json(
            2,
            "m.safetensors",
            &[
                ("box", 0, "parallel", "partial", 5, 10, true),
                ("box", 0, "parallel", "ours-camera", 4, 8, true),
            ],
        );
        [("a.json", a), ("b.json", b)]
            .iter()
            .map(|(name, text)| DemoRun::read(&write(dir, name, text)).unwrap())
            .collect()
    }

    #[test]
    fn pooled_counts_and_gain_are_the_sums_of_the_paired_views() {
        let dir = tempfile::tempdir().unwrap();
        let pooled = pool_demo_runs(&two_runs(dir.path()), 500, 3).unwrap();
        let t = |source: &str, object: Option<&str>| {
            let t = pooled.tally("parallel", source, object).unwrap();
            (t.passed, t.trials)
        };
        assert_eq!(t("partial", None), (10, 30));
        assert_eq!(t("ours-camera", None), (10, 18));
        assert_eq!(t("ground-truth", None), (9, 10));
        assert_eq!(t("partial", Some("mug")), (5, 20));
        assert_eq!(t("ours-camera", Some("box")), (4, 8));
        let g = &pooled.gains[0];
        assert_eq!((g.gripper.as_str(), g.views), ("parallel", 2));
        // Paired views: mug 0 (3/10 → 6/10) and box 0 (5/10 → 4/8).
        let (d, (lo, hi)) = g.gain.unwrap();
        assert!((d - (10.0 / 18.0 - 8.0 / 20.0)).abs() < 1e-12, "{d}");
        // Two views: every resample is one of them twice or both, so the interval spans
        // the two single-view gains.
        assert!(lo.abs() < 1e-12 && (hi - 0.3).abs() < 1e-12, "{lo} {hi}");
        assert_eq!(g.per_run.len(), 2);
        assert!((g.per_run[0].unwrap() - 0.3).abs() < 1e-12);
        assert!((g.per_run[1].unwrap() - 0.0).abs() < 1e-12);
        assert_eq!(g.run_signs(), [1, 1, 0]);
        assert_eq!(pooled.gains[1].views, 0);
        assert_eq!(pooled.gains[1].gain, None);
        let md = pooled.markdown();
        assert!(md.contains("+15.6") && md.contains("1 / 1 / 0"), "{md}");
        assert_eq!(pooled.to_json()["gains"][0]["views"], 2);
        let groups: Vec<(String, Option<String>)> = ["parallel", "three-finger"]
            .iter()
            .flat_map(|g| {
                [None, Some("box"), Some("mug")].map(|o| (g.to_string(), o.map(String::from)))
            })
            .collect();
        assert_eq!(pooled.png_groups(), groups);
        let png = dir.path().join("pooled.png");
        pooled.write_png(&png).unwrap();
        assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    }

    #[test]
    fn runs_of_another_experiment_or_the_same_seed_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let runs = two_runs(dir.path());
        let mut same_seed = runs.clone();
        same_seed[1].seed = 1;
        let e = pool_demo_runs(&same_seed, 10, 0).unwrap_err().to_string();
        assert!(
            e.contains("a.json") && e.contains("b.json") && e.contains("seed 1"),
            "{e}"
        );
        let mut other = runs.clone();
        other[1].checkpoint = "n.safetensors".into();
        let e = pool_demo_runs(&other, 10, 0).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint") && e.contains("n.safetensors"),
            "{e}"
        );
        let mut other = runs;
        other[1].models = None;
        let e = pool_demo_runs(&other, 10, 0).unwrap_err().to_string();
        assert!(e.contains("objects") && e.contains("procedural"), "{e}");
        assert!(pool_demo_runs(&[], 10, 0).is_err());
    }

    #[test]
    fn a_broken_demo_json_names_the_file_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let missing = write(dir.path(), "x.json", r#"{"seed": 1}"#);
        let e = DemoRun::read(&missing).unwrap_err().to_string();
        assert!(
            e.contains("x.json") && e.contains("success_per_view"),
            "{e}"
        );
        let text = demo_json(1, "m", &[("mug", 0, "parallel", "partial", 11, 10, true)]);
        let e = DemoRun::read(&write(dir.path(), "y.json", &text))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("y.json") && e.contains("success_per_view[0].passed 11 > trials 10"),
            "{e}"
        );
        let text = demo_json(1, "m", &[]).replace("\"top\":10", "\"top\":\"ten\"");
        let e = DemoRun::read(&write(dir.path(), "z.json", &text))
            .unwrap_err()
            .to_string();
        assert!(e.contains("z.json") && e.contains("`top`"), "{e}");
        let e = DemoRun::read(&dir.path().join("none"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("none"), "{e}");
        // A directory is read as its demo.json.
        let run_dir = dir.path().join("run");
        std::fs::create_dir(&run_dir).unwrap();
        write(&run_dir, "demo.json", &demo_json(4, "m", &[]));
        assert_eq!(DemoRun::read(&run_dir).unwrap().seed, 4);
    }
}
