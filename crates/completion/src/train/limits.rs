//! Bounds on a training configuration's sizes, and what a run of it will need in memory.
//!
//! A config with `input_points = 100000000` used to be killed by the kernel at 23.6 GB with no
//! word; now each size has a limit well above any run the paper or this project makes, the
//! error names the field, its value and the limit, and `train` prints its estimate before the
//! first step (through [`Progress::memory_estimate`](super::Progress::memory_estimate)) and
//! refuses a run estimated above the machine's memory.

use std::fmt;

use super::config::TrainConfig;
use super::error::{ConfigError, TrainError};

/// The most worker threads a run starts (`threads`): far above any core count this runs on,
/// far below what exhausts a process's threads.
pub const MAX_THREADS: usize = 256;

/// (field, value, limit) of every size a config sets.
fn sizes(c: &TrainConfig) -> Vec<(String, usize, usize)> {
    let m = &c.model;
    let mut sizes = vec![
        ("batch".to_string(), c.batch, 4096),
        ("threads".to_string(), c.threads, MAX_THREADS),
        ("model.input_points".to_string(), m.input_points, 65_536),
        ("model.output_points".to_string(), m.output_points, 65_536),
        ("model.surfaces".to_string(), m.surfaces, 1024),
        ("model.latent".to_string(), m.latent, 16_384),
        ("model.heads".to_string(), m.heads, 256),
        ("model.feed_forward".to_string(), m.feed_forward, 16_384),
    ];
    let lists = [
        ("model.encoder_widths", m.encoder_widths.clone()),
        ("model.decoder_widths", m.decoder_widths.to_vec()),
        (
            "model.cmlp_widths",
            m.cmlp_widths.clone().unwrap_or_default(),
        ),
        ("model.msf_widths", m.msf_widths.clone().unwrap_or_default()),
    ];
    for (field, widths) in lists {
        for (i, w) in widths.into_iter().enumerate() {
            sizes.push((format!("{field}[{i}]"), w, 16_384));
        }
    }
    sizes
}

/// Errors on the first size above its limit, naming the field, its value and the limit.
pub fn check_sizes(c: &TrainConfig) -> Result<(), ConfigError> {
    for (field, value, limit) in sizes(c) {
        if value > limit {
            return Err(ConfigError::TooLarge {
                field,
                value,
                limit,
            });
        }
    }
    Ok(())
}

/// A rough upper estimate of a run's memory, in bytes, by part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// Parameters, their gradients and Adam's two moments.
    pub parameters: f64,
    /// Every layer's activations and their gradients for one batch.
    pub activations: f64,
    /// The EMD loss's cost matrices (one `N × N` per cloud).
    pub loss: f64,
}

impl MemoryEstimate {
    /// The sum of the parts, in bytes.
    pub fn total(&self) -> f64 {
        self.parameters + self.activations + self.loss
    }

    /// Errors when [`MemoryEstimate::total`] is above this machine's memory (when that is
    /// known: [`machine_memory`]).
    pub fn check_fits(&self) -> Result<(), TrainError> {
        match machine_memory() {
            Some(have) if self.total() > have => Err(TrainError::OutOfMemory {
                need: self.total(),
                have,
            }),
            _ => Ok(()),
        }
    }
}

/// `total (parameters with Adam …, activations …, EMD …)`, each in GiB.
impl fmt::Display for MemoryEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} (parameters with Adam {}, activations {}, EMD {})",
            gib(self.total()),
            gib(self.parameters),
            gib(self.activations),
            gib(self.loss)
        )
    }
}

/// The estimate for `c`; it counts dense layers only, so it is a floor for the weights and an
/// over-count for the activations, which are what grow with points and batch.
pub fn estimate_memory(c: &TrainConfig) -> MemoryEstimate {
    let m = &c.model;
    let f = |v: usize| v as f64;
    let (batch, n_in, n_out) = (f(c.batch), f(m.input_points), f(m.output_points));
    let encoder: Vec<f64> = m
        .encoder_widths
        .iter()
        .copied()
        .chain([m.latent])
        .map(f)
        .collect();
    let mut params = 0.0;
    let mut width_in = 3.0;
    for &w in &encoder {
        params += width_in * w;
        width_in = w;
    }
    params += 4.0 * f(m.latent) * f(m.latent) + 2.0 * f(m.latent) * f(m.feed_forward);
    let seed_dim = 2.0;
    let d = m.decoder_widths.map(f);
    params +=
        f(m.surfaces) * ((f(m.latent) + seed_dim) * d[0] + d[0] * d[1] + d[1] * d[2] + d[2] * 3.0);
    let encoder_act: f64 = encoder.iter().sum::<f64>() + f(m.feed_forward);
    let decoder_act = f(m.latent) + seed_dim + d.iter().sum::<f64>() + 3.0;
    // Forward values, their gradients and the normalisation/activation copies: three each.
    let activations = 3.0 * 4.0 * batch * (n_in * encoder_act + n_out * decoder_act);
    let emd = matches!(c.loss.kind.as_str(), "emd" | "emd_squared");
    MemoryEstimate {
        parameters: 4.0 * 4.0 * params,
        activations,
        loss: if emd {
            4.0 * batch * n_out * n_out
        } else {
            0.0
        },
    }
}

/// This machine's memory in bytes (Linux `/proc/meminfo`), if known.
pub fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// `bytes` as GiB with two decimals.
pub(crate) fn gib(bytes: f64) -> String {
    format!("{:.2} GiB", bytes / f64::from(1u32 << 30))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> TrainConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/cpu.toml");
        TrainConfig::load(&path, &Default::default()).unwrap()
    }

    #[test]
    fn oversized_fields_are_named_with_value_and_limit() {
        let mut c = config();
        check_sizes(&c).unwrap();
        c.model.input_points = 100_000_000;
        let e = check_sizes(&c).unwrap_err().to_string();
        assert!(
            e.contains("`model.input_points` = 100000000") && e.contains("at most 65536"),
            "{e}"
        );
        let mut c = config();
        c.model.decoder_widths[1] = 1 << 20;
        let e = check_sizes(&c).unwrap_err().to_string();
        assert!(e.contains("`model.decoder_widths[1]`"), "{e}");
    }

    #[test]
    fn the_estimate_grows_as_the_sizes_do() {
        let c = config();
        let base = estimate_memory(&c);
        // The EMD's cost matrices, by hand: batch × N² float32.
        let n = c.model.output_points as f64;
        if c.loss.kind.starts_with("emd") {
            assert_eq!(base.loss, 4.0 * c.batch as f64 * n * n);
        }
        let mut twice = c.clone();
        twice.batch *= 2;
        let e = estimate_memory(&twice);
        assert!((e.activations / base.activations - 2.0).abs() < 1e-9);
        assert_eq!(e.parameters, base.parameters);
        let mut huge = c.clone();
        huge.model.input_points = 65_536;
        huge.batch = 4096;
        assert!(estimate_memory(&huge).total() > 64.0 * f64::from(1u32 << 30));
    }
}
