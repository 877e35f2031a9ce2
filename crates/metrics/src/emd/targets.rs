//! The objects of the assignment (points of `b`) laid out for fast scans of
//! `c_ij + p_j`, the operation the auction spends its time in.
//!
//! Costs `c_ij = |a_i − b_j|` are recomputed in f32 on every scan instead of
//! being stored: an n² matrix (16 MiB at 2048 points) does not fit in cache and
//! streaming it is slower than recomputing from coordinates that stay in L1/L2.
//! Objects are reordered into spatially compact chunks of [`LANES`] points (a
//! median-split k-d order, see [`chunked_order`]) stored as padded x/y/z
//! arrays, one SIMD register per chunk. A scan first bounds every chunk from
//! below by the distance to its bounding box plus its lowest price, then skips
//! the chunks whose bound exceeds what it has already found: on a 2048-point
//! surface most chunks are skipped.
//!
//! Rounding: every f32 step (subtraction, square, sum, root, price addition)
//! is monotonic, so a chunk's bound computed the same way is ≤ every value in
//! it exactly, with no margin needed.

use std::cmp::Ordering;

use nalgebra::Point3;

use crate::chamfer::squared_distance_f64;

/// Objects per chunk: one AVX-512 register of f32, two of AVX2. Fixed, so
/// results do not depend on the SIMD width the CPU offers.
pub(crate) const LANES: usize = 16;

/// The f32 cost `fl(√(fl(dx²+dy²+dz²)))` differs from the exact distance of the
/// f32 points by at most about 4 units in the last place (2⁻²⁴ relative
/// each): one per subtraction, square, addition, square root, most of them
/// halved by the root. Shrinking by 2⁻²¹ (8 units) leaves a safe lower bound.
const COST_SHRINK: f64 = 1.0 - 1.0 / (1u64 << 21) as f64;
/// Squares below f32's normal range lose accuracy; this absolute slack (m)
/// covers distances so small that they underflow.
const COST_UNDERFLOW_M: f64 = 1e-18;

/// Objects in chunk order. Internal index `j` is object `original[j]` of `b`.
pub(crate) struct Targets {
    n: usize,
    original: Vec<u32>,
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// Per chunk bounding box, padded to whole chunks of chunks; padding
    /// boxes are empty (lo = +∞, hi = −∞) so their bound is +∞.
    lo: [Vec<f32>; 3],
    hi: [Vec<f32>; 3],
}

impl Targets {
    pub(crate) fn new(points: &[Point3<f32>]) -> Self {
        let original = chunked_order(points);
        let padded = points.len().div_ceil(LANES) * LANES;
        let chunks = padded / LANES;
        let chunk_slots = chunks.div_ceil(LANES) * LANES;
        let mut t = Targets {
            n: points.len(),
            x: Vec::with_capacity(padded),
            y: Vec::with_capacity(padded),
            z: Vec::with_capacity(padded),
            lo: std::array::from_fn(|_| vec![f32::INFINITY; chunk_slots]),
            hi: std::array::from_fn(|_| vec![f32::NEG_INFINITY; chunk_slots]),
            original,
        };
        for (j, &o) in t.original.iter().enumerate() {
            let p = points[o as usize];
            t.x.push(p.x);
            t.y.push(p.y);
            t.z.push(p.z);
            let c = j / LANES;
            for axis in 0..3 {
                t.lo[axis][c] = t.lo[axis][c].min(p[axis]);
                t.hi[axis][c] = t.hi[axis][c].max(p[axis]);
            }
        }
        for v in [&mut t.x, &mut t.y, &mut t.z] {
            v.resize(padded, f32::INFINITY);
        }
        t
    }

    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// Length of per-object vectors: n rounded up to whole chunks.
    pub(crate) fn padded(&self) -> usize {
        self.x.len()
    }

    /// Number of chunks, padded up to a multiple of `LANES`.
    pub(crate) fn chunk_slots(&self) -> usize {
        self.lo[0].len()
    }

    /// The index of internal object `j` in the caller's `b`.
    pub(crate) fn original(&self, j: usize) -> u32 {
        self.original[j]
    }

    pub(crate) fn point(&self, j: usize) -> Point3<f32> {
        Point3::new(self.x[j], self.y[j], self.z[j])
    }
}

/// A permutation of `0..points.len()` whose consecutive runs of `LANES` are
/// spatially compact: median splits along the widest axis, left parts a whole
/// number of chunks, each chunk sorted by coordinates. The order depends only
/// on the coordinates (original indices break ties between identical points),
/// so shuffling the input permutes nothing but the indices.
pub(crate) fn chunked_order(points: &[Point3<f32>]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    split(&mut order, points);
    order
}

fn split(order: &mut [u32], points: &[Point3<f32>]) {
    let chunks = order.len().div_ceil(LANES);
    if chunks <= 1 {
        order.sort_unstable_by(|&i, &j| by_axis(points, 0, i, j));
        return;
    }
    let (lo, hi) = bounds(order.iter().map(|&i| points[i as usize]));
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let left = chunks.div_ceil(2) * LANES;
    order.select_nth_unstable_by(left, |&i, &j| by_axis(points, axis, i, j));
    let (l, r) = order.split_at_mut(left);
    split(l, points);
    split(r, points);
}

/// Total order: coordinate `axis`, then x, y, z, then index.
fn by_axis(points: &[Point3<f32>], axis: usize, i: u32, j: u32) -> Ordering {
    let (p, q) = (&points[i as usize], &points[j as usize]);
    p[axis]
        .total_cmp(&q[axis])
        .then(p.x.total_cmp(&q.x))
        .then(p.y.total_cmp(&q.y))
        .then(p.z.total_cmp(&q.z))
        .then(i.cmp(&j))
}

/// Largest distance between a point of `a` and one of `b` is at most the
/// diagonal of their joint bounding box (f64); the auction only needs a scale.
pub(crate) fn max_distance(a: &[Point3<f32>], b: &[Point3<f32>]) -> f64 {
    let (lo, hi) = bounds(a.iter().chain(b).copied());
    squared_distance_f64(&Point3::from(lo), &Point3::from(hi)).sqrt()
}

fn bounds(
    mut points: impl Iterator<Item = Point3<f32>>,
) -> (nalgebra::Vector3<f32>, nalgebra::Vector3<f32>) {
    let first = points.next().unwrap_or_else(Point3::origin).coords;
    points.fold((first, first), |(lo, hi), p| {
        (lo.inf(&p.coords), hi.sup(&p.coords))
    })
}

/// Per lane (the l-th object of every visited chunk): the lowest value, its
/// object, and the lowest value among the lane's other visited objects.
pub(crate) struct LaneScan {
    pub(crate) best_object: [u32; LANES],
    pub(crate) best_value: [f32; LANES],
    pub(crate) second_value: [f32; LANES],
}

impl LaneScan {
    fn new() -> Self {
        LaneScan {
            best_object: [u32::MAX; LANES],
            best_value: [f32::INFINITY; LANES],
            second_value: [f32::INFINITY; LANES],
        }
    }

    /// The lowest second-best value over lanes: every visited object that is
    /// not a lane's best is worth at least this.
    #[inline(always)]
    pub(crate) fn threshold(&self) -> f32 {
        min_lanes(self.second_value)
    }

    #[inline(always)]
    fn visit(&mut self, a: &Point3<f32>, t: &Targets, prices: &[f32], chunk: usize) {
        let range = chunk * LANES..(chunk + 1) * LANES;
        let (x, y, z, p) = (
            &t.x[range.clone()],
            &t.y[range.clone()],
            &t.z[range.clone()],
            &prices[range],
        );
        let j0 = (chunk * LANES) as u32;
        for l in 0..LANES {
            let v = cost_f32(a, x[l], y[l], z[l]) + p[l];
            let j = j0 + l as u32;
            let b1 = self.best_value[l];
            // Chunks are not visited in index order, so ties compare indices.
            let wins = v < b1 || (v == b1 && j < self.best_object[l]);
            let loser = if wins { b1 } else { v };
            self.second_value[l] = self.second_value[l].min(loser);
            self.best_object[l] = if wins { j } else { self.best_object[l] };
            self.best_value[l] = if wins { v } else { b1 };
        }
    }
}

/// Scans `c_ij + p_j` for the person at `a`, skipping chunks that cannot hold
/// a value at or below the running [`LaneScan::threshold`]. `floors[c]` is at
/// most the lowest price in chunk `c`; `seeds` are objects likely to be good
/// (the person's previous candidates), whose chunks are visited first.
/// `bounds` is scratch of length `t.chunk_slots()`.
#[inline(always)]
pub(crate) fn scan(
    a: &Point3<f32>,
    t: &Targets,
    prices: &[f32],
    floors: &[f32],
    seeds: &[u32; LANES],
    bounds: &mut [f32],
) -> LaneScan {
    chunk_lower_bounds(a, t, floors, bounds);
    let chunks = t.padded() / LANES;
    let mut scan = LaneScan::new();
    // The seeds' chunks first, then the rest; a visited chunk's bound becomes
    // NaN, which no comparison selects again.
    for &s in seeds {
        let c = (s as usize / LANES).min(chunks - 1);
        if !bounds[c].is_nan() {
            scan.visit(a, t, prices, c);
            bounds[c] = f32::NAN;
        }
    }
    let mut threshold = scan.threshold();
    for (c, &bound) in bounds[..chunks].iter().enumerate() {
        // Skip only strictly greater bounds: a skipped object never ties the best.
        if bound <= threshold {
            scan.visit(a, t, prices, c);
            threshold = scan.threshold();
        }
    }
    scan
}

/// The smallest of `LANES` values by a tree of element-wise minima, which
/// vectorises where a running minimum would not.
#[inline(always)]
fn min_lanes(mut v: [f32; LANES]) -> f32 {
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            v[l] = if v[l + width] < v[l] {
                v[l + width]
            } else {
                v[l]
            };
        }
        width /= 2;
    }
    v[0]
}

/// The chunk with the lowest bound for `a` (with zero `floors`, the nearest by
/// bounding box); `bounds` is scratch.
pub(crate) fn nearest_chunk(
    a: &Point3<f32>,
    t: &Targets,
    floors: &[f32],
    bounds: &mut [f32],
) -> usize {
    chunk_lower_bounds(a, t, floors, bounds);
    let chunks = t.padded() / LANES;
    let mut nearest = 0;
    for (c, &b) in bounds[..chunks].iter().enumerate() {
        nearest = if b < bounds[nearest] { c } else { nearest };
    }
    nearest
}

/// `bounds[c] = |a − box_c| + floors[c]` in f32 for every chunk slot.
#[inline(always)]
fn chunk_lower_bounds(a: &Point3<f32>, t: &Targets, floors: &[f32], bounds: &mut [f32]) {
    let slots = t.chunk_slots();
    let (lx, ly, lz) = (&t.lo[0][..slots], &t.lo[1][..slots], &t.lo[2][..slots]);
    let (hx, hy, hz) = (&t.hi[0][..slots], &t.hi[1][..slots], &t.hi[2][..slots]);
    let (floors, bounds) = (&floors[..slots], &mut bounds[..slots]);
    for c in 0..slots {
        // Gap along each axis, with the same f32 operations as the point
        // costs so that rounding keeps it below them.
        let gx = (lx[c] - a.x).max(a.x - hx[c]).max(0.0);
        let gy = (ly[c] - a.y).max(a.y - hy[c]).max(0.0);
        let gz = (lz[c] - a.z).max(a.z - hz[c]).max(0.0);
        bounds[c] = (gx * gx + gy * gy + gz * gz).sqrt() + floors[c];
    }
}

/// `c_ij + p_j` for `LANES` listed objects at once; bit-identical to
/// [`scan`]'s values. Entries of `list` are below `t.padded()`.
#[inline(always)]
pub(crate) fn listed_values(
    a: &Point3<f32>,
    t: &Targets,
    prices: &[f32],
    list: &[u32; LANES],
) -> [f32; LANES] {
    let len = t.x.len();
    // Equal-length slices and a clamped index let the compiler drop bounds
    // checks and vectorise the gathers.
    let (x, y, z, p) = (&t.x[..len], &t.y[..len], &t.z[..len], &prices[..len]);
    let mut v = [0f32; LANES];
    for k in 0..LANES {
        let j = (list[k] as usize).min(len - 1);
        v[k] = cost_f32(a, x[j], y[j], z[j]) + p[j];
    }
    v
}

/// `c_ij + p_j` for one object; bit-identical to [`scan`]'s values.
#[inline(always)]
pub(crate) fn value(a: &Point3<f32>, t: &Targets, prices: &[f32], j: usize) -> f32 {
    cost_f32(a, t.x[j], t.y[j], t.z[j]) + prices[j]
}

/// A lower bound, in f64, on `min_j (|a − b_j| + p_j)` with exact distances:
/// each f32 cost is shrunk by its worst-case rounding error first. Scans every
/// object; run once per solve.
#[inline(always)]
pub(crate) fn row_min_lower_bound(a: &Point3<f32>, t: &Targets, prices: &[f64]) -> f64 {
    let mut m = [f64::INFINITY; LANES];
    let chunks =
        t.x.chunks_exact(LANES)
            .zip(t.y.chunks_exact(LANES))
            .zip(t.z.chunks_exact(LANES))
            .zip(prices.chunks_exact(LANES));
    for (((x, y), z), p) in chunks {
        for l in 0..LANES {
            let v = f64::from(cost_f32(a, x[l], y[l], z[l])) * COST_SHRINK + p[l];
            m[l] = if v < m[l] { v } else { m[l] };
        }
    }
    let min = m
        .iter()
        .fold(f64::INFINITY, |acc, &v| if v < acc { v } else { acc });
    min - COST_UNDERFLOW_M
}

#[inline(always)]
fn cost_f32(a: &Point3<f32>, x: f32, y: f32, z: f32) -> f32 {
    let dx = a.x - x;
    let dy = a.y - y;
    let dz = a.z - z;
    (dx * dx + dy * dy + dz * dz).sqrt()
}
