//! Adam with `torch.optim.Adam`'s semantics (not AdamW): optional L2 weight decay added to the
//! gradient, bias-corrected moments, and the update written in the same order of operations
//! as PyTorch's single-tensor CPU implementation:
//!
//! ```text
//! g ← g + λ·θ                      (if weight_decay λ ≠ 0)
//! m ← m + (1 − β₁)·(g − m)         (lerp)
//! v ← β₂·v + (1 − β₂)·g·g
//! θ ← θ − (lr / (1 − β₁ᵗ))·m / (√v / √(1 − β₂ᵗ) + ε)
//! ```
//!
//! The whole parameter store is one loop over one buffer; the state is two plain `Vec<f32>`s in
//! the store's layout and the step count, ready to be saved and restored.

use crate::error::{NnError, Result};
use crate::par::chunks3_mut;
use crate::params::ParamStore;
use faer::Par;

/// Adam's hyper-parameters (PyTorch's defaults except the learning rate, which has none there
/// either way worth copying: 1e-3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment.
    pub beta1: f32,
    /// Decay of the second moment.
    pub beta2: f32,
    /// Added to the denominator.
    pub eps: f32,
    /// L2 penalty added to the gradient (`torch.optim.Adam`'s `weight_decay`).
    pub weight_decay: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

impl AdamConfig {
    fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, message: String| {
            Err(NnError::InvalidParameter {
                op: "Adam",
                name,
                message,
            })
        };
        if !(self.lr >= 0.0 && self.lr.is_finite()) {
            return bad("lr", format!("must be finite and ≥ 0, got {}", self.lr));
        }
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return bad(name, format!("must be in [0, 1), got {b}"));
            }
        }
        if !(self.eps >= 0.0 && self.eps.is_finite()) {
            return bad("eps", format!("must be finite and ≥ 0, got {}", self.eps));
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return bad(
                "weight_decay",
                format!("must be finite and ≥ 0, got {}", self.weight_decay),
            );
        }
        Ok(())
    }
}

/// The optimiser and its state.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Hyper-parameters; `lr` may be changed between steps (learning-rate schedules).
    pub config: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    step: u64,
}

/// Values per parallel chunk of the update loop.
const CHUNK: usize = 1 << 14;

impl Adam {
    /// Fresh state (zero moments, step 0) for a store of `num_params` values.
    pub fn new(config: AdamConfig, num_params: usize) -> Result<Self> {
        config.validate()?;
        Ok(Adam {
            config,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
            step: 0,
        })
    }

    /// Restores saved state: first and second moments in the store's layout, and steps taken.
    pub fn from_state(config: AdamConfig, m: Vec<f32>, v: Vec<f32>, step: u64) -> Result<Self> {
        config.validate()?;
        if m.len() != v.len() {
            return Err(NnError::StateMismatch {
                state: m.len(),
                params: v.len(),
            });
        }
        Ok(Adam { config, m, v, step })
    }

    /// First moments.
    pub fn exp_avg(&self) -> &[f32] {
        &self.m
    }
    /// Second moments.
    pub fn exp_avg_sq(&self) -> &[f32] {
        &self.v
    }
    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// One update of every parameter in `store` from its accumulated gradient (the gradients
    /// are left as they are; zero them before the next backward pass).
    pub fn step(&mut self, store: &mut ParamStore, par: Par) -> Result<()> {
        self.config.validate()?;
        if self.m.len() != store.num_params() {
            return Err(NnError::StateMismatch {
                state: self.m.len(),
                params: store.num_params(),
            });
        }
        self.step += 1;
        let c = self.config;
        let t = self.step as f64;
        // Bias corrections in f64 as PyTorch computes them (Python floats), then used as f32.
        let bc1 = 1.0 - (c.beta1 as f64).powf(t);
        let bc2_sqrt = (1.0 - (c.beta2 as f64).powf(t)).sqrt();
        let step_size = (c.lr as f64 / bc1) as f32;
        let bc2_sqrt = bc2_sqrt as f32;
        let (one_m_b1, one_m_b2) = (1.0 - c.beta1, 1.0 - c.beta2);
        let parts = store.parts_mut();
        let (values, grads) = (parts.values, &*parts.grads);
        chunks3_mut(
            par,
            values,
            CHUNK,
            &mut self.m,
            CHUNK,
            &mut self.v,
            CHUNK,
            |i, p, m, v| {
                let g0 = &grads[i * CHUNK..];
                for (((p, m), v), &g) in p.iter_mut().zip(m).zip(v).zip(g0) {
                    let g = if c.weight_decay != 0.0 {
                        g + c.weight_decay * *p
                    } else {
                        g
                    };
                    *m += one_m_b1 * (g - *m);
                    *v = *v * c.beta2 + one_m_b2 * g * g;
                    let denom = v.sqrt() / bc2_sqrt + c.eps;
                    *p += -step_size * *m / denom;
                }
            },
        );
        Ok(())
    }
}
