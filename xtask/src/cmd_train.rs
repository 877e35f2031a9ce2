//! `cargo xtask train`: trains a completion network on a dataset directory.
//!
//! Determinism and resuming: step `s` (0-based) draws its decoder seeds and dropout masks from
//! a generator seeded by `(seed, s)` only, and its samples are positions `s·batch ..` of the
//! epoch order [`dataset::reader::epoch_order`]`(train, seed, epoch)`, so a step is a pure
//! function of the run seed, the step number and the state before it. A checkpoint therefore
//! needs only the weights, Adam's moments and the step; `--resume` continues bit-identically
//! to a run that was never stopped (the checkpoint bytes match). Validation runs in evaluation
//! mode and touches no training state.
//!
//! Files in `RUN`: `config.toml` (the resolved configuration), `checkpoint.safetensors`
//! (weights, optimiser, metadata; written atomically), `best.safetensors` (the same, at the
//! validation with the lowest EMD so far, its EMD under `train.best_val_emd`), `log.jsonl`
//! (one line per step `{step, loss, terms…, samples_per_s, lr, epoch}`, one per validation
//! `{step, val_emd, val_cd}`), `loss.png` with `loss.md` (loss, validation EMD and learning
//! rate against steps, and their axis ranges).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use cloud::PointCloud;
use cloud::fps::resample_to_count;
use cloud::normalize::UnitSphereNormalization;
use completion::{CompletionNet, InferenceSettings};
use dataset::augment::{ViewAugmentation, transform_flat};
use dataset::reader::{DatasetReader, Half, epoch_order};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use nn::{Adam, Mode, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::output::{worker_pool, write_text_atomically};
use crate::train_config::{Overrides, TrainConfig, VALIDATION_DATA_KEY};

/// Metadata keys of the training state.
pub const STEP_KEY: &str = "train.step";
const EPOCH_KEY: &str = "train.epoch";
const POSITION_KEY: &str = "train.position";
const CONFIG_KEY: &str = "train.config";
const SAMPLES_KEY: &str = "train.train_samples";
/// Metadata key of `best.safetensors`: the validation EMD it was kept for.
pub const BEST_VAL_EMD_KEY: &str = "train.best_val_emd";
/// Training pairs used to estimate the partial → complete normalisation.
const NORMALISATION_SAMPLES: usize = 512;

#[derive(Args)]
#[command(
    after_help = "Example:\n  cargo xtask train --data datasets/proc --config configs/cpu.toml --out runs/cpu\n\n\
Flags override the config file. A killed run continues with the same command plus --resume\n\
(bit-identical to an uninterrupted run); --resume refuses a RUN whose configuration differs\n\
in anything but --max-steps/epochs. Coordinates are the dataset's unit-sphere-normalised ones."
)]
pub struct TrainArgs {
    /// Dataset directory (manifest.json + shards/), from `cargo xtask build-dataset`.
    #[arg(long)]
    data: PathBuf,
    /// Training configuration (TOML), e.g. configs/paper.toml.
    #[arg(long)]
    config: PathBuf,
    /// Architecture: transsc, atlasnet, msn, msn-fusion (the baselines use their own PointNet encoder unless --encoder is given).
    #[arg(long)]
    model: Option<String>,
    /// Encoder: mlp, cmlp, msf, tmlp.
    #[arg(long)]
    encoder: Option<String>,
    /// Decoder seed sampler: flat, spatial, gauss, zero.
    #[arg(long)]
    seeds: Option<String>,
    /// Decoder surfaces.
    #[arg(long)]
    surfaces: Option<usize>,
    /// Stop after this many steps in total.
    #[arg(long)]
    max_steps: Option<u64>,
    /// Run directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    resume: bool,
    /// Validate on this dataset (every sample, both splits) instead of the test split of
    /// --data: e.g. views of objects never trained on, so best.safetensors is the checkpoint
    /// that generalises best.
    #[arg(long, value_name = "DIR")]
    validation_data: Option<PathBuf>,
    /// Print one JSON object (steps, epochs, files written, last validation) at the end
    /// instead of two lines.
    #[arg(long)]
    json: bool,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let overrides = Overrides {
        model: args.model,
        encoder: args.encoder,
        seeds: args.seeds,
        surfaces: args.surfaces,
        max_steps: args.max_steps,
    };
    let config = TrainConfig::load(&args.config, &overrides)?;
    if let Some(steps) = args.max_steps
        && let Some(warning) = schedule_warning(&config.lr_schedule()?, steps)
    {
        eprintln!("warning: {warning}");
    }
    let outcome = train(
        &config,
        &args.data,
        args.validation_data.as_deref(),
        &args.out,
        args.resume,
        true,
    )?;
    if args.json {
        let summary = json!({
            "steps": outcome.steps,
            "epochs": outcome.epochs_done,
            "checkpoint": outcome.checkpoint,
            "log": args.out.join("log.jsonl"),
            "loss_png": args.out.join("loss.png"),
            "last_validation": outcome
                .last_validation
                .map(|(emd, cd)| json!({"val_emd": emd, "val_cd": cd})),
            "best_checkpoint": outcome.best.map(|_| best_path(&args.out)),
            "best_validation": outcome
                .best
                .map(|(step, emd)| json!({"step": step, "val_emd": emd})),
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "trained {} steps ({} epochs); checkpoint {}",
        outcome.steps,
        outcome.epochs_done,
        outcome.checkpoint.display()
    );
    if let Some((emd, cd)) = outcome.last_validation {
        println!("last validation: EMD {emd:.5}, CD-L2 {cd:.6} (normalised units)");
    }
    if let Some((step, emd)) = outcome.best {
        println!(
            "best validation: EMD {emd:.5} at step {step}; kept in {}",
            best_path(&args.out).display()
        );
    }
    Ok(())
}

/// What a training run ended with.
pub struct TrainOutcome {
    pub steps: u64,
    pub epochs_done: u64,
    pub checkpoint: PathBuf,
    pub last_validation: Option<(f64, f64)>,
    /// Step and validation EMD of `best.safetensors`, if any validation ran.
    pub best: Option<(u64, f64)>,
}

/// The checkpoint of a run directory.
pub fn checkpoint_path(run: &Path) -> PathBuf {
    run.join("checkpoint.safetensors")
}

/// The checkpoint of a run's lowest validation EMD.
pub fn best_path(run: &Path) -> PathBuf {
    run.join("best.safetensors")
}

/// Why `--max-steps` `steps` does not end a cosine schedule where it was meant to end, or
/// `None` when it does (or the rate is constant, or `steps` is 0: epochs decide). The schedule is not rescaled: a run's
/// schedule is part of it, and resuming with a longer `--max-steps` must continue it.
pub fn schedule_warning(schedule: &crate::train_config::LrSchedule, steps: u64) -> Option<String> {
    let crate::train_config::LrSchedule::Cosine {
        lr_min,
        decay_steps,
        ..
    } = *schedule
    else {
        return None;
    };
    // `--max-steps 0` leaves the length to `epochs`: nothing to compare.
    if steps == 0 {
        return None;
    }
    if steps < decay_steps {
        Some(format!(
            "--max-steps {steps} stops the cosine schedule at {:.0} % of its {decay_steps} \
             decay steps: the last step runs at learning rate {:.3e}, not lr_min {lr_min:.1e} \
             (set optimizer.decay_steps = {steps} in the config to decay fully)",
            100.0 * steps as f64 / decay_steps as f64,
            schedule.lr_at(steps - 1)
        ))
    } else if steps > decay_steps {
        Some(format!(
            "--max-steps {steps} runs {} steps past the cosine schedule's {decay_steps} decay \
             steps, at lr_min {lr_min:.1e} (set optimizer.decay_steps = {steps} to spread the \
             decay over the run)",
            steps - decay_steps
        ))
    } else {
        None
    }
}

fn step_seed(seed: u64, step: u64) -> u64 {
    // SplitMix64 of (seed, step): consecutive steps get unrelated generator streams.
    let mut z = seed ^ step.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Trains `config` on `data` into `out`.
/// `validation_data`: validate on every sample of that dataset instead of `data`'s test split.
pub fn train(
    config: &TrainConfig,
    data: &Path,
    validation_data: Option<&Path>,
    out: &Path,
    resume: bool,
    progress: bool,
) -> anyhow::Result<TrainOutcome> {
    crate::train_limits::check_memory(config)?;
    let pool = worker_pool(config.threads)?;
    pool.install(|| train_in_pool(config, data, validation_data, out, resume, progress))
}

/// Salt of the augmentation generator, so its draws are unrelated to the step's own.
const AUGMENT_SALT: u64 = 0xA06_4E47;

fn train_in_pool(
    config: &TrainConfig,
    data: &Path,
    validation_data: Option<&Path>,
    out: &Path,
    resume: bool,
    progress: bool,
) -> anyhow::Result<TrainOutcome> {
    let par = Par::rayon(config.threads);
    let mut reader =
        DatasetReader::open(data).with_context(|| format!("opening dataset {}", data.display()))?;
    let train_set = reader.split("train");
    if train_set.is_empty() {
        bail!("dataset {} has no `train` samples", data.display());
    }
    let validation_name =
        validation_data.map_or("test split".to_string(), |p| p.display().to_string());
    let (mut val_reader, val_set) = match validation_data {
        None => {
            let mut set = reader.split("test");
            if config.validation_samples > 0 {
                set.truncate(config.validation_samples);
            }
            (None, set)
        }
        Some(dir) => {
            let r = DatasetReader::open(dir)
                .with_context(|| format!("opening --validation-data {}", dir.display()))?;
            let n = r.samples().len();
            if n == 0 {
                bail!("--validation-data {} has no samples", dir.display());
            }
            // Spread over the whole set (scenes are in manifest order), not its first scenes.
            let m = if config.validation_samples == 0 {
                n
            } else {
                config.validation_samples.min(n)
            };
            let set = (0..m).map(|k| k * n / m).collect();
            (Some(r), set)
        }
    };
    let augmentation = config.augmentation()?;
    if augmentation.is_some() {
        let canonical = train_set
            .iter()
            .filter(|&&i| reader.samples()[i].frame_variant != "camera")
            .count();
        if canonical > 0 {
            eprintln!(
                "note: {canonical} of {} training pairs are in the object frame; they are augmented \
                 about their camera too, but inference sees camera-frame partials \
                 (build the dataset with --frame camera)",
                train_set.len()
            );
        }
    }
    let ckpt = checkpoint_path(out);
    let best_ckpt = best_path(out);
    let log_path = out.join("log.jsonl");
    let adam_config = config.adam()?;
    let schedule = config.lr_schedule()?;
    let loss = config.loss()?;
    if out.is_dir() {
        // Figures and logs a killed run left half-written; a live run's are kept.
        cloud::io::remove_stale_temp_files(out)
            .with_context(|| format!("cleaning {}", out.display()))?;
    }
    let (mut net, mut adam, start, settings, estimated) = if resume {
        let (net, adam, meta) = CompletionNet::load_training(&ckpt, par, adam_config)
            .with_context(|| format!("--resume: loading {}", ckpt.display()))?;
        let stored: TrainConfig = meta
            .get(CONFIG_KEY)
            .and_then(|j| serde_json::from_str(j).ok())
            .with_context(|| format!("{}: no readable `{CONFIG_KEY}`", ckpt.display()))?;
        if let Some(field) = stored.first_difference(config) {
            bail!(
                "--resume: the configuration differs from the run in {} in field {field}",
                out.display()
            );
        }
        let samples = meta.get(SAMPLES_KEY).map(String::as_str);
        if samples != Some(train_set.len().to_string().as_str()) {
            bail!(
                "--resume: {} was trained on {} training samples, {} has {}",
                out.display(),
                samples.unwrap_or("?"),
                data.display(),
                train_set.len()
            );
        }
        let step: u64 = meta
            .get(STEP_KEY)
            .and_then(|s| s.parse().ok())
            .with_context(|| format!("{}: no readable `{STEP_KEY}`", ckpt.display()))?;
        let settings = InferenceSettings::from_metadata(&meta, &ckpt)?;
        let estimated = completion::trained_in_estimated_frame(&meta);
        let validated_on = meta
            .get(VALIDATION_DATA_KEY)
            .map_or("test split", String::as_str);
        if validated_on != validation_name {
            bail!(
                "--resume: {} validated on {validated_on}, this run would validate on {validation_name}",
                out.display()
            );
        }
        truncate_log(&log_path, step)?;
        (net, adam, step, settings, estimated)
    } else {
        if ckpt.exists() {
            bail!(
                "{} already holds a run (checkpoint.safetensors); pass --resume to continue it or choose another --out",
                out.display()
            );
        }
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let net = CompletionNet::new(config.net_config()?, config.seed, par)?;
        let adam = Adam::new(adam_config, net.store().values().len())?;
        let settings = measure_normalisation(&mut reader, &train_set, config.model.input_points)?;
        std::fs::write(&log_path, b"")
            .with_context(|| format!("creating {}", log_path.display()))?;
        (net, adam, 0, settings, true)
    };
    // The best validation so far is the log's (truncated to the checkpoint on resume): a
    // validation after the checkpoint runs again and rewrites best.safetensors identically.
    let mut best = best_in_log(&log_path);
    // New runs train in the frame inference will use; a run begun before that resumes as it began.
    let frame = estimated.then_some(&settings);
    write_text_atomically(&out.join("config.toml"), &config.to_toml())?;

    let batch = config.batch;
    let steps_per_epoch = (train_set.len() / batch).max(1) as u64;
    let end = match (config.max_steps, config.epochs) {
        (0, e) => e * steps_per_epoch,
        (s, 0) => s,
        (s, e) => s.min(e * steps_per_epoch),
    };
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    let bar = if progress {
        ProgressBar::new(end)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(start);
    let (input_points, output_points) = (config.model.input_points, config.model.output_points);
    let save_to = |path: &Path,
                   net: &CompletionNet,
                   adam: &Adam,
                   step: u64,
                   best_emd: Option<f64>|
     -> anyhow::Result<()> {
        let mut meta = settings.to_metadata();
        if let Some(emd) = best_emd {
            meta.insert(BEST_VAL_EMD_KEY.to_string(), emd.to_string());
        }
        if estimated {
            meta.insert(
                completion::INPUT_FRAME_KEY.to_string(),
                completion::INPUT_FRAME_ESTIMATED.to_string(),
            );
        }
        meta.extend(HashMap::from([
            (STEP_KEY.to_string(), step.to_string()),
            (EPOCH_KEY.to_string(), (step / steps_per_epoch).to_string()),
            (
                POSITION_KEY.to_string(),
                (step % steps_per_epoch).to_string(),
            ),
            (CONFIG_KEY.to_string(), config.to_json()),
            (SAMPLES_KEY.to_string(), train_set.len().to_string()),
            (VALIDATION_DATA_KEY.to_string(), validation_name.clone()),
        ]));
        net.save_training(adam, path, Some(meta))
            .with_context(|| format!("writing {}", path.display()))
    };
    let save = |net: &CompletionNet, adam: &Adam, step: u64| save_to(&ckpt, net, adam, step, None);
    let mut last_validation = None;
    let mut order_epoch = u64::MAX;
    let mut order = Vec::new();
    for step in start..end {
        let epoch = step / steps_per_epoch;
        if epoch != order_epoch {
            order = epoch_order(&train_set, config.seed, epoch);
            order_epoch = epoch;
        }
        let first = (step % steps_per_epoch) as usize * batch;
        let indices: Vec<usize> = (first..first + batch)
            .map(|k| order[k % order.len()])
            .collect();
        let began = Instant::now();
        let augment = augmentation
            .as_ref()
            .map(|a| (a, step_seed(config.seed ^ AUGMENT_SALT, step)));
        let Batch { input, target, .. } = load_batch_augmented(
            &mut reader,
            &indices,
            input_points,
            output_points,
            frame,
            augment,
        )?;
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, step));
        adam.config.lr = schedule.lr_at(step);
        let losses = net.train_step(
            &mut adam,
            &loss,
            &input,
            &target,
            batch,
            input_points,
            output_points,
            &mut rng,
        );
        let losses = match losses {
            Ok(l) => l,
            Err(e) => {
                let layer = net.first_non_finite();
                bar.abandon();
                return Err(anyhow::Error::new(e).context(format!(
                    "step {} failed{}; stopped ({})",
                    step + 1,
                    layer
                        .map(|l| format!(" (non-finite parameter {l})"))
                        .unwrap_or_default(),
                    last_checkpoint(&ckpt)
                )));
            }
        };
        let broken = net.first_non_finite();
        if !losses.loss.is_finite() || broken.is_some() {
            bar.abandon();
            writeln!(
                log,
                "{}",
                json!({"step": step + 1, "loss": losses.loss, "error": "non-finite"})
            )
            .ok();
            bail!(
                "non-finite training at step {}: loss {}, first non-finite parameter {}; stopped without saving ({})",
                step + 1,
                losses.loss,
                broken.unwrap_or_else(|| "none (the loss itself)".into()),
                last_checkpoint(&ckpt)
            );
        }
        let samples_per_s = batch as f64 / began.elapsed().as_secs_f64().max(1e-9);
        let mut line = json!({
            "step": step + 1,
            "loss": losses.loss,
            "samples_per_s": samples_per_s,
            // Through the shortest decimal of the f32, so the log shows 0.0001, not 0.0001000000047.
            "lr": adam.config.lr.to_string().parse::<f64>().unwrap_or(f64::NAN),
            "epoch": epoch,
        });
        for (name, value) in &losses.terms {
            line[*name] = json!(value);
        }
        writeln!(log, "{line}").with_context(|| format!("writing {}", log_path.display()))?;
        bar.set_message(format!(
            "loss {:.5}  {samples_per_s:.1} samples/s",
            losses.loss
        ));
        bar.inc(1);
        let done = step + 1;
        let epoch_end = done % steps_per_epoch == 0;
        let interval = config.validation_interval > 0 && done % config.validation_interval == 0;
        if (epoch_end || interval) && !val_set.is_empty() {
            let (emd, cd) = validate(
                &mut net,
                val_reader.as_mut().unwrap_or(&mut reader),
                &val_set,
                config,
                frame,
            )?;
            writeln!(
                log,
                "{}",
                json!({"step": done, "val_emd": emd, "val_cd": cd})
            )
            .with_context(|| format!("writing {}", log_path.display()))?;
            bar.println(format!(
                "step {done}: validation EMD {emd:.5}, CD-L2 {cd:.6}"
            ));
            last_validation = Some((emd, cd));
            if best.is_none_or(|(_, b)| emd < b) {
                save_to(&best_ckpt, &net, &adam, done, Some(emd))?;
                best = Some((done, emd));
            }
        }
        if done % config.checkpoint_interval == 0 || done == end {
            save(&net, &adam, done)?;
        }
    }
    if start >= end && !ckpt.exists() {
        save(&net, &adam, start)?;
    }
    bar.finish();
    drop(log);
    eval::plot::write_loss_curve(&log_path, &out.join("loss.png"), &out.join("loss.md"))?;
    Ok(TrainOutcome {
        steps: end.max(start),
        epochs_done: end.max(start) / steps_per_epoch,
        checkpoint: ckpt,
        last_validation,
        best,
    })
}

/// The step and EMD of the lowest validation EMD in a run's log (the first on ties).
fn best_in_log(path: &Path) -> Option<(u64, f64)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut best: Option<(u64, f64)> = None;
    for v in text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
    {
        if let (Some(step), Some(emd)) = (v["step"].as_u64(), v["val_emd"].as_f64())
            && best.is_none_or(|(_, b)| emd < b)
        {
            best = Some((step, emd));
        }
    }
    best
}

fn last_checkpoint(ckpt: &Path) -> String {
    if ckpt.exists() {
        format!("the last checkpoint {} is intact", ckpt.display())
    } else {
        "no checkpoint had been written yet".into()
    }
}

/// Resamples each cloud of `indices` to the network's sizes: partial → `input_points`,
/// complete → `output_points` (FPS; the identity at the dataset's own size).
pub fn load_batch(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
    let batch = load_batch_in(reader, indices, input_points, output_points, None)?;
    Ok((batch.input, batch.target))
}

/// A batch of pairs, flat `[b][n][3]`, and per sample the map from the stored units to the
/// batch's frame (`None`: the stored frame).
pub struct Batch {
    pub input: Vec<f32>,
    pub target: Vec<f32>,
    pub frames: Vec<Option<UnitSphereNormalization>>,
}

impl Batch {
    /// Sample `b` of a flat `[b][n][3]` buffer, back in the stored (normalised) units.
    pub fn stored(&self, flat: &[f32], b: usize, n: usize) -> anyhow::Result<PointCloud> {
        let cloud = PointCloud::from_flat(&flat[b * n * 3..(b + 1) * n * 3])?;
        Ok(match &self.frames[b] {
            Some(frame) => frame.undo(&cloud),
            None => cloud,
        })
    }
}

/// The pairs `indices`, resampled to the network's sizes. `frame` `None`: as stored (each
/// pair in its complete cloud's normalisation, the paper's protocol). `Some(settings)`: each
/// pair moved by `settings.estimate` of its stored partial, the frame inference gives a
/// partial (the checkpoints with `completion.input_frame = estimated`).
pub fn load_batch_in(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
    frame: Option<&InferenceSettings>,
) -> anyhow::Result<Batch> {
    load_batch_augmented(reader, indices, input_points, output_points, frame, None)
}

/// [`load_batch_in`], each pair first moved by a draw of `augment` (the generator seeded by
/// its `u64`, drawn in batch order) in its stored units.
pub fn load_batch_augmented(
    reader: &mut DatasetReader,
    indices: &[usize],
    input_points: usize,
    output_points: usize,
    frame: Option<&InferenceSettings>,
    augment: Option<(&ViewAugmentation, u64)>,
) -> anyhow::Result<Batch> {
    let mut input = Vec::with_capacity(indices.len() * input_points * 3);
    let mut target = Vec::with_capacity(indices.len() * output_points * 3);
    let mut frames = Vec::with_capacity(indices.len());
    let mut augment = augment.map(|(a, seed)| (a, ChaCha8Rng::seed_from_u64(seed)));
    for &i in indices {
        let mut partial = reader.read_cloud(i, Half::Partial)?;
        let mut complete = reader.read_cloud(i, Half::Complete)?;
        if let Some((aug, rng)) = augment.as_mut() {
            let affine = aug
                .draw(rng)
                .stored_affine(&reader.samples()[i])
                .with_context(|| format!("augmenting sample {i}"))?;
            transform_flat(&affine, &mut partial);
            transform_flat(&affine, &mut complete);
        }
        let partial = PointCloud::from_flat(&partial)?;
        let complete = PointCloud::from_flat(&complete)?;
        // Estimated on the whole partial before resampling, as `complete_cloud` does.
        let normalisation = match frame {
            Some(settings) => Some(
                settings
                    .estimate(partial.points())
                    .with_context(|| format!("sample {i}: estimating its frame"))?,
            ),
            None => None,
        };
        for (cloud, n, buf) in [
            (partial, input_points, &mut input),
            (complete, output_points, &mut target),
        ] {
            let cloud = resample_to_count(&cloud, n, i as u64)
                .with_context(|| format!("resampling sample {i}"))?;
            let cloud = match &normalisation {
                Some(f) => f.apply(&cloud),
                None => cloud,
            };
            buf.extend(cloud.points().iter().flat_map(|p| p.coords.data.0[0]));
        }
        frames.push(normalisation);
    }
    Ok(Batch {
        input,
        target,
        frames,
    })
}

/// Mean EMD (unsquared, the paper's) and CD-L2 of the network on `samples`, normalised units.
fn validate(
    net: &mut CompletionNet,
    reader: &mut DatasetReader,
    samples: &[usize],
    config: &TrainConfig,
    frame: Option<&InferenceSettings>,
) -> anyhow::Result<(f64, f64)> {
    let auction = metrics::AuctionEmd::new(config.loss.epsilon)?;
    let (inp, outp) = (config.model.input_points, config.model.output_points);
    let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, u64::MAX));
    let (mut emd, mut cd) = (0.0, 0.0);
    for chunk in samples.chunks(config.batch) {
        let batch = load_batch_in(reader, chunk, inp, outp, frame)?;
        let pred = net.forward(&batch.input, chunk.len(), inp, Mode::Eval, &mut rng)?;
        for b in 0..chunk.len() {
            // Scored in the stored units whatever the frame, so runs compare.
            let p = batch.stored(pred, b, outp)?;
            let t = batch.stored(&batch.target, b, outp)?;
            emd += auction.solve(p.points(), t.points())?.cost;
            cd += metrics::chamfer::chamfer_distance(p.points(), t.points())?.l2();
        }
    }
    let n = samples.len() as f64;
    Ok((emd / n, cd / n))
}

/// Head-room on the estimated scale: the decoder's tanh keeps outputs in the unit cube, so
/// a pair whose partial under-states its object's size must still fit. With 1.25 on the
/// median ratio the complete cloud of a typical view fills about 0.8 of the unit ball.
const ESTIMATE_HEADROOM: f64 = 1.25;

/// Median of `values` (the mean of the middle two for an even count); `None` when empty.
fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// Measures, over up to [`NORMALISATION_SAMPLES`] training pairs spread over the split, the
/// ratio and offset of the complete cloud's normalisation to the partial's (see
/// `completion::InferenceSettings`): medians, not means, because a view that sees a sliver
/// of its object has a ratio of 4–12 against a typical 1.0–1.3 and would pull a mean (1.5 on
/// the procedural set) far from every ordinary view. The ratio carries
/// [`ESTIMATE_HEADROOM`].
fn measure_normalisation(
    reader: &mut DatasetReader,
    train_set: &[usize],
    input_points: usize,
) -> anyhow::Result<InferenceSettings> {
    let take = train_set.len().min(NORMALISATION_SAMPLES);
    let mut ratios = Vec::with_capacity(take);
    let mut offsets: [Vec<f64>; 3] = Default::default();
    for k in 0..take {
        let i = train_set[k * train_set.len() / take];
        let record = reader.samples()[i].clone();
        // Stored partial = (metres − center_c) / scale_c, so in units of the complete scale
        // the partial's own normalisation has scale s_p / scale_c and centre (c_p − c_c) / scale_c.
        let flat = reader.read_cloud(i, Half::Partial)?;
        let partial = PointCloud::from_flat(&flat)?;
        let fit = UnitSphereNormalization::fit(partial.points())
            .with_context(|| format!("sample {i} ({}): partial cloud", record.object))?;
        ratios.push(1.0 / fit.scale as f64);
        for (axis, o) in offsets.iter_mut().enumerate() {
            o.push(-(fit.center[axis] as f64) / fit.scale as f64);
        }
    }
    let ratio = median(ratios).context("no training pair to measure the normalisation on")?;
    let [x, y, z] = offsets.map(|o| median(o).unwrap_or(0.0));
    Ok(InferenceSettings {
        input_points,
        scale_ratio: (ESTIMATE_HEADROOM * ratio) as f32,
        center_offset: Vector3::new(x, y, z).cast::<f32>(),
    })
}

/// Keeps the log lines of steps `≤ step` (a resumed run replays the rest) and drops a torn
/// last line.
fn truncate_log(path: &Path, step: u64) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let kept: String = text
        .lines()
        .filter(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["step"].as_u64())
                .is_some_and(|s| s <= step)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    write_text_atomically(path, &kept)
}
