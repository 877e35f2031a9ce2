//! The training loop: a new or resumed run, its validations, checkpoints and log.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use dataset::reader::{DatasetReader, epoch_order};
use nn::{Adam, Mode, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use super::batch::{Batch, load_batch_augmented, load_batch_in};
use super::config::TrainConfig;
use super::error::TrainError;
use super::normalisation::measure_normalisation;
use super::{
    BEST_VAL_EMD_KEY, EPOCH_KEY, POSITION_KEY, Progress, SAMPLES_KEY, STEP_KEY, TRAIN_CONFIG_KEY,
    TrainOutcome, VALIDATION_DATA_KEY, best_path, checkpoint_path, estimate_memory, log_path,
};
use crate::{CompletionNet, InferenceSettings};

/// Salt of the augmentation generator, so its draws are unrelated to the step's own.
const AUGMENT_SALT: u64 = 0xA06_4E47;

fn step_seed(seed: u64, step: u64) -> u64 {
    // SplitMix64 of (seed, step): consecutive steps get unrelated generator streams.
    let mut z = seed ^ step.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Trains `config` on the dataset directory `data` into the run directory `out` (created),
/// or, with `resume`, continues the run there from its checkpoint, bit-identically to a run
/// that was never stopped. `validation_data`: validate on that dataset (spread over its
/// samples, up to `validation_samples`) instead of `data`'s test split.
///
/// Checks `config` ([`TrainConfig::validate`]) and its memory estimate against this machine
/// first. A resumed run must have the same configuration but for its length, the same number
/// of training samples and the same validation set. Runs `config.threads` workers.
pub fn train(
    config: &TrainConfig,
    data: &Path,
    validation_data: Option<&Path>,
    out: &Path,
    resume: bool,
    progress: &mut dyn Progress,
) -> Result<TrainOutcome, TrainError> {
    config.validate()?;
    let estimate = estimate_memory(config);
    progress.memory_estimate(&estimate);
    estimate.check_fits()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()
        .map_err(TrainError::ThreadPool)?;
    pool.install(|| train_in_pool(config, data, validation_data, out, resume, progress))
}

fn train_in_pool(
    config: &TrainConfig,
    data: &Path,
    validation_data: Option<&Path>,
    out: &Path,
    resume: bool,
    progress: &mut dyn Progress,
) -> Result<TrainOutcome, TrainError> {
    let par = Par::rayon(config.threads);
    let mut reader = DatasetReader::open(data).map_err(|source| TrainError::OpenDataset {
        path: data.to_path_buf(),
        source: Box::new(source),
    })?;
    let train_set = reader.split("train");
    if train_set.is_empty() {
        return Err(TrainError::NoTrainSamples {
            path: data.to_path_buf(),
        });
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
            let r = DatasetReader::open(dir).map_err(|source| TrainError::OpenValidation {
                path: dir.to_path_buf(),
                source: Box::new(source),
            })?;
            let n = r.samples().len();
            if n == 0 {
                return Err(TrainError::NoValidationSamples {
                    path: dir.to_path_buf(),
                });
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
            progress.note(&format!(
                "{canonical} of {} training pairs are in the object frame; they are augmented \
                 about their camera too, but inference sees camera-frame partials \
                 (build the dataset with camera-frame pairs)",
                train_set.len()
            ));
        }
    }
    let ckpt = checkpoint_path(out);
    let best_ckpt = best_path(out);
    let log_path = log_path(out);
    let adam_config = config.adam()?;
    let schedule = config.lr_schedule()?;
    let loss = config.loss()?;
    if out.is_dir() {
        // Figures and logs a killed run left half-written; a live run's are kept.
        cloud::io::remove_stale_temp_files(out).map_err(|source| TrainError::Clean {
            path: out.to_path_buf(),
            source: Box::new(source),
        })?;
    }
    let (mut net, mut adam, start, settings, estimated) = if resume {
        let (net, adam, meta) =
            CompletionNet::load_training(&ckpt, par, adam_config).map_err(|source| {
                TrainError::LoadCheckpoint {
                    path: ckpt.clone(),
                    source: Box::new(source),
                }
            })?;
        let key = |key| TrainError::CheckpointKey {
            path: ckpt.clone(),
            key,
        };
        let stored: TrainConfig = meta
            .get(TRAIN_CONFIG_KEY)
            .and_then(|j| serde_json::from_str(j).ok())
            .ok_or_else(|| key(TRAIN_CONFIG_KEY))?;
        if let Some(field) = stored.first_difference(config) {
            return Err(TrainError::ConfigChanged {
                run: out.to_path_buf(),
                field,
            });
        }
        let samples = meta.get(SAMPLES_KEY);
        if samples.map(String::as_str) != Some(train_set.len().to_string().as_str()) {
            return Err(TrainError::SamplesChanged {
                run: out.to_path_buf(),
                stored: samples.cloned(),
                data: data.to_path_buf(),
                now: train_set.len(),
            });
        }
        let step: u64 = meta
            .get(STEP_KEY)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| key(STEP_KEY))?;
        let settings = InferenceSettings::from_metadata(&meta, &ckpt)?;
        let estimated = crate::trained_in_estimated_frame(&meta);
        let validated_on = meta
            .get(VALIDATION_DATA_KEY)
            .map_or("test split", String::as_str);
        if validated_on != validation_name {
            return Err(TrainError::ValidationChanged {
                run: out.to_path_buf(),
                stored: validated_on.to_string(),
                now: validation_name,
            });
        }
        truncate_log(&log_path, step)?;
        (net, adam, step, settings, estimated)
    } else {
        if ckpt.exists() {
            return Err(TrainError::RunExists {
                run: out.to_path_buf(),
            });
        }
        std::fs::create_dir_all(out).map_err(|source| TrainError::CreateDir {
            path: out.to_path_buf(),
            source,
        })?;
        let net = CompletionNet::new(config.net_config()?, config.seed, par)?;
        let adam = Adam::new(adam_config, net.store().values().len())?;
        let settings = measure_normalisation(&mut reader, &train_set, config.model.input_points)?;
        std::fs::write(&log_path, b"").map_err(|source| TrainError::CreateLog {
            path: log_path.clone(),
            source,
        })?;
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
        .map_err(|source| TrainError::OpenLog {
            path: log_path.clone(),
            source,
        })?;
    let write_log = |source| TrainError::WriteLog {
        path: log_path.clone(),
        source,
    };
    progress.start(start, end);
    let (input_points, output_points) = (config.model.input_points, config.model.output_points);
    let save_to = |path: &Path,
                   net: &CompletionNet,
                   adam: &Adam,
                   step: u64,
                   best_emd: Option<f64>|
     -> Result<(), TrainError> {
        let mut meta = settings.to_metadata();
        if let Some(emd) = best_emd {
            meta.insert(BEST_VAL_EMD_KEY.to_string(), emd.to_string());
        }
        if estimated {
            meta.insert(
                crate::INPUT_FRAME_KEY.to_string(),
                crate::INPUT_FRAME_ESTIMATED.to_string(),
            );
        }
        meta.extend(HashMap::from([
            (STEP_KEY.to_string(), step.to_string()),
            (EPOCH_KEY.to_string(), (step / steps_per_epoch).to_string()),
            (
                POSITION_KEY.to_string(),
                (step % steps_per_epoch).to_string(),
            ),
            (TRAIN_CONFIG_KEY.to_string(), config.to_json()),
            (SAMPLES_KEY.to_string(), train_set.len().to_string()),
            (VALIDATION_DATA_KEY.to_string(), validation_name.clone()),
        ]));
        net.save_training(adam, path, Some(meta))
            .map_err(|source| TrainError::SaveCheckpoint {
                path: path.to_path_buf(),
                source: Box::new(source),
            })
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
            Err(source) => {
                let parameter = net.first_non_finite();
                progress.abandon();
                return Err(TrainError::StepFailed {
                    step: step + 1,
                    parameter,
                    checkpoint: last_checkpoint(&ckpt),
                    source: Box::new(source),
                });
            }
        };
        let broken = net.first_non_finite();
        if !losses.loss.is_finite() || broken.is_some() {
            progress.abandon();
            writeln!(
                log,
                "{}",
                json!({"step": step + 1, "loss": losses.loss, "error": "non-finite"})
            )
            .ok();
            return Err(TrainError::NonFinite {
                step: step + 1,
                loss: losses.loss,
                parameter: broken,
                checkpoint: last_checkpoint(&ckpt),
            });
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
        writeln!(log, "{line}").map_err(write_log)?;
        progress.step(step + 1, losses.loss, samples_per_s);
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
            .map_err(write_log)?;
            progress.validation(done, emd, cd);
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
    progress.finish();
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

/// Mean EMD (unsquared, the paper's) and CD-L2 of the network on `samples`, normalised units.
fn validate(
    net: &mut CompletionNet,
    reader: &mut DatasetReader,
    samples: &[usize],
    config: &TrainConfig,
    frame: Option<&InferenceSettings>,
) -> Result<(f64, f64), TrainError> {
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

/// Writes `text` to `path` through a temporary file and a rename.
fn write_text_atomically(path: &Path, text: &str) -> Result<(), TrainError> {
    cloud::io::write_file_atomically(path, |w| w.write_all(text.as_bytes())).map_err(|source| {
        TrainError::WriteFile {
            path: path.to_path_buf(),
            source: Box::new(source),
        }
    })
}

/// Keeps the log lines of steps `≤ step` (a resumed run replays the rest) and drops a torn
/// last line.
fn truncate_log(path: &Path, step: u64) -> Result<(), TrainError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_seeds_differ_between_steps_and_runs() {
        assert_ne!(step_seed(1, 0), step_seed(1, 1));
        assert_ne!(step_seed(1, 0), step_seed(2, 0));
        assert_eq!(step_seed(7, 3), step_seed(7, 3));
    }

    #[test]
    fn best_in_log_takes_the_first_lowest_validation() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("log.jsonl");
        std::fs::write(
            &log,
            "{\"step\":1,\"loss\":0.5}\n{\"step\":2,\"val_emd\":0.3,\"val_cd\":0.1}\n\
             {\"step\":4,\"val_emd\":0.2,\"val_cd\":0.1}\n{\"step\":6,\"val_emd\":0.2,\"val_cd\":0.1}\n",
        )
        .unwrap();
        assert_eq!(best_in_log(&log), Some((4, 0.2)));
        truncate_log(&log, 3).unwrap();
        assert_eq!(best_in_log(&log), Some((2, 0.3)));
        assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 2);
    }
}
