//! Adam against a scalar textbook implementation in f64 (Kingma & Ba with L2 decay added to the
//! gradient, as `torch.optim.Adam` does).

mod common;

use common::*;
use nn::*;

struct Reference {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Reference {
    fn step(&mut self, theta: &mut [f64], grad: &[f64], c: AdamConfig) {
        self.t += 1;
        let (b1, b2) = (c.beta1 as f64, c.beta2 as f64);
        for i in 0..theta.len() {
            let g = grad[i] + c.weight_decay as f64 * theta[i];
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g;
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g * g;
            let m_hat = self.m[i] / (1.0 - b1.powi(self.t));
            let v_hat = self.v[i] / (1.0 - b2.powi(self.t));
            theta[i] -= c.lr as f64 * m_hat / (v_hat.sqrt() + c.eps as f64);
        }
    }
}

/// A gradient that depends on the parameters, so errors would compound over steps.
fn grad_at(theta: &[f32], step: usize) -> Vec<f32> {
    theta
        .iter()
        .enumerate()
        .map(|(i, &t)| 2.0 * t + ((i * 7 + step * 3) as f32 * 0.37).sin())
        .collect()
}

#[test]
fn matches_scalar_reference_over_several_steps() {
    for wd in [0.0f32, 0.05] {
        let config = AdamConfig {
            lr: 0.01,
            weight_decay: wd,
            ..AdamConfig::default()
        };
        let mut store = ParamStore::new(1);
        let a = store
            .add_param(
                "a",
                &[5, 4],
                Init::Normal {
                    mean: 0.0,
                    std: 1.0,
                },
            )
            .unwrap();
        let b = store
            .add_param(
                "b",
                &[3],
                Init::Uniform {
                    low: -1.0,
                    high: 1.0,
                },
            )
            .unwrap();
        let mut adam = Adam::new(config, store.num_params()).unwrap();
        let mut theta: Vec<f64> = store.values().iter().map(|&v| v as f64).collect();
        let mut reference = Reference {
            m: vec![0.0; theta.len()],
            v: vec![0.0; theta.len()],
            t: 0,
        };
        for step in 0..8 {
            let g = grad_at(store.values(), step);
            store.grads_mut().copy_from_slice(&g);
            let g64: Vec<f64> = g.iter().map(|&v| v as f64).collect();
            let before = store.values().to_vec();
            adam.step(&mut store, Par::rayon(2)).unwrap();
            reference.step(&mut theta, &g64, config);
            if step == 0 {
                // First step: m̂ = g, v̂ = g², so every parameter moves by lr against its gradient.
                for (i, (&p, &q)) in store.values().iter().zip(&before).enumerate() {
                    let moved = (q - p) as f64;
                    let gi = g64[i] + wd as f64 * q as f64;
                    assert!((moved - 0.01 * gi.signum()).abs() < 1e-6, "{moved} vs {gi}");
                }
            }
            for (i, (&p, &t)) in store.values().iter().zip(&theta).enumerate() {
                assert!(
                    (p as f64 - t).abs() < 1e-6 * (1.0 + t.abs()),
                    "wd {wd} step {step} [{i}]"
                );
            }
            // Track the f32 trajectory so both see the same gradients.
            theta = store.values().iter().map(|&v| v as f64).collect();
        }
        assert_eq!(adam.step_count(), 8);
        assert_eq!(adam.exp_avg().len(), a.len() + b.len());
        for (m, r) in adam.exp_avg().iter().zip(&reference.m) {
            assert!((*m as f64 - r).abs() < 1e-5 * (1.0 + r.abs()));
        }
        for (v, r) in adam.exp_avg_sq().iter().zip(&reference.v) {
            assert!((*v as f64 - r).abs() < 1e-5 * (1.0 + r.abs()));
        }
    }
}

#[test]
fn state_round_trips_and_is_validated() {
    let mut store = ParamStore::new(2);
    store
        .add_param(
            "w",
            &[10],
            Init::Normal {
                mean: 0.0,
                std: 1.0,
            },
        )
        .unwrap();
    let mut adam = Adam::new(AdamConfig::default(), 10).unwrap();
    for step in 0..3 {
        let g = grad_at(store.values(), step);
        store.grads_mut().copy_from_slice(&g);
        adam.step(&mut store, Par::Seq).unwrap();
    }
    let saved = Adam::from_state(
        adam.config,
        adam.exp_avg().to_vec(),
        adam.exp_avg_sq().to_vec(),
        adam.step_count(),
    )
    .unwrap();
    let mut s1 = store.clone();
    let mut s2 = store.clone();
    let mut a1 = adam.clone();
    let mut a2 = saved;
    a1.step(&mut s1, Par::Seq).unwrap();
    a2.step(&mut s2, Par::Seq).unwrap();
    assert_eq!(bits(s1.values()), bits(s2.values()));

    let bad = |c: AdamConfig| matches!(Adam::new(c, 1), Err(NnError::InvalidParameter { .. }));
    let d = AdamConfig::default();
    assert!(bad(AdamConfig { lr: -1.0, ..d }));
    assert!(bad(AdamConfig { beta1: 1.0, ..d }));
    assert!(bad(AdamConfig { beta2: -0.1, ..d }));
    assert!(bad(AdamConfig { eps: f32::NAN, ..d }));
    assert!(bad(AdamConfig {
        weight_decay: -1e-3,
        ..d
    }));
    let mut small = Adam::new(d, 3).unwrap();
    assert!(matches!(
        small.step(&mut store, Par::Seq),
        Err(NnError::StateMismatch {
            state: 3,
            params: 10
        })
    ));
    assert!(matches!(
        Adam::from_state(d, vec![0.0; 2], vec![0.0; 3], 0),
        Err(NnError::StateMismatch { .. })
    ));
}
