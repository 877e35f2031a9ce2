//! The training configuration file (`configs/*.toml`) and the overrides (a driver's flags)
//! applied to it.
//!
//! Every field is required (no hidden defaults), so a config file documents its whole run; the
//! one exception is the learning-rate schedule, absent from configurations written before it
//! existed, which then means what they meant: a constant rate. The
//! resolved configuration (file plus flags) is written to `RUN/config.toml` and into each
//! checkpoint, and `--resume` refuses a run whose resolved configuration differs in any field
//! but the run length (`max_steps`, `epochs`), naming the field.

use std::path::Path;

use dataset::augment::ViewAugmentation;
use serde::{Deserialize, Serialize};

use super::error::{ConfigError, TrainError};
use crate::{
    Architecture, DecoderConfig, EncoderKind, EncoderWidths, Loss, ModelConfig, NetConfig, SeedKind,
};

/// A whole training run's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Seeds parameter initialisation, data order, decoder seeds and dropout.
    pub seed: u64,
    /// Worker threads (results do not depend on it).
    pub threads: usize,
    /// Clouds per step (the paper: 16).
    pub batch: usize,
    /// Stop after this many steps (0: no step limit).
    pub max_steps: u64,
    /// Stop after this many epochs (0: no epoch limit); at least one limit must be set.
    pub epochs: u64,
    /// Validate every this many steps, and at the end of every epoch (0: epochs only).
    pub validation_interval: u64,
    /// Test samples a validation uses, the first ones in manifest order (0: all).
    pub validation_samples: usize,
    /// Write the training checkpoint every this many steps (and at the end).
    pub checkpoint_interval: u64,
    /// `[model]`: the network.
    pub model: ModelSection,
    /// `[optimizer]`: Adam and the learning-rate schedule.
    pub optimizer: OptimizerSection,
    /// `[loss]`: the minimised loss.
    pub loss: LossSection,
    /// Training-time view augmentation ([`dataset::augment`]); absent: none, as in
    /// configurations written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub augment: Option<AugmentSection>,
}

/// `[augment]`: random transforms of each training pair that keep it a camera's view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentSection {
    /// Each camera axis scaled by a factor log-uniform in `[1/s, s]` (1: none).
    pub axis_scale: f32,
    /// Probability of mirroring across the plane of the viewing ray and the image's vertical.
    pub mirror_probability: f32,
    /// Roll about the viewing ray, uniform in `[-r, r]` radians.
    pub roll_rad: f32,
}

/// The network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// `transsc` (and the baselines the build knows).
    pub architecture: String,
    /// `mlp`, `tmlp` (and the encoders the build knows).
    pub encoder: String,
    /// `flat`, `spatial`, `gauss`, `zero`.
    pub seeds: String,
    /// Decoder surfaces (the paper: 16).
    pub surfaces: usize,
    /// Points of the partial cloud fed to the network (FPS from the dataset's clouds).
    pub input_points: usize,
    /// Points of the completion; the ground truth is FPS-sampled to this count for the loss.
    pub output_points: usize,
    /// Point-wise encoder widths before the latent layer (the paper: [64, 128]).
    pub encoder_widths: Vec<usize>,
    /// Latent width (the paper: 1024).
    pub latent: usize,
    /// TMLP attention heads (the paper: 8).
    pub heads: usize,
    /// TMLP feed-forward width.
    pub feed_forward: usize,
    /// TMLP dropout.
    pub dropout: f32,
    /// Hidden widths of each surface MLP (the paper: [1026, 513, 256]).
    pub decoder_widths: [usize; 3],
    /// CMLP point-wise widths (default: PF-Net's 64-128-256-512-1024; the last four are
    /// max-pooled and concatenated into the latent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cmlp_widths: Option<Vec<usize>>,
    /// MSF point-wise widths (default: 64-128-256-1024; the last three fused into 1408).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub msf_widths: Option<Vec<usize>>,
}

/// Adam.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSection {
    /// Learning rate (the cosine schedule's first).
    pub lr: f32,
    /// First-moment decay, in [0, 1).
    pub beta1: f32,
    /// Second-moment decay, in [0, 1).
    pub beta2: f32,
    /// Denominator guard, ≥ 0.
    pub eps: f32,
    /// Decoupled weight decay, ≥ 0.
    pub weight_decay: f32,
    /// Learning-rate schedule: absent or `"constant"` (`lr` at every step), or `"cosine"`:
    /// half a cosine from `lr` at step 0 down to `lr_min` at step `decay_steps`, then `lr_min`.
    /// Optional so that configurations stored before it existed still read (and resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<String>,
    /// The cosine's length in steps (required by `cosine`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decay_steps: Option<u64>,
    /// The cosine's final rate (required by `cosine`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr_min: Option<f32>,
}

/// The learning rate of each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LrSchedule {
    /// The same rate at every step.
    Constant {
        /// The rate.
        lr: f32,
    },
    /// Half a cosine from `lr` at step 0 down to `lr_min` at step `decay_steps`, then `lr_min`.
    Cosine {
        /// The first rate.
        lr: f32,
        /// The final rate.
        lr_min: f32,
        /// The cosine's length in steps (≥ 1).
        decay_steps: u64,
    },
}

impl LrSchedule {
    /// The rate of step `step` (0-based): a pure function of the step, so a resumed run
    /// follows the same schedule.
    pub fn lr_at(&self, step: u64) -> f32 {
        match *self {
            LrSchedule::Constant { lr } => lr,
            LrSchedule::Cosine {
                lr,
                lr_min,
                decay_steps,
            } => {
                let t = step.min(decay_steps) as f64 / decay_steps as f64;
                let (lr, lr_min) = (f64::from(lr), f64::from(lr_min));
                (lr_min + 0.5 * (lr - lr_min) * (1.0 + (std::f64::consts::PI * t).cos())) as f32
            }
        }
    }
}

/// Why a run of `steps` steps in all does not end a cosine schedule where it was meant to
/// end, or `None` when it does (or the rate is constant, or `steps` is 0: epochs decide). The
/// schedule is not rescaled: a run's schedule is part of it, and resuming with a longer
/// `max_steps` must continue it.
pub fn schedule_warning(schedule: &LrSchedule, steps: u64) -> Option<ScheduleWarning> {
    let LrSchedule::Cosine {
        lr_min,
        decay_steps,
        ..
    } = *schedule
    else {
        return None;
    };
    // `max_steps = 0` leaves the length to `epochs`: nothing to compare.
    if steps == 0 || steps == decay_steps {
        return None;
    }
    Some(ScheduleWarning {
        steps,
        decay_steps,
        lr_min,
        last_lr: schedule.lr_at(steps - 1),
    })
}

/// A run length that ends a cosine schedule before or after its decay
/// ([`schedule_warning`]). `Display` calls the length `max_steps`; a front end whose
/// users set it otherwise names it with [`ScheduleWarning::describe`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduleWarning {
    /// The run's steps in all.
    pub steps: u64,
    /// The schedule's decay steps.
    pub decay_steps: u64,
    /// The rate the schedule decays to.
    pub lr_min: f32,
    /// The rate of the run's last step.
    pub last_lr: f32,
}

impl ScheduleWarning {
    /// The warning, with the run length called `steps_name` (`max_steps`, a flag, ...).
    pub fn describe(&self, steps_name: &str) -> String {
        let ScheduleWarning {
            steps,
            decay_steps,
            lr_min,
            last_lr,
        } = *self;
        if steps < decay_steps {
            format!(
                "{steps_name} {steps} stops the cosine schedule at {:.0} % of its {decay_steps} \
                 decay steps: the last step runs at learning rate {last_lr:.3e}, not lr_min \
                 {lr_min:.1e} (set optimizer.decay_steps = {steps} in the config to decay fully)",
                100.0 * steps as f64 / decay_steps as f64,
            )
        } else {
            format!(
                "{steps_name} {steps} runs {} steps past the cosine schedule's {decay_steps} \
                 decay steps, at lr_min {lr_min:.1e} (set optimizer.decay_steps = {steps} to \
                 spread the decay over the run)",
                steps - decay_steps
            )
        }
    }
}

impl std::fmt::Display for ScheduleWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe("max_steps"))
    }
}

/// The minimised loss.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossSection {
    /// `emd` (the paper's: mean unsquared matched distance), `emd_squared`, `chamfer` (CD-L2).
    pub kind: String,
    /// Auction accuracy in normalised units (EMD kinds).
    pub epsilon: f32,
}

/// Values that override the file's (a driver's flags); `None` keeps the file's.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `model.architecture`; a baseline also switches the encoder to its own PointNet unless
    /// `encoder` is given too.
    pub model: Option<String>,
    /// `model.encoder`.
    pub encoder: Option<String>,
    /// `model.seeds`.
    pub seeds: Option<String>,
    /// `model.surfaces`.
    pub surfaces: Option<usize>,
    /// `max_steps`.
    pub max_steps: Option<u64>,
}

impl TrainConfig {
    /// Reads and checks the TOML file `path`, as written (see [`TrainConfig::load`]).
    pub fn from_toml_file(path: &Path) -> Result<Self, TrainError> {
        Self::load(path, &Overrides::default())
    }

    /// Reads the TOML file `path`, applies `overrides`, then checks every field.
    pub fn load(path: &Path, overrides: &Overrides) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|source| TrainError::ReadConfig {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config: TrainConfig =
            toml::from_str(&text).map_err(|source| TrainError::ParseConfig {
                path: path.to_path_buf(),
                source: Box::new(source),
            })?;
        if let Some(m) = &overrides.model {
            config.model.architecture = m.clone();
            // The baselines come with their own PointNet encoder: `--model msn` on a TMLP
            // config means "MSN", not an error, unless an encoder is also asked for.
            if overrides.encoder.is_none()
                && m.parse::<Architecture>()
                    .is_ok_and(|a| a != Architecture::TransSc)
            {
                config.model.encoder = EncoderKind::PointNet.name().to_string();
            }
        }
        if let Some(e) = &overrides.encoder {
            config.model.encoder = e.clone();
        }
        if let Some(s) = &overrides.seeds {
            config.model.seeds = s.clone();
        }
        if let Some(n) = overrides.surfaces {
            config.model.surfaces = n;
        }
        if let Some(n) = overrides.max_steps {
            config.max_steps = n;
        }
        config.validate().map_err(|source| TrainError::Config {
            path: path.to_path_buf(),
            source: Box::new(source),
        })?;
        Ok(config)
    }

    /// Checks every field: the counts, the sizes against their limits
    /// ([`check_sizes`](super::check_sizes)), and that each section builds.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.batch == 0 {
            return Err(ConfigError::invalid("batch", "`batch` must be at least 1"));
        }
        if self.threads == 0 {
            return Err(ConfigError::invalid(
                "threads",
                "`threads` must be at least 1",
            ));
        }
        if self.max_steps == 0 && self.epochs == 0 {
            return Err(ConfigError::invalid(
                "max_steps",
                "set `max_steps` or `epochs` (both are 0: the run would never end)",
            ));
        }
        if self.checkpoint_interval == 0 {
            return Err(ConfigError::invalid(
                "checkpoint_interval",
                "`checkpoint_interval` must be at least 1",
            ));
        }
        super::limits::check_sizes(self)?;
        self.net_config()?;
        self.loss()?;
        self.adam()?;
        self.lr_schedule()?;
        self.augmentation()?;
        Ok(())
    }

    /// The `[augment]` section as the dataset crate's augmentation (none when absent).
    pub fn augmentation(&self) -> Result<Option<ViewAugmentation>, ConfigError> {
        let Some(a) = &self.augment else {
            return Ok(None);
        };
        let aug = ViewAugmentation {
            axis_scale: a.axis_scale,
            mirror_probability: a.mirror_probability,
            roll_rad: a.roll_rad,
        };
        aug.validate().map_err(ConfigError::Augment)?;
        Ok(Some(aug))
    }

    /// The network the `[model]` section describes.
    pub fn net_config(&self) -> Result<NetConfig, ConfigError> {
        let m = &self.model;
        let field = |field| move |source| ConfigError::Model { field, source };
        let architecture: Architecture = m
            .architecture
            .parse()
            .map_err(field("model.architecture"))?;
        let encoder: EncoderKind = m.encoder.parse().map_err(field("model.encoder"))?;
        let seed: SeedKind = m.seeds.parse().map_err(field("model.seeds"))?;
        if m.input_points == 0 {
            return Err(ConfigError::invalid(
                "model.input_points",
                "`model.input_points` must be at least 1",
            ));
        }
        let decoder = DecoderConfig {
            surfaces: m.surfaces,
            seed,
            widths: m.decoder_widths,
            output_points: m.output_points,
        };
        decoder.points_per_surface().map_err(field("model"))?;
        let paper = EncoderWidths::paper();
        Ok(NetConfig::new(
            architecture,
            ModelConfig {
                encoder,
                encoder_widths: EncoderWidths {
                    point: m.encoder_widths.clone(),
                    latent: m.latent,
                    heads: m.heads,
                    feed_forward: m.feed_forward,
                    dropout: m.dropout,
                    cmlp: m.cmlp_widths.clone().unwrap_or(paper.cmlp),
                    msf: m.msf_widths.clone().unwrap_or(paper.msf),
                },
                decoder,
            },
        ))
    }

    /// The `[loss]` section as a loss.
    pub fn loss(&self) -> Result<Loss, ConfigError> {
        let auction = || metrics::AuctionEmd::new(self.loss.epsilon).map_err(ConfigError::Epsilon);
        Ok(match self.loss.kind.as_str() {
            "emd" => Loss::Emd(auction()?),
            "emd_squared" => Loss::EmdSquared(auction()?),
            "chamfer" => Loss::ChamferL2,
            other => {
                return Err(ConfigError::invalid(
                    "loss.kind",
                    format!("`loss.kind` is {other:?}; expected one of emd, emd_squared, chamfer"),
                ));
            }
        })
    }

    /// The `[optimizer]` section as Adam's settings.
    pub fn adam(&self) -> Result<nn::AdamConfig, ConfigError> {
        let o = &self.optimizer;
        let ok = o.lr.is_finite()
            && o.lr > 0.0
            && (0.0..1.0).contains(&o.beta1)
            && (0.0..1.0).contains(&o.beta2)
            && o.eps.is_finite()
            && o.eps >= 0.0
            && o.weight_decay.is_finite()
            && o.weight_decay >= 0.0;
        if !ok {
            return Err(ConfigError::invalid(
                "optimizer",
                "`optimizer`: need lr > 0, betas in [0, 1), eps ≥ 0, weight_decay ≥ 0",
            ));
        }
        Ok(nn::AdamConfig {
            lr: o.lr,
            beta1: o.beta1,
            beta2: o.beta2,
            eps: o.eps,
            weight_decay: o.weight_decay,
        })
    }

    /// The `[optimizer]` section's learning-rate schedule.
    pub fn lr_schedule(&self) -> Result<LrSchedule, ConfigError> {
        let o = &self.optimizer;
        match o.schedule.as_deref() {
            None | Some("constant") => {
                if o.decay_steps.is_some() || o.lr_min.is_some() {
                    return Err(ConfigError::invalid(
                        "optimizer.schedule",
                        "`optimizer.decay_steps` and `optimizer.lr_min` belong to `schedule = \"cosine\"`; \
                         the schedule is constant",
                    ));
                }
                Ok(LrSchedule::Constant { lr: o.lr })
            }
            Some("cosine") => {
                let Some(decay_steps) = o.decay_steps.filter(|&n| n > 0) else {
                    return Err(ConfigError::invalid(
                        "optimizer.decay_steps",
                        "`optimizer.schedule = \"cosine\"` needs `decay_steps` ≥ 1",
                    ));
                };
                let Some(lr_min) = o
                    .lr_min
                    .filter(|v| v.is_finite() && *v >= 0.0 && *v <= o.lr)
                else {
                    return Err(ConfigError::invalid(
                        "optimizer.lr_min",
                        "`optimizer.schedule = \"cosine\"` needs `lr_min` in [0, lr]",
                    ));
                };
                Ok(LrSchedule::Cosine {
                    lr: o.lr,
                    lr_min,
                    decay_steps,
                })
            }
            Some(other) => Err(ConfigError::invalid(
                "optimizer.schedule",
                format!("`optimizer.schedule` is {other:?}; expected \"constant\" or \"cosine\""),
            )),
        }
    }

    /// As TOML, for `RUN/config.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// As JSON, for checkpoint metadata.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The first field (dotted path) where `self` and `other` differ, ignoring the run length
    /// (`max_steps`, `epochs`): what `--resume` checks.
    pub fn first_difference(&self, other: &TrainConfig) -> Option<String> {
        let mut a = serde_json::to_value(self).ok()?;
        let mut b = serde_json::to_value(other).ok()?;
        for v in [&mut a, &mut b] {
            if let Some(o) = v.as_object_mut() {
                o.remove("max_steps");
                o.remove("epochs");
            }
        }
        first_diff("", &a, &b)
    }
}

fn first_diff(prefix: &str, a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    match (a.as_object(), b.as_object()) {
        (Some(x), Some(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => first_diff(&path, u, v),
                    (u, v) => Some(format!("{path} ({u:?} vs {v:?})")),
                }
            })
        }
        _ => (a != b).then(|| format!("{prefix} ({a} vs {b})")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> TrainConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tiny.toml");
        TrainConfig::load(&path, &Overrides::default()).unwrap()
    }

    #[test]
    fn every_shipped_config_parses_and_builds_its_network() {
        for name in ["paper", "cpu", "tiny"] {
            let path =
                Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"));
            let c = TrainConfig::load(&path, &Overrides::default()).unwrap();
            c.net_config().unwrap();
        }
    }

    #[test]
    fn paper_config_is_the_papers_setup() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let c = TrainConfig::load(&path, &Overrides::default()).unwrap();
        assert_eq!(
            (c.batch, c.optimizer.lr, c.loss.kind.as_str()),
            (16, 1e-4, "emd")
        );
        let net = c.net_config().unwrap();
        assert_eq!(
            net.model,
            ModelConfig::paper(EncoderKind::Tmlp, SeedKind::Flat),
            "paper.toml must build ModelConfig::paper"
        );
    }

    #[test]
    fn first_difference_names_the_field_and_ignores_the_run_length() {
        let a = tiny();
        let mut b = a.clone();
        b.max_steps += 10;
        b.epochs += 1;
        assert_eq!(a.first_difference(&b), None);
        b.model.surfaces = 4;
        assert_eq!(a.first_difference(&b).unwrap(), "model.surfaces (2 vs 4)");
        let mut c = a.clone();
        c.optimizer.beta2 = 0.5;
        assert!(
            a.first_difference(&c)
                .unwrap()
                .starts_with("optimizer.beta2")
        );
    }

    #[test]
    fn overrides_replace_the_file_values() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tiny.toml");
        let o = Overrides {
            seeds: Some("spatial".into()),
            surfaces: Some(4),
            max_steps: Some(9),
            ..Overrides::default()
        };
        let c = TrainConfig::load(&path, &o).unwrap();
        assert_eq!(
            (c.model.seeds.as_str(), c.model.surfaces, c.max_steps),
            ("spatial", 4, 9)
        );
        let net = c.net_config().unwrap();
        assert_eq!(net.model.decoder.seed, SeedKind::Spatial);
    }

    #[test]
    fn schedule_warning_speaks_only_when_the_run_and_the_cosine_disagree() {
        let cosine = LrSchedule::Cosine {
            lr: 1e-3,
            lr_min: 1e-4,
            decay_steps: 4,
        };
        assert_eq!(schedule_warning(&cosine, 4), None);
        assert_eq!(schedule_warning(&cosine, 0), None);
        assert_eq!(
            schedule_warning(&LrSchedule::Constant { lr: 1e-3 }, 3),
            None
        );
        let short = schedule_warning(&cosine, 3).unwrap().to_string();
        assert!(
            short.starts_with("max_steps 3 stops the cosine schedule at 75 % of its 4"),
            "{short}"
        );
        let long = schedule_warning(&cosine, 6).unwrap();
        assert!(long.to_string().contains("runs 2 steps past"), "{long}");
        assert!(
            long.describe("--max-steps")
                .starts_with("--max-steps 6 runs")
        );
    }

    #[test]
    fn a_bad_field_is_named_with_the_file() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tiny.toml");
        let o = Overrides {
            encoder: Some("no-such-encoder".into()),
            ..Overrides::default()
        };
        let e = TrainConfig::load(&path, &o).unwrap_err();
        let TrainError::Config { source, .. } = &e else {
            panic!("{e:?}")
        };
        assert!(
            matches!(
                **source,
                ConfigError::Model {
                    field: "model.encoder",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains("tiny.toml"), "{e}");
    }
}
