//! Shared test helpers: seeded random buffers, a linear-functional loss evaluated in f64, and a
//! central-difference gradient checker.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn rand_vec(rng: &mut ChaCha8Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

/// `Σ r_i y_i` accumulated in f64: a random linear functional of a layer's output, whose
/// gradient with respect to the output is `r`.
pub fn dot(r: &[f32], y: &[f32]) -> f64 {
    assert_eq!(r.len(), y.len());
    r.iter().zip(y).map(|(&a, &b)| a as f64 * b as f64).sum()
}

/// Central differences of `loss` at `x0`, one coordinate at a time. The step actually taken is
/// measured in f32 (`(x + h) − (x − h)` after rounding), so rounding of the perturbed input
/// does not bias the quotient.
pub fn numeric_grad(x0: &[f32], eps: f32, mut loss: impl FnMut(&[f32]) -> f64) -> Vec<f64> {
    let mut x = x0.to_vec();
    (0..x0.len())
        .map(|i| {
            let (up, down) = (x0[i] + eps, x0[i] - eps);
            x[i] = up;
            let lu = loss(&x);
            x[i] = down;
            let ld = loss(&x);
            x[i] = x0[i];
            (lu - ld) / (up as f64 - down as f64)
        })
        .collect()
}

/// Asserts that `analytic` matches `numeric` elementwise within
/// `rtol·max(|a|, |n|) + atol·max_i |n_i|`, and in relative 2-norm within `rtol`.
pub fn assert_grad_close(what: &str, analytic: &[f32], numeric: &[f64], rtol: f64, atol: f64) {
    assert_eq!(analytic.len(), numeric.len(), "{what}: lengths");
    let scale = numeric
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-12);
    let mut diff2 = 0.0;
    let mut norm2 = 0.0;
    for (i, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
        let a = a as f64;
        let tol = rtol * a.abs().max(n.abs()) + atol * scale;
        assert!(
            (a - n).abs() <= tol,
            "{what}[{i}]: analytic {a:.6e} vs numeric {n:.6e} (tol {tol:.2e}, scale {scale:.2e})"
        );
        diff2 += (a - n) * (a - n);
        norm2 += n * n;
    }
    let rel = (diff2 / norm2.max(1e-24)).sqrt();
    assert!(
        rel <= rtol,
        "{what}: relative 2-norm error {rel:.3e} > {rtol:.1e}"
    );
    // A check that passes because everything is zero proves nothing.
    assert!(
        scale > 1e-6,
        "{what}: gradient is identically ~0, the check is vacuous"
    );
}

/// Default tolerances for f32 layers checked with `eps = 1e-2`.
pub const EPS: f32 = 1e-2;
pub const RTOL: f64 = 1e-2;
pub const ATOL: f64 = 2e-3;

pub fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}
