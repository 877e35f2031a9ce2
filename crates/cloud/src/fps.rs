//! Exact farthest point sampling (FPS) and the paper's resample-to-N rule.
//!
//! # Definition (Open3D's `FarthestPointDownSample`)
//!
//! Start from `start_index` (0 by default, as Open3D). Keep for every point its
//! squared distance to the nearest selected point, `d_i`; the next sample is the
//! unselected point with the largest `d_i`, ties broken by the lowest index. Squared
//! distances are computed in f64 from the f32 coordinates as `dx² + dy² + dz²`, as
//! Open3D does on its `double` points, so results agree with Open3D up to f64
//! rounding of near-ties. One deliberate difference: when every unselected point
//! coincides with a selected one (all `d_i = 0`, only possible with duplicate
//! points), Open3D repeats its last index, while here the lowest unselected index
//! is taken, so the output never contains an index twice. Open3D also returns the
//! selected *cloud* in ascending index order (and the input unchanged for `k = N`);
//! these functions return the indices in selection order, so
//! `cloud.select(&indices)` lists points in the order they were picked.
//!
//! # Speed
//!
//! [`farthest_point_down_sample`] returns exactly the indices of the plain
//! O(N·K) [`farthest_point_down_sample_brute_force`] but skips most of the work:
//! points are bucketed into kd-tree leaves (stored structure-of-arrays so the inner
//! loop vectorises), and each leaf keeps its bounding box and the largest `d_i` of
//! its points. A new sample `s` can lower some `d_i` in a leaf only if the squared
//! distance from `s` to the leaf's box is below the leaf's largest `d_i`; other
//! leaves are not touched. Floating-point rounding is monotone, so the computed box
//! distance never exceeds the computed distance of a point inside the box and the
//! skip is exact, not approximate. The next sample is the argmax over leaf maxima.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{CloudError, Result};
use crate::point_cloud::{PointCloud, check_finite_points};

/// Points per kd-leaf. Large enough that the per-leaf box test is cheap relative to
/// the leaf's vectorised update, small enough that far samples skip most points.
const LEAF_SIZE: usize = 128;

/// Marks a selected point so it is never chosen again (every real `d_i` is ≥ 0).
const SELECTED: f64 = -1.0;

/// Exact FPS of `k` points starting at index 0; returns indices into `points` in
/// selection order. See the [module docs](self) for the definition.
///
/// Errors: empty input, `k = 0`, `k > points.len()`, or a non-finite coordinate.
pub fn farthest_point_down_sample(points: &[Point3<f32>], k: usize) -> Result<Vec<usize>> {
    farthest_point_down_sample_from(points, k, 0)
}

/// [`farthest_point_down_sample`] starting from `start_index` instead of 0.
pub fn farthest_point_down_sample_from(
    points: &[Point3<f32>],
    k: usize,
    start_index: usize,
) -> Result<Vec<usize>> {
    validate(points, k, start_index)?;
    Ok(LeafFps::new(points, LEAF_SIZE).run(k, start_index))
}

/// The reference implementation: the plain O(N·K) loop of Open3D with this
/// module's tie rule. [`farthest_point_down_sample`] must return exactly its
/// output; it exists for tests and benchmarks, not for production use.
pub fn farthest_point_down_sample_brute_force(
    points: &[Point3<f32>],
    k: usize,
) -> Result<Vec<usize>> {
    farthest_point_down_sample_brute_force_from(points, k, 0)
}

/// [`farthest_point_down_sample_brute_force`] starting from `start_index`.
pub fn farthest_point_down_sample_brute_force_from(
    points: &[Point3<f32>],
    k: usize,
    start_index: usize,
) -> Result<Vec<usize>> {
    validate(points, k, start_index)?;
    let p: Vec<[f64; 3]> = points
        .iter()
        .map(|p| [p.x as f64, p.y as f64, p.z as f64])
        .collect();
    let mut min_d = vec![f64::INFINITY; p.len()];
    let mut selected = Vec::with_capacity(k);
    let mut current = start_index;
    loop {
        selected.push(current);
        if selected.len() == k {
            return Ok(selected);
        }
        min_d[current] = SELECTED;
        let s = p[current];
        let mut best = f64::NEG_INFINITY;
        for (j, q) in p.iter().enumerate() {
            let d = dist2(q[0], q[1], q[2], s[0], s[1], s[2]);
            if d < min_d[j] {
                min_d[j] = d;
            }
            if min_d[j] > best {
                best = min_d[j];
                current = j;
            }
        }
    }
}

/// The paper's rule for bringing a cloud to exactly `n` points: exact FPS (from
/// index 0) when it has more, all points in their order followed by `n - len`
/// uniformly drawn repeats (with replacement, seeded) when it has fewer, and the
/// cloud unchanged when it has exactly `n`. Normals and colours follow their points.
/// The seed is used only by the replicating branch.
///
/// Errors: empty cloud, `n = 0`, or a non-finite coordinate.
pub fn resample_to_count(cloud: &PointCloud, n: usize, seed: u64) -> Result<PointCloud> {
    if cloud.is_empty() {
        return Err(CloudError::Empty {
            operation: "resample_to_count",
        });
    }
    if n == 0 {
        return Err(CloudError::invalid("n", "must be at least 1"));
    }
    check_finite_points(cloud.points())?;
    let len = cloud.len();
    if len > n {
        let idx = farthest_point_down_sample(cloud.points(), n)?;
        return Ok(cloud.select(&idx));
    }
    if len == n {
        return Ok(cloud.clone());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let idx: Vec<usize> = (0..len)
        .chain((len..n).map(|_| rng.random_range(0..len)))
        .collect();
    Ok(cloud.select(&idx))
}

fn validate(points: &[Point3<f32>], k: usize, start_index: usize) -> Result<()> {
    if points.is_empty() {
        return Err(CloudError::Empty {
            operation: "farthest_point_down_sample",
        });
    }
    if k == 0 {
        return Err(CloudError::invalid("k", "must be at least 1"));
    }
    if k > points.len() {
        return Err(CloudError::invalid(
            "k",
            format!("{k} samples requested from {} points", points.len()),
        ));
    }
    if start_index >= points.len() {
        return Err(CloudError::invalid(
            "start_index",
            format!("{start_index} is out of range for {} points", points.len()),
        ));
    }
    check_finite_points(points)
}

/// The one distance formula both implementations use, so they agree bit for bit.
#[inline(always)]
fn dist2(ax: f64, ay: f64, az: f64, bx: f64, by: f64, bz: f64) -> f64 {
    let dx = ax - bx;
    let dy = ay - by;
    let dz = az - bz;
    dx * dx + dy * dy + dz * dz
}

/// Points bucketed into the leaves of a perfect binary kd-tree (median splits, so
/// every leaf sits at the same depth), stored structure-of-arrays in leaf order.
/// Every node keeps its bounding box and the largest `d_i` below it (with the
/// lowest index attaining it), so a sample descends only into nodes whose box is
/// nearer than their maximum, and the next sample is read off the root.
struct LeafFps {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    min_d: Vec<f64>,
    /// Original index of the point at each position.
    original: Vec<usize>,
    /// Position of each original index.
    position: Vec<usize>,
    /// Number of leaves, a power of two; leaf `l` is heap node `leaf_count + l`.
    leaf_count: usize,
    /// Positions `leaf_start[l]..leaf_start[l + 1]` belong to leaf `l`.
    leaf_start: Vec<usize>,
    /// Heap-ordered nodes (root 1, children `2i` and `2i + 1`; index 0 unused).
    nodes: Vec<Node>,
}

#[derive(Clone, Copy)]
struct Node {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Largest `d_i` below this node; `SELECTED` once all are selected and
    /// `-inf` for an empty leaf.
    max_d: f64,
    /// Lowest original index attaining `max_d` (`usize::MAX` when empty).
    best: usize,
}

const EMPTY_NODE: Node = Node {
    lo: [f64::INFINITY; 3],
    hi: [f64::NEG_INFINITY; 3],
    max_d: f64::NEG_INFINITY,
    best: usize::MAX,
};

impl LeafFps {
    fn new(points: &[Point3<f32>], leaf_size: usize) -> LeafFps {
        let n = points.len();
        let leaf_size = leaf_size.max(1);
        // Halving splits leave at most ceil(n / 2^depth) points per leaf.
        let mut depth = 0u32;
        while n.div_ceil(1usize << depth) > leaf_size {
            depth += 1;
        }
        let leaf_count = 1usize << depth;

        let keys: [Vec<u32>; 3] =
            std::array::from_fn(|a| points.iter().map(|p| ordered_bits(p[a])).collect());
        let mut order: Vec<usize> = (0..n).collect();
        let mut leaf_start = Vec::with_capacity(leaf_count + 1);
        split(points, &keys, &mut order, 0, depth, &mut leaf_start);
        leaf_start.push(n);

        let mut fps = LeafFps {
            x: order.iter().map(|&i| points[i].x as f64).collect(),
            y: order.iter().map(|&i| points[i].y as f64).collect(),
            z: order.iter().map(|&i| points[i].z as f64).collect(),
            min_d: vec![f64::INFINITY; n],
            position: vec![0; n],
            original: order,
            leaf_count,
            leaf_start,
            nodes: vec![EMPTY_NODE; 2 * leaf_count],
        };
        for (pos, &i) in fps.original.iter().enumerate() {
            fps.position[i] = pos;
        }
        for l in 0..leaf_count {
            let (start, end) = (fps.leaf_start[l], fps.leaf_start[l + 1]);
            let node = &mut fps.nodes[leaf_count + l];
            for pos in start..end {
                let c = [fps.x[pos], fps.y[pos], fps.z[pos]];
                for ((lo, hi), v) in node.lo.iter_mut().zip(&mut node.hi).zip(c) {
                    *lo = lo.min(v);
                    *hi = hi.max(v);
                }
            }
            if let Some(&best) = fps.original[start..end].iter().min() {
                node.max_d = f64::INFINITY;
                node.best = best;
            }
        }
        for i in (1..leaf_count).rev() {
            let (a, b) = (fps.nodes[2 * i], fps.nodes[2 * i + 1]);
            let node = &mut fps.nodes[i];
            for ax in 0..3 {
                node.lo[ax] = a.lo[ax].min(b.lo[ax]);
                node.hi[ax] = a.hi[ax].max(b.hi[ax]);
            }
            (node.max_d, node.best) = better(a, b);
        }
        fps
    }

    fn run(mut self, k: usize, start_index: usize) -> Vec<usize> {
        let mut selected = Vec::with_capacity(k);
        let mut current = start_index;
        loop {
            selected.push(current);
            if selected.len() == k {
                return selected;
            }
            let pos = self.position[current];
            self.min_d[pos] = SELECTED;
            // Last leaf whose start is <= pos; empty leaves share a start with
            // their successor, and this picks the non-empty one holding pos.
            let own_leaf = self.leaf_start.partition_point(|&st| st <= pos) - 1;
            let s = [self.x[pos], self.y[pos], self.z[pos]];
            self.visit(1, 0, self.leaf_count, own_leaf, s);
            current = self.nodes[1].best;
        }
    }

    /// Lowers `d_i` below `node` (covering leaves `first..first + count`) for the
    /// new sample `s`. The path to the sample's own leaf is always walked, because
    /// marking the sample selected may have removed a maximum there.
    fn visit(&mut self, node: usize, first: usize, count: usize, own_leaf: usize, s: [f64; 3]) {
        let on_path = (first..first + count).contains(&own_leaf);
        let n = self.nodes[node];
        // No NaN can occur here (finite points; an empty node's box distance is
        // +inf against a maximum of -inf), so `>=` is the negation of `<`.
        if !on_path && box_dist2(&n, s) >= n.max_d {
            return;
        }
        if count == 1 {
            self.update_leaf(first, s);
            return;
        }
        let half = count / 2;
        self.visit(2 * node, first, half, own_leaf, s);
        self.visit(2 * node + 1, first + half, half, own_leaf, s);
        let (a, b) = (self.nodes[2 * node], self.nodes[2 * node + 1]);
        (self.nodes[node].max_d, self.nodes[node].best) = better(a, b);
    }

    fn update_leaf(&mut self, l: usize, s: [f64; 3]) {
        let (start, end) = (self.leaf_start[l], self.leaf_start[l + 1]);
        if start == end {
            return;
        }
        let md = &mut self.min_d[start..end];
        let max_d = lower_and_max(
            &self.x[start..end],
            &self.y[start..end],
            &self.z[start..end],
            md,
            s,
        );
        // Ties inside a leaf go to the lowest original index.
        let best = md
            .iter()
            .zip(&self.original[start..end])
            .filter(|&(&d, _)| d == max_d)
            .map(|(_, &i)| i)
            .min()
            .unwrap_or(usize::MAX);
        let node = &mut self.nodes[self.leaf_count + l];
        node.max_d = max_d;
        node.best = best;
    }
}

/// The larger maximum of two nodes, ties to the lower index.
#[inline]
fn better(a: Node, b: Node) -> (f64, usize) {
    if b.max_d > a.max_d || (b.max_d == a.max_d && b.best < a.best) {
        (b.max_d, b.best)
    } else {
        (a.max_d, a.best)
    }
}

/// Lowers `md[j]` to the squared distance from point `j` to `s` and returns the
/// new maximum of `md`. Four independent lanes so the compiler emits packed
/// min/max instead of a serial dependency chain.
#[inline]
#[allow(clippy::needless_range_loop)] // explicit lane indices are the point here
fn lower_and_max(x: &[f64], y: &[f64], z: &[f64], md: &mut [f64], s: [f64; 3]) -> f64 {
    const LANES: usize = 4;
    let n = md.len().min(x.len()).min(y.len()).min(z.len());
    let (x, y, z, md) = (&x[..n], &y[..n], &z[..n], &mut md[..n]);
    let mut acc = [f64::NEG_INFINITY; LANES];
    let body = n - n % LANES;
    for c in (0..body).step_by(LANES) {
        for lane in 0..LANES {
            let j = c + lane;
            let d = dist2(x[j], y[j], z[j], s[0], s[1], s[2]);
            let m = if d < md[j] { d } else { md[j] };
            md[j] = m;
            acc[lane] = if m > acc[lane] { m } else { acc[lane] };
        }
    }
    for j in body..n {
        let d = dist2(x[j], y[j], z[j], s[0], s[1], s[2]);
        let m = if d < md[j] { d } else { md[j] };
        md[j] = m;
        acc[0] = if m > acc[0] { m } else { acc[0] };
    }
    acc.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Squared distance from `s` to the node's box, by the same formula as [`dist2`]
/// applied to the box point nearest `s` (infinite for an empty node's inverted box).
#[inline]
fn box_dist2(node: &Node, s: [f64; 3]) -> f64 {
    let mut c = [0.0; 3];
    for a in 0..3 {
        c[a] = s[a].max(node.lo[a]).min(node.hi[a]);
    }
    dist2(c[0], c[1], c[2], s[0], s[1], s[2])
}

/// An f32's bits remapped so unsigned integer order is numeric order (finite input).
#[inline]
fn ordered_bits(f: f32) -> u32 {
    let b = f.to_bits();
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

/// Splits `order` at its median along the widest axis, `depth` times, pushing the
/// start position of each of the `2^depth` leaves.
fn split(
    points: &[Point3<f32>],
    keys: &[Vec<u32>; 3],
    order: &mut [usize],
    offset: usize,
    depth: u32,
    leaf_start: &mut Vec<usize>,
) {
    if depth == 0 {
        leaf_start.push(offset);
        return;
    }
    // The axis only affects speed, never the result, so judge the extent from an
    // evenly strided subset of at most ~1024 points.
    let stride = (order.len() / 1024).max(1);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &i in order.iter().step_by(stride) {
        let p = points[i];
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let mid = order.len() / 2;
    if mid < order.len() {
        let key = &keys[axis];
        order.select_nth_unstable_by_key(mid, |&i| key[i]);
    }
    let (left, right) = order.split_at_mut(mid);
    split(points, keys, left, offset, depth - 1, leaf_start);
    split(points, keys, right, offset + mid, depth - 1, leaf_start);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_points(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect()
    }

    /// Small leaves make every pruning path run on clouds of a few dozen points.
    #[test]
    fn tiny_leaves_match_brute_force() {
        for seed in 0..40u64 {
            let n = 1 + (seed as usize * 7) % 90;
            let mut pts = random_points(n, seed);
            if seed % 3 == 0 {
                // Duplicates and a collinear run.
                for i in 0..n / 3 {
                    pts[i] = pts[n - 1 - i];
                }
            }
            if seed % 5 == 0 {
                for (i, p) in pts.iter_mut().enumerate().take(n / 2) {
                    *p = Point3::new(i as f32 * 0.1, 0.0, 0.0);
                }
            }
            for leaf in [1, 2, 3, 8] {
                let k = 1 + (seed as usize) % n;
                let start = (seed as usize * 13) % n;
                let fast = LeafFps::new(&pts, leaf).run(k, start);
                let slow = farthest_point_down_sample_brute_force_from(&pts, k, start).unwrap();
                assert_eq!(fast, slow, "seed {seed} leaf {leaf} n {n} k {k}");
                let all = LeafFps::new(&pts, leaf).run(n, start);
                let all_slow = farthest_point_down_sample_brute_force_from(&pts, n, start).unwrap();
                assert_eq!(all, all_slow, "k = n, seed {seed} leaf {leaf}");
            }
        }
    }

    #[test]
    fn hand_checked_line() {
        // On the line x = 0, 1, 2, 10, starting at x = 0: x = 10 is farthest; then
        // the squared distances to {0, 10} are 1 (x = 1) and 4 (x = 2).
        let pts: Vec<Point3<f32>> = [0.0, 1.0, 2.0, 10.0]
            .iter()
            .map(|&x| Point3::new(x, 0.0, 0.0))
            .collect();
        assert_eq!(
            farthest_point_down_sample(&pts, 4).unwrap(),
            vec![0, 3, 2, 1]
        );
        assert_eq!(
            farthest_point_down_sample_from(&pts, 2, 3).unwrap(),
            vec![3, 0]
        );
    }

    #[test]
    fn duplicates_never_repeat_an_index() {
        let pts = vec![Point3::new(1.0, 2.0, 3.0); 10];
        assert_eq!(
            farthest_point_down_sample(&pts, 10).unwrap(),
            (0..10).collect::<Vec<_>>()
        );
    }

    #[test]
    fn typed_errors() {
        let pts = random_points(5, 1);
        assert!(matches!(
            farthest_point_down_sample(&[], 1),
            Err(CloudError::Empty { .. })
        ));
        assert!(matches!(
            farthest_point_down_sample(&pts, 0),
            Err(CloudError::InvalidParameter { name: "k", .. })
        ));
        assert!(matches!(
            farthest_point_down_sample(&pts, 6),
            Err(CloudError::InvalidParameter { name: "k", .. })
        ));
        assert!(matches!(
            farthest_point_down_sample_from(&pts, 2, 5),
            Err(CloudError::InvalidParameter {
                name: "start_index",
                ..
            })
        ));
        let mut bad = pts.clone();
        bad[2].y = f32::NAN;
        assert!(matches!(
            farthest_point_down_sample(&bad, 2),
            Err(CloudError::NonFinite { index: 2, .. })
        ));
        assert!(matches!(
            farthest_point_down_sample_brute_force(&bad, 2),
            Err(CloudError::NonFinite { index: 2, .. })
        ));
    }
}
