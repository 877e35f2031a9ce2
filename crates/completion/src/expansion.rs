//! MSN's expansion penalty (Liu et al., "Morphing and Sampling Network for Dense Point Cloud
//! Completion", AAAI 2020, Sec. 3.1), which keeps each surface element of a morphing decoder
//! compact so that the elements do not overlap or sprawl.
//!
//! For every primitive (a run of `primitive_size` consecutive points of a cloud, one decoder
//! surface) build the Euclidean minimum spanning tree of its points (Prim's algorithm on the
//! complete graph, from the primitive's first point, as MSN's CUDA kernel does); let `λ̄` be the
//! primitive's mean edge length. Every edge longer than `alpha · λ̄` (MSN: `alpha = 1.5`) is
//! penalised by its (unsquared) length. The penalty is MSN's `torch.mean(dist)`: the sum of
//! penalised edge lengths over the batch divided by `batch · points`, i.e. a mean over points
//! where each tree edge is charged to one of its endpoints.
//!
//! Gradient: the threshold and the tree are held fixed (both are piecewise constant in the
//! coordinates, so this is the exact gradient wherever the tree is unique and no edge sits on
//! the threshold); each penalised edge `(u, v)` contributes `(x_u − x_v)/|x_u − x_v|` to `u`
//! and the opposite to `v`, pulling the two endpoints together. MSN's CUDA backward differs:
//! it moves only the endpoint the edge is charged to, by `2(x_u − x_v)` (the gradient of the
//! squared length); we differentiate the value the penalty reports.
//!
//! Also returned: each cloud's mean MST edge length (the mean over its primitives of `λ̄`),
//! which MSN's minimum-density sampling uses as its kernel width. Units: those of the
//! coordinates (normalised in transsc-rs).

use crate::error::{Result, check_shape, invalid};
use rayon::prelude::*;

/// MSN's edge-length threshold factor.
pub const MSN_EXPANSION_ALPHA: f32 = 1.5;
/// MSN's weight of the expansion penalty in the training loss (`train.py`).
pub const MSN_EXPANSION_WEIGHT: f32 = 0.1;

/// The penalty of a batch, its gradient and the tree statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpansionPenalty {
    /// Sum of penalised edge lengths divided by `batch · points`.
    pub value: f64,
    /// Gradient of `value` with respect to the points, `[batch, points, 3]`.
    pub grad: Vec<f32>,
    /// Per cloud: the mean over its primitives of the mean MST edge length.
    pub mean_edge_length: Vec<f32>,
    /// Number of penalised edges over the batch.
    pub penalised_edges: usize,
}

/// A tree edge `(u, v, length)`, indices within the primitive.
type Edge = (usize, usize, f64);

/// Prim's minimum spanning tree of `pts [n, 3]` from vertex 0 (ties go to the lower index).
pub fn minimum_spanning_tree(pts: &[f32]) -> Vec<(usize, usize, f64)> {
    let n = pts.len() / 3;
    let dist = |a: usize, b: usize| -> f64 {
        (0..3)
            .map(|c| {
                let d = pts[a * 3 + c] as f64 - pts[b * 3 + c] as f64;
                d * d
            })
            .sum::<f64>()
            .sqrt()
    };
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![0usize; n];
    let mut edges = Vec::with_capacity(n.saturating_sub(1));
    if n == 0 {
        return edges;
    }
    in_tree[0] = true;
    let mut last = 0;
    for _ in 1..n {
        let mut next = usize::MAX;
        let mut next_d = f64::INFINITY;
        for k in 0..n {
            if in_tree[k] {
                continue;
            }
            let d = dist(last, k);
            if d < best[k] {
                best[k] = d;
                parent[k] = last;
            }
            if next == usize::MAX || best[k] < next_d {
                next = k;
                next_d = best[k];
            }
        }
        in_tree[next] = true;
        edges.push((parent[next], next, next_d));
        last = next;
    }
    edges
}

/// Evaluates the penalty over `points [batch, points_per_cloud, 3]`, whose clouds are runs of
/// primitives of `primitive_size` points each.
pub fn expansion_penalty(
    points: &[f32],
    batch: usize,
    points_per_cloud: usize,
    primitive_size: usize,
    alpha: f32,
) -> Result<ExpansionPenalty> {
    if batch == 0 || primitive_size == 0 || points_per_cloud == 0 {
        return Err(invalid(
            "expansion",
            format!(
                "batch ({batch}), points ({points_per_cloud}) and primitive size \
                 ({primitive_size}) must all be at least 1"
            ),
        ));
    }
    if !points_per_cloud.is_multiple_of(primitive_size) {
        return Err(invalid(
            "expansion",
            format!("{points_per_cloud} points do not split into primitives of {primitive_size}"),
        ));
    }
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(invalid(
            "expansion_alpha",
            format!("must be positive, got {alpha}"),
        ));
    }
    check_shape("points", points.len(), batch * points_per_cloud * 3, || {
        format!("[batch={batch}, points={points_per_cloud}, 3]")
    })?;
    if let Some(i) = points.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            "points",
            format!("coordinate {} of point {} is not finite", i % 3, i / 3),
        ));
    }
    let per_cloud = points_per_cloud / primitive_size;
    let prims = batch * per_cloud;
    // One tree per primitive, in parallel; each is computed sequentially, so the result does
    // not depend on the pool size.
    let trees: Vec<(Vec<Edge>, f64)> = (0..prims)
        .into_par_iter()
        .map(|p| {
            let start = p * primitive_size * 3;
            let edges = minimum_spanning_tree(&points[start..start + primitive_size * 3]);
            let mean = if edges.is_empty() {
                0.0
            } else {
                edges.iter().map(|e| e.2).sum::<f64>() / edges.len() as f64
            };
            (edges, mean)
        })
        .collect();
    let scale = 1.0 / (batch * points_per_cloud) as f64;
    let mut value = 0.0f64;
    let mut grad = vec![0.0f32; points.len()];
    let mut mean_edge_length = vec![0.0f32; batch];
    let mut penalised_edges = 0;
    for (p, (edges, mean)) in trees.iter().enumerate() {
        mean_edge_length[p / per_cloud] += (*mean / per_cloud as f64) as f32;
        let base = p * primitive_size;
        let threshold = alpha as f64 * mean;
        for &(u, v, len) in edges {
            if len <= threshold || len == 0.0 {
                continue;
            }
            value += len * scale;
            penalised_edges += 1;
            let (iu, iv) = ((base + u) * 3, (base + v) * 3);
            for c in 0..3 {
                let g = ((points[iu + c] as f64 - points[iv + c] as f64) / len * scale) as f32;
                grad[iu + c] += g;
                grad[iv + c] -= g;
            }
        }
    }
    Ok(ExpansionPenalty {
        value,
        grad,
        mean_edge_length,
        penalised_edges,
    })
}
