//! A watertight triangle mesh from a point cloud: the α-hull, computed on a
//! voxel grid ([`alpha_hull_mesh`]).
//!
//! The paper meshes completed clouds with alpha shapes before grasp planning
//! in GraspIt!. The α-hull (Edelsbrunner) is the complement of the union of
//! all open balls of radius α that contain no point: space a ball of radius α
//! can reach without touching the cloud is outside, everything else is the
//! object. That is exactly the morphological *closing* of the point set by a
//! ball of radius α, which a grid computes robustly and in linear time:
//!
//! 1. `d_P(x)`, the exact distance from each grid node to the nearest point,
//!    within a band of α + 2 voxels around the points;
//! 2. *free* nodes have `d_P > α` (a ball of radius α centred there touches no
//!    point); a flood fill from the grid border keeps the free nodes connected
//!    to the outside, so closed cavities count as solid (a rigid body for
//!    simulation has no sealed voids);
//! 3. `d_F(x)`, the distance from each node to the nearest outside-free node
//!    (an exact Euclidean distance transform of the grid, Felzenszwalb and
//!    Huttenlocher's separable algorithm);
//! 4. the surface is the level set `d_F = α + h/2 − offset` (h the voxel
//!    size: grid nodes stand for the free region's boundary half a voxel
//!    late on average; `offset`, [`AlphaHullConfig::offset_m`], pushes the
//!    surface outwards so that a one-sided surface patch, as a partial view
//!    is, becomes a shell at least a voxel thick instead of vanishing
//!    between nodes), extracted by naive surface nets (the
//!    `fast-surface-nets` crate) and smoothed (Taubin).
//!
//! Why not a Delaunay-based alpha shape: there is no maintained pure-Rust 3-D
//! Delaunay crate, and an alpha *shape* of a noisy cloud is rarely watertight
//! (simulation colliders need a closed surface). Why not Poisson: the
//! `poisson_reconstruction` crate took 46 s on 2048 points at depth 5 here and
//! needs consistently oriented normals, which a completed cloud does not have.
//!
//! The mesh is closed (every edge is used an even number of times) but not
//! always manifold: where two sheets of the surface pass through one grid
//! cell, surface nets joins them along edges used four times (under 1 % of
//! the edges of a sampled box). Colliders (convex hulls, V-HACD) and ray
//! casts do not mind. A closed surface comes out `offset` (default one voxel) outside the
//! points, give or take half a voxel. Units: metres.

use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{SurfaceNetsBuffer, surface_nets};
use nalgebra::{Point3, Vector3};

use crate::error::{CloudError, Result};
use crate::kdtree::KdTree;
use crate::mesh::TriangleMesh;

/// Parameters of [`alpha_hull_mesh`]; `None` fields are derived from the cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaHullConfig {
    /// Ball radius α, metres. Default: [`AlphaHullConfig::ALPHA_SPACINGS`] times
    /// the cloud's median nearest-neighbour distance, so gaps of a few point
    /// spacings close and concavities wider than that stay open.
    pub alpha_m: Option<f32>,
    /// Voxel size h, metres. Default α/4, enlarged if the grid would exceed
    /// [`AlphaHullConfig::max_nodes_per_axis`].
    pub voxel_m: Option<f32>,
    /// The surface is pushed this far outwards, metres, so that a one-sided
    /// patch (a partial view) becomes a shell about twice as thick instead of
    /// vanishing between grid nodes. Default: h.
    pub offset_m: Option<f32>,
    /// Grid size cap along each axis.
    pub max_nodes_per_axis: usize,
    /// Rounds of Taubin smoothing (λ = 0.5, μ = −0.53) of the extracted
    /// surface. Surface nets leaves voxel-scale ripples whose normals swing by
    /// tens of degrees, more than a friction cone allows; Taubin's pairs of
    /// shrinking and inflating steps remove them without shrinking the shape.
    pub smoothing_iterations: usize,
}

impl AlphaHullConfig {
    /// Default α in median nearest-neighbour spacings.
    pub const ALPHA_SPACINGS: f32 = 4.0;
}

impl Default for AlphaHullConfig {
    fn default() -> Self {
        AlphaHullConfig {
            alpha_m: None,
            voxel_m: None,
            offset_m: None,
            max_nodes_per_axis: 160,
            smoothing_iterations: 10,
        }
    }
}

/// The values [`alpha_hull_mesh`] used, for reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaHullReport {
    /// Ball radius α used, metres.
    pub alpha_m: f32,
    /// Voxel size h used, metres.
    pub voxel_m: f32,
    /// Outward offset of the surface used, metres.
    pub offset_m: f32,
    /// Grid nodes along x, y, z.
    pub nodes: [usize; 3],
}

/// The α-hull of `points` (metres) as a closed triangle mesh, outward-facing
/// triangles (counter-clockwise seen from outside, positive
/// [`TriangleMesh::signed_volume`]). See the module documentation.
pub fn alpha_hull_mesh(
    points: &[Point3<f32>],
    config: &AlphaHullConfig,
) -> Result<(TriangleMesh, AlphaHullReport)> {
    if points.is_empty() {
        return Err(CloudError::Empty {
            operation: "alpha_hull_mesh",
        });
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(CloudError::NonFinite {
            what: "point",
            index: i,
        });
    }
    let tree = KdTree::build(points);
    let alpha = match config.alpha_m {
        Some(a) if a.is_finite() && a > 0.0 => a,
        Some(a) => return Err(CloudError::invalid("alpha_m", format!("{a} must be > 0"))),
        None => AlphaHullConfig::ALPHA_SPACINGS * median_spacing(points, &tree)?,
    };
    if config.max_nodes_per_axis < 8 {
        return Err(CloudError::invalid(
            "max_nodes_per_axis",
            format!("{} must be at least 8", config.max_nodes_per_axis),
        ));
    }
    let (lo, hi) = bounds(points);
    // Padding: α plus three voxels, so the border is free and the band fits.
    let mut h = match config.voxel_m {
        Some(v) if v.is_finite() && v > 0.0 => v,
        Some(v) => return Err(CloudError::invalid("voxel_m", format!("{v} must be > 0"))),
        None => alpha / 4.0,
    };
    let extent = hi - lo;
    let max_extent = extent.max();
    let cap = config.max_nodes_per_axis as f32;
    if (max_extent + 2.0 * alpha) / h + 7.0 > cap {
        h = (max_extent + 2.0 * alpha) / (cap - 7.0);
    }
    let offset = match config.offset_m {
        Some(t) if t.is_finite() && t >= 0.0 && t < alpha => t,
        Some(t) => {
            return Err(CloudError::invalid(
                "offset_m",
                format!("{t} must be in [0, α = {alpha})"),
            ));
        }
        None => h,
    };
    let pad = alpha + 3.0 * h;
    let origin = lo - Vector3::repeat(pad);
    let dims: [usize; 3] =
        std::array::from_fn(|a| ((extent[a] + 2.0 * pad) / h).ceil() as usize + 1);
    let grid = Grid { origin, h, dims };

    let d_points = grid.point_distance_band(points, alpha + 2.0 * h);
    let outside = grid.outside_free(&d_points, alpha);
    let d_free = grid.distance_to(&outside);
    // Grid nodes see the free region's boundary half a voxel late on
    // average, so `α + h/2` would be the unbiased level; `offset` lowers it.
    let level = alpha + h / 2.0 - offset;
    // Surface nets: negative inside.
    let sdf: Vec<f32> = d_free.iter().map(|&df| level - df).collect();
    let mut mesh = grid.extract(&sdf)?;
    if config.smoothing_iterations > 0 {
        mesh = taubin_smooth(mesh, config.smoothing_iterations)?;
    }
    Ok((
        mesh,
        AlphaHullReport {
            alpha_m: alpha,
            voxel_m: h,
            offset_m: offset,
            nodes: dims,
        },
    ))
}

/// Median distance from each point to its nearest other point (metres).
fn median_spacing(points: &[Point3<f32>], tree: &KdTree) -> Result<f32> {
    let mut d: Vec<f32> = points
        .iter()
        .filter_map(|p| {
            tree.knn(p, 2)
                .into_iter()
                .map(|(_, d2)| d2)
                .find(|&d2| d2 > 0.0)
                .map(f32::sqrt)
        })
        .collect();
    if d.is_empty() {
        return Err(CloudError::invalid(
            "points",
            "all points coincide; give alpha_m explicitly",
        ));
    }
    d.sort_by(f32::total_cmp);
    Ok(d[d.len() / 2])
}

fn bounds(points: &[Point3<f32>]) -> (Vector3<f32>, Vector3<f32>) {
    let mut lo = Vector3::repeat(f32::INFINITY);
    let mut hi = Vector3::repeat(f32::NEG_INFINITY);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo, hi)
}

struct Grid {
    origin: Vector3<f32>,
    h: f32,
    dims: [usize; 3],
}

impl Grid {
    fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// x fastest, as `RuntimeShape::linearize`.
    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    fn node(&self, i: usize, j: usize, k: usize) -> Vector3<f32> {
        self.origin + Vector3::new(i as f32, j as f32, k as f32) * self.h
    }

    /// Exact distance to the nearest point for nodes within `band` of one,
    /// infinity elsewhere.
    fn point_distance_band(&self, points: &[Point3<f32>], band: f32) -> Vec<f32> {
        let mut d = vec![f32::INFINITY; self.len()];
        let r = (band / self.h).ceil() as isize;
        for p in points {
            let c = (p.coords - self.origin) / self.h;
            let (ci, cj, ck) = (
                c.x.round() as isize,
                c.y.round() as isize,
                c.z.round() as isize,
            );
            for k in (ck - r).max(0)..=(ck + r).min(self.dims[2] as isize - 1) {
                for j in (cj - r).max(0)..=(cj + r).min(self.dims[1] as isize - 1) {
                    for i in (ci - r).max(0)..=(ci + r).min(self.dims[0] as isize - 1) {
                        let (i, j, k) = (i as usize, j as usize, k as usize);
                        let dist = (self.node(i, j, k) - p.coords).norm();
                        let slot = &mut d[self.index(i, j, k)];
                        if dist < *slot {
                            *slot = dist;
                        }
                    }
                }
            }
        }
        d
    }

    /// Nodes farther than `alpha` from every point and 6-connected to the
    /// grid border through such nodes.
    fn outside_free(&self, d_points: &[f32], alpha: f32) -> Vec<bool> {
        let [nx, ny, nz] = self.dims;
        let free = |idx: usize| d_points[idx] > alpha;
        let mut outside = vec![false; self.len()];
        let mut stack = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let border =
                        i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
                    let idx = self.index(i, j, k);
                    if border && free(idx) && !outside[idx] {
                        outside[idx] = true;
                        stack.push((i, j, k));
                    }
                }
            }
        }
        while let Some((i, j, k)) = stack.pop() {
            let mut visit = |i: usize, j: usize, k: usize| {
                let idx = self.index(i, j, k);
                if !outside[idx] && free(idx) {
                    outside[idx] = true;
                    stack.push((i, j, k));
                }
            };
            if i > 0 {
                visit(i - 1, j, k);
            }
            if i + 1 < nx {
                visit(i + 1, j, k);
            }
            if j > 0 {
                visit(i, j - 1, k);
            }
            if j + 1 < ny {
                visit(i, j + 1, k);
            }
            if k > 0 {
                visit(i, j, k - 1);
            }
            if k + 1 < nz {
                visit(i, j, k + 1);
            }
        }
        outside
    }

    /// Euclidean distance (metres) from every node to the nearest `seed` node.
    fn distance_to(&self, seeds: &[bool]) -> Vec<f32> {
        let mut f: Vec<f32> = seeds
            .iter()
            .map(|&s| if s { 0.0 } else { f32::INFINITY })
            .collect();
        let [nx, ny, nz] = self.dims;
        let mut line = Vec::new();
        let mut out = Vec::new();
        // Along x, then y, then z: squared distances in voxel units.
        for axis in 0..3 {
            let (n, stride) = match axis {
                0 => (nx, 1),
                1 => (ny, nx),
                _ => (nz, nx * ny),
            };
            let starts: Vec<usize> = (0..self.len())
                .filter(|&idx| {
                    let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
                    match axis {
                        0 => i == 0,
                        1 => j == 0,
                        _ => k == 0,
                    }
                })
                .collect();
            for s in starts {
                line.clear();
                line.extend((0..n).map(|t| f[s + t * stride]));
                squared_distance_transform_1d(&line, &mut out);
                for (t, v) in out.iter().enumerate() {
                    f[s + t * stride] = *v;
                }
            }
        }
        f.iter().map(|&d2| d2.sqrt() * self.h).collect()
    }

    fn extract(&self, sdf: &[f32]) -> Result<TriangleMesh> {
        let shape = RuntimeShape::<u32, 3>::new(self.dims.map(|d| d as u32));
        debug_assert_eq!(shape.size() as usize, sdf.len());
        let mut buffer = SurfaceNetsBuffer::default();
        let max = self.dims.map(|d| d as u32 - 1);
        surface_nets(sdf, &shape, [0; 3], max, &mut buffer);
        if buffer.indices.is_empty() {
            return Err(CloudError::invalid(
                "points",
                "the α-hull is empty (α too small for the grid?)",
            ));
        }
        let vertices = buffer
            .positions
            .iter()
            .map(|p| Point3::from(self.origin + Vector3::new(p[0], p[1], p[2]) * self.h))
            .collect();
        // fast-surface-nets winds quads so that normals point towards
        // increasing SDF (outside); check below and flip if not.
        let triangles: Vec<[u32; 3]> = buffer
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        let mut mesh = TriangleMesh::new(vertices, triangles)?;
        if mesh.signed_volume() < 0.0 {
            let (v, t) = mesh.into_parts();
            mesh = TriangleMesh::new(v, t.into_iter().map(|[a, b, c]| [a, c, b]).collect())?;
        }
        Ok(mesh)
    }
}

/// Taubin's λ|μ smoothing: each round moves every vertex λ = 0.5 of the way
/// to its neighbours' mean, then μ = −0.53 of the way back (a low-pass filter
/// that, unlike plain Laplacian smoothing, keeps the volume).
fn taubin_smooth(mesh: TriangleMesh, iterations: usize) -> Result<TriangleMesh> {
    let (mut vertices, triangles) = mesh.into_parts();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); vertices.len()];
    for t in &triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
        }
    }
    for n in &mut neighbours {
        n.sort_unstable();
        n.dedup();
    }
    let mut next = vertices.clone();
    for _ in 0..iterations {
        for factor in [0.5_f32, -0.53] {
            for (i, n) in neighbours.iter().enumerate() {
                if n.is_empty() {
                    continue;
                }
                let mean = n
                    .iter()
                    .fold(Vector3::zeros(), |s, &j| s + vertices[j as usize].coords)
                    / n.len() as f32;
                next[i] = vertices[i] + (mean - vertices[i].coords) * factor;
            }
            std::mem::swap(&mut vertices, &mut next);
        }
    }
    TriangleMesh::new(vertices, triangles)
}

/// Felzenszwalb–Huttenlocher lower envelope of parabolas: `out[q] =
/// min_p (f[p] + (q − p)²)` for a line `f` of squared distances (infinity
/// where unset).
fn squared_distance_transform_1d(f: &[f32], out: &mut Vec<f32>) {
    let n = f.len();
    out.clear();
    out.resize(n, f32::INFINITY);
    // Vertices of the envelope (indices with finite f) and their boundaries.
    let mut v: Vec<usize> = Vec::with_capacity(n);
    let mut z: Vec<f32> = Vec::with_capacity(n + 1);
    for q in 0..n {
        if !f[q].is_finite() {
            continue;
        }
        let fq = f[q] + (q * q) as f32;
        loop {
            let Some(&p) = v.last() else {
                v.push(q);
                z.clear();
                z.push(f32::NEG_INFINITY);
                break;
            };
            let s = (fq - (f[p] + (p * p) as f32)) / (2.0 * (q as f32 - p as f32));
            if s <= *z.last().unwrap_or(&f32::NEG_INFINITY) && v.len() > 1 {
                v.pop();
                z.pop();
                continue;
            }
            v.push(q);
            z.push(s);
            break;
        }
    }
    if v.is_empty() {
        return;
    }
    let mut k = 0;
    for (q, slot) in out.iter_mut().enumerate() {
        while k + 1 < v.len() && z[k + 1] < q as f32 {
            k += 1;
        }
        let p = v[k];
        let d = q as f32 - p as f32;
        *slot = f[p] + d * d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dimensional_transform_matches_brute_force() {
        let inf = f32::INFINITY;
        let lines: [&[f32]; 5] = [
            &[inf, 0.0, inf, inf, inf, 0.0, inf],
            &[0.0, inf, inf, inf, inf, inf, inf, inf],
            &[inf, inf, inf],
            &[4.0, inf, 1.0, inf, 0.0, 9.0, inf],
            &[0.0],
        ];
        let mut out = Vec::new();
        for f in lines {
            squared_distance_transform_1d(f, &mut out);
            for (q, &got) in out.iter().enumerate() {
                let want = f
                    .iter()
                    .enumerate()
                    .map(|(p, &fp)| fp + ((q as f32 - p as f32).powi(2)))
                    .fold(inf, f32::min);
                assert_eq!(got, want, "line {f:?} at {q}");
            }
        }
    }

    #[test]
    fn grid_distance_transform_matches_brute_force() {
        let grid = Grid {
            origin: Vector3::zeros(),
            h: 0.5,
            dims: [7, 5, 6],
        };
        let mut seeds = vec![false; grid.len()];
        for idx in [3usize, 40, 101, 177] {
            seeds[idx] = true;
        }
        let d = grid.distance_to(&seeds);
        let coords = |idx: usize| {
            let [nx, ny, _] = grid.dims;
            grid.node(idx % nx, (idx / nx) % ny, idx / (nx * ny))
        };
        for (idx, &got) in d.iter().enumerate() {
            let want = (0..grid.len())
                .filter(|&s| seeds[s])
                .map(|s| (coords(s) - coords(idx)).norm())
                .fold(f32::INFINITY, f32::min);
            assert!((got - want).abs() < 1e-5, "{idx}: {got} vs {want}");
        }
    }
}
