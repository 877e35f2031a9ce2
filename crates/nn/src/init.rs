//! Parameter initialisers, with PyTorch's definitions of fans and gains.
//!
//! Fans follow `torch.nn.init._calculate_fan_in_and_fan_out` for a weight shaped
//! `[out, in, k...]` (PyTorch's layout for `Linear` and `Conv1d`): `fan_in = in·Πk`,
//! `fan_out = out·Πk`. Initialisers that need fans reject shapes of fewer than two dimensions,
//! as PyTorch does.

use crate::error::{NnError, Result};
use rand::Rng;
use rand_distr::{Distribution, Normal, Uniform};

/// Which fan Kaiming initialisation scales by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FanMode {
    /// Preserve the forward pass's variance (`fan_in`, PyTorch's default).
    FanIn,
    /// Preserve the backward pass's variance (`fan_out`).
    FanOut,
}

/// The non-linearity a Kaiming gain is computed for (`torch.nn.init.calculate_gain`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Nonlinearity {
    /// Gain 1 (also right for sigmoid and for no activation).
    Linear,
    /// Gain √2.
    Relu,
    /// Gain √(2 / (1 + slope²)).
    LeakyRelu(f32),
    /// Gain 5/3.
    Tanh,
}

impl Nonlinearity {
    /// The gain `torch.nn.init.calculate_gain` returns.
    pub fn gain(self) -> f32 {
        match self {
            Nonlinearity::Linear => 1.0,
            Nonlinearity::Relu => std::f32::consts::SQRT_2,
            Nonlinearity::LeakyRelu(a) => (2.0 / (1.0 + a * a)).sqrt(),
            Nonlinearity::Tanh => 5.0 / 3.0,
        }
    }
}

/// How a parameter or buffer is filled when it is registered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// All zeros.
    Zeros,
    /// All ones.
    Ones,
    /// Every value the constant.
    Constant(f32),
    /// Gaussian `N(mean, std²)`.
    Normal {
        /// Mean.
        mean: f32,
        /// Standard deviation (≥ 0).
        std: f32,
    },
    /// Uniform on `[low, high)`.
    Uniform {
        /// Lower bound.
        low: f32,
        /// Upper bound (≥ `low`).
        high: f32,
    },
    /// Glorot uniform: `U(−b, b)`, `b = gain·√(6 / (fan_in + fan_out))`.
    XavierUniform {
        /// Gain (1 for linear layers).
        gain: f32,
    },
    /// Glorot normal: `N(0, σ²)`, `σ = gain·√(2 / (fan_in + fan_out))`.
    XavierNormal {
        /// Gain (1 for linear layers).
        gain: f32,
    },
    /// He uniform: `U(−b, b)`, `b = gain·√(3 / fan)`.
    KaimingUniform {
        /// Which fan.
        mode: FanMode,
        /// Which gain.
        nonlinearity: Nonlinearity,
    },
    /// He normal: `N(0, σ²)`, `σ = gain / √fan`.
    KaimingNormal {
        /// Which fan.
        mode: FanMode,
        /// Which gain.
        nonlinearity: Nonlinearity,
    },
    /// PyTorch's default for `Linear`/`Conv1d` weights, `kaiming_uniform_(a=√5)`, which is
    /// `U(−1/√fan_in, 1/√fan_in)`.
    TorchDefault,
}

/// `(fan_in, fan_out)` of a weight shaped `[out, in, k...]`.
pub fn fans(shape: &[usize]) -> Result<(usize, usize)> {
    if shape.len() < 2 {
        return Err(NnError::InvalidParameter {
            op: "init",
            name: "shape",
            message: format!("fan-based initialisation needs at least 2 dimensions, got {shape:?}"),
        });
    }
    let receptive: usize = shape[2..].iter().product();
    Ok((shape[1] * receptive, shape[0] * receptive))
}

fn positive_fan(fan: usize) -> Result<f32> {
    if fan == 0 {
        Err(NnError::InvalidParameter {
            op: "init",
            name: "shape",
            message: "a fan of zero has no defined scale".into(),
        })
    } else {
        Ok(fan as f32)
    }
}

fn fill_normal(out: &mut [f32], mean: f32, std: f32, rng: &mut impl Rng) -> Result<()> {
    if !(std >= 0.0 && std.is_finite() && mean.is_finite()) {
        return Err(NnError::InvalidParameter {
            op: "init",
            name: "std",
            message: format!("N({mean}, {std}²) needs a finite mean and a finite std ≥ 0"),
        });
    }
    let dist = Normal::new(mean, std).map_err(|e| NnError::InvalidParameter {
        op: "init",
        name: "std",
        message: format!("N({mean}, {std}²): {e}"),
    })?;
    out.iter_mut().for_each(|v| *v = dist.sample(rng));
    Ok(())
}

fn fill_uniform(out: &mut [f32], low: f32, high: f32, rng: &mut impl Rng) -> Result<()> {
    if !(low.is_finite() && high.is_finite() && low <= high) {
        return Err(NnError::InvalidParameter {
            op: "init",
            name: "bounds",
            message: format!("U({low}, {high}) needs finite low ≤ high"),
        });
    }
    if low == high {
        out.fill(low);
        return Ok(());
    }
    let dist = Uniform::new(low, high).map_err(|e| NnError::InvalidParameter {
        op: "init",
        name: "bounds",
        message: format!("U({low}, {high}): {e}"),
    })?;
    out.iter_mut().for_each(|v| *v = dist.sample(rng));
    Ok(())
}

impl Init {
    /// Fills `out` (a tensor of `shape`) from `rng`.
    pub fn fill(self, out: &mut [f32], shape: &[usize], rng: &mut impl Rng) -> Result<()> {
        match self {
            Init::Zeros => out.fill(0.0),
            Init::Ones => out.fill(1.0),
            Init::Constant(c) => out.fill(c),
            Init::Normal { mean, std } => fill_normal(out, mean, std, rng)?,
            Init::Uniform { low, high } => fill_uniform(out, low, high, rng)?,
            Init::XavierUniform { gain } => {
                let (fi, fo) = fans(shape)?;
                let b = gain * (6.0 / positive_fan(fi + fo)?).sqrt();
                fill_uniform(out, -b, b, rng)?;
            }
            Init::XavierNormal { gain } => {
                let (fi, fo) = fans(shape)?;
                let s = gain * (2.0 / positive_fan(fi + fo)?).sqrt();
                fill_normal(out, 0.0, s, rng)?;
            }
            Init::KaimingUniform { mode, nonlinearity } => {
                let fan = pick(mode, shape)?;
                let b = nonlinearity.gain() * (3.0 / fan).sqrt();
                fill_uniform(out, -b, b, rng)?;
            }
            Init::KaimingNormal { mode, nonlinearity } => {
                let fan = pick(mode, shape)?;
                fill_normal(out, 0.0, nonlinearity.gain() / fan.sqrt(), rng)?;
            }
            Init::TorchDefault => {
                let (fi, _) = fans(shape)?;
                let b = 1.0 / positive_fan(fi)?.sqrt();
                fill_uniform(out, -b, b, rng)?;
            }
        }
        Ok(())
    }
}

fn pick(mode: FanMode, shape: &[usize]) -> Result<f32> {
    let (fi, fo) = fans(shape)?;
    positive_fan(match mode {
        FanMode::FanIn => fi,
        FanMode::FanOut => fo,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn moments(v: &[f32]) -> (f64, f64, f32) {
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        let maxabs = v.iter().fold(0.0f32, |m, &x| m.max(x.abs()));
        (mean, var.sqrt(), maxabs)
    }

    fn sample(init: Init, shape: &[usize]) -> Vec<f32> {
        let n = shape.iter().product();
        let mut v = vec![0.0; n];
        init.fill(&mut v, shape, &mut ChaCha8Rng::seed_from_u64(7))
            .unwrap();
        v
    }

    #[test]
    fn fans_follow_pytorch_for_linear_and_conv_shapes() {
        assert_eq!(fans(&[256, 128]).unwrap(), (128, 256));
        assert_eq!(fans(&[64, 3, 1]).unwrap(), (3, 64));
        assert_eq!(fans(&[8, 4, 3, 3]).unwrap(), (36, 72));
        assert_err!(fans(&[5]), crate::NnError::InvalidParameter { .. });
    }

    #[test]
    fn distributions_have_the_documented_scale() {
        let shape = [400, 300];
        // σ of U(−b, b) is b/√3.
        let b = (6.0f64 / 700.0).sqrt();
        let (m, s, mx) = moments(&sample(Init::XavierUniform { gain: 1.0 }, &shape));
        assert!(m.abs() < 2e-3 && (s - b / 3f64.sqrt()).abs() < 0.01 * b && mx as f64 <= b);
        let (m, s, _) = moments(&sample(Init::XavierNormal { gain: 2.0 }, &shape));
        assert!(m.abs() < 2e-3 && (s - 2.0 * (2.0f64 / 700.0).sqrt()).abs() < 2e-3);
        let k = Init::KaimingNormal {
            mode: FanMode::FanIn,
            nonlinearity: Nonlinearity::Relu,
        };
        let (_, s, _) = moments(&sample(k, &shape));
        assert!((s - (2.0f64 / 300.0).sqrt()).abs() < 1e-3);
        let k = Init::KaimingUniform {
            mode: FanMode::FanOut,
            nonlinearity: Nonlinearity::Linear,
        };
        let (_, s, mx) = moments(&sample(k, &shape));
        assert!(
            (s - (1.0f64 / 400.0).sqrt()).abs() < 1e-3 && (mx as f64) <= (3.0f64 / 400.0).sqrt()
        );
        let (_, _, mx) = moments(&sample(Init::TorchDefault, &shape));
        assert!(mx as f64 <= 1.0 / 300f64.sqrt() && mx as f64 > 0.99 / 300f64.sqrt());
        let (m, s, _) = moments(&sample(
            Init::Normal {
                mean: 0.5,
                std: 0.02,
            },
            &shape,
        ));
        assert!((m - 0.5).abs() < 1e-3 && (s - 0.02).abs() < 1e-3);
        assert!(sample(Init::Constant(3.0), &[4]).iter().all(|&x| x == 3.0));
    }

    #[test]
    fn bad_settings_are_errors() {
        let mut v = vec![0.0; 4];
        let rng = &mut ChaCha8Rng::seed_from_u64(0);
        assert_err!(
            Init::Normal {
                mean: 0.0,
                std: -1.0
            }
            .fill(&mut v, &[4], rng),
            crate::NnError::InvalidParameter { .. }
        );
        assert_err!(
            Init::Uniform {
                low: 1.0,
                high: 0.0
            }
            .fill(&mut v, &[4], rng),
            crate::NnError::InvalidParameter { .. }
        );
        assert_err!(
            Init::XavierUniform { gain: 1.0 }.fill(&mut v, &[4], rng),
            crate::NnError::InvalidParameter { .. }
        );
        assert_err!(
            Init::TorchDefault.fill(&mut v, &[4, 0], rng),
            crate::NnError::InvalidParameter { .. }
        );
    }
}
