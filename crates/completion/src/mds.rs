//! MSN's minimum-density sampling (MDS): pick `m` of `n` points so that the picked set covers
//! the cloud evenly, used by MSN's fusion stage to merge the coarse output with the input.
//!
//! Start with point 0; then repeatedly pick the unpicked point of least density
//! `ρ(k) = w_k · Σ_{p picked} exp(−|x_k − x_p|² / t)` (ties: the lower index). MSN's kernel
//! (`MDS_cuda.cu`) uses `t = 5 λ̄²`, `λ̄` the cloud's mean MST edge length from the expansion
//! penalty ([`mds_kernel_width`]), and weights the input points twice as much as the coarse
//! ones (`w = 2` for indices past the coarse output), which makes them less likely to be
//! picked: the network's surface is preferred where both cover a region.
//!
//! Sampling is not differentiable; the fusion stage gathers the picked points, and gradients
//! flow back through the gather only.

use crate::error::{Result, check_shape, invalid};

/// MSN's Gaussian width `t = 5 λ̄²` for a mean MST edge length `λ̄`, floored so that coincident
/// points (λ̄ = 0) still give a valid kernel (1 at distance 0, 0 elsewhere).
pub fn mds_kernel_width(mean_edge_length: f32) -> f64 {
    let l = mean_edge_length as f64;
    (5.0 * l * l).max(1e-30)
}

/// Indices of `m` points of `pts [n, 3]` chosen by minimum-density sampling with per-point
/// density weights `weights [n]` and kernel width `t` (see the module documentation).
pub fn minimum_density_sampling(
    pts: &[f32],
    weights: &[f32],
    m: usize,
    t: f64,
) -> Result<Vec<u32>> {
    let n = weights.len();
    check_shape("points", pts.len(), n * 3, || format!("[n={n}, 3]"))?;
    if m == 0 || m > n {
        return Err(invalid(
            "mds",
            format!("cannot pick {m} of {n} points (need 1 ≤ m ≤ n)"),
        ));
    }
    if !(t.is_finite() && t > 0.0) {
        return Err(invalid(
            "mds",
            format!("kernel width must be positive, got {t}"),
        ));
    }
    if u32::try_from(n).is_err() {
        return Err(invalid(
            "mds",
            format!("{n} points exceed the u32 index range"),
        ));
    }
    let mut density = vec![0.0f64; n];
    let mut picked = vec![false; n];
    let mut out = Vec::with_capacity(m);
    let mut last = 0usize;
    picked[0] = true;
    out.push(0u32);
    while out.len() < m {
        let (x, y, z) = (
            pts[last * 3] as f64,
            pts[last * 3 + 1] as f64,
            pts[last * 3 + 2] as f64,
        );
        let mut best = usize::MAX;
        let mut best_d = f64::INFINITY;
        for k in 0..n {
            if picked[k] {
                continue;
            }
            let (dx, dy, dz) = (
                pts[k * 3] as f64 - x,
                pts[k * 3 + 1] as f64 - y,
                pts[k * 3 + 2] as f64 - z,
            );
            density[k] += weights[k] as f64 * (-(dx * dx + dy * dy + dz * dz) / t).exp();
            if best == usize::MAX || density[k] < best_d {
                best = k;
                best_d = density[k];
            }
        }
        picked[best] = true;
        // n fits in u32 (checked above).
        out.push(best as u32);
        last = best;
    }
    Ok(out)
}
