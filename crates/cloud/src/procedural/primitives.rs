//! Mesh builders shared by the procedural objects: lathe (surface of revolution
//! with elliptical or superelliptical rings), tube sweep along a centreline,
//! polygon and annulus extrusion, cuboids, and a bridge that stitches two
//! boundary loops so parts can be joined into one closed surface.
//!
//! Every builder emits outward-facing counter-clockwise triangles and, given the
//! documented input conventions, a closed surface (or one with exactly the open
//! loops it returns). Units are whatever the caller's coordinates are (metres in
//! this crate).

use std::f32::consts::TAU;

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use crate::error::{CloudError, Result};
use crate::mesh::{FaceDiagonal, TriangleMesh};

/// Accumulates vertices and triangles; parts are appended into one builder and
/// indices stay valid because nothing is ever removed.
#[derive(Debug, Default, Clone)]
pub(crate) struct MeshBuilder {
    vertices: Vec<Point3<f32>>,
    triangles: Vec<[u32; 3]>,
}

impl MeshBuilder {
    pub(crate) fn new() -> Self {
        Self::default()
    }

    pub(crate) fn vertex(&mut self, p: Point3<f32>) -> u32 {
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    pub(crate) fn vertex_count(&self) -> u32 {
        self.vertices.len() as u32
    }

    pub(crate) fn position(&self, v: u32) -> Point3<f32> {
        self.vertices[v as usize]
    }

    pub(crate) fn set_position(&mut self, v: u32, p: Point3<f32>) {
        self.vertices[v as usize] = p;
    }

    pub(crate) fn triangle(&mut self, a: u32, b: u32, c: u32) {
        self.triangles.push([a, b, c]);
    }

    /// A planar-ish quad given counter-clockwise as seen from outside.
    pub(crate) fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.triangle(a, b, c);
        self.triangle(a, c, d);
    }

    /// Moves every vertex from `first` on (the part built since `first` was
    /// [`MeshBuilder::vertex_count`]). Rigid motions keep the orientation.
    pub(crate) fn transform_from(&mut self, first: u32, pose: &Isometry3<f32>) {
        for v in &mut self.vertices[first as usize..] {
            *v = pose * *v;
        }
    }

    /// Moves everything so the lowest point is at z = 0 and the xy bounding box
    /// is centred on the origin: the base frame of objects with no axis.
    pub(crate) fn centre_on_base(&mut self) {
        if let Some((lo, hi)) = crate::point_cloud::aabb(&self.vertices) {
            let offset = Vector3::new(-(lo.x + hi.x) / 2.0, -(lo.y + hi.y) / 2.0, -lo.z);
            for v in &mut self.vertices {
                *v += offset;
            }
        }
    }

    /// Whether some triangle walks the directed edge `a → b`.
    fn has_directed_edge(&self, a: u32, b: u32) -> bool {
        self.triangles
            .iter()
            .any(|t| (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b))
    }

    /// Validates indices and finiteness (non-finite vertices come from bad
    /// parameters, which must surface as an error, not a panic).
    pub(crate) fn build(self) -> Result<TriangleMesh> {
        TriangleMesh::new(self.vertices, self.triangles)
    }
}

/// One ring of a lathe: the cross-section at height `z` is the superellipse
/// `|x/rx|^e + |y/ry|^e = 1` (`e = 2`: an ellipse; larger: a rounded
/// rectangle). `rx = ry = 0` is a pole on the axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ring {
    pub rx: f32,
    pub ry: f32,
    pub z: f32,
    pub exponent: f32,
}

impl Ring {
    pub(crate) fn circle(r: f32, z: f32) -> Self {
        Ring {
            rx: r,
            ry: r,
            z,
            exponent: 2.0,
        }
    }

    fn is_pole(&self) -> bool {
        self.rx == 0.0 && self.ry == 0.0
    }
}

/// Superellipse point at angle `theta` (counter-clockwise about +z).
fn superellipse(rx: f32, ry: f32, exponent: f32, theta: f32) -> (f32, f32) {
    let (s, c) = theta.sin_cos();
    let p = 2.0 / exponent;
    (
        rx * c.signum() * c.abs().powf(p),
        ry * s.signum() * s.abs().powf(p),
    )
}

/// Vertex indices of one ring, or one vertex for a pole.
pub(crate) type RingVertices = Vec<u32>;

/// Index of column `j` (taken modulo the ring size) of a ring; a pole answers
/// its single vertex for every column.
pub(crate) fn ring_vertex(ring: &RingVertices, j: isize) -> u32 {
    let n = ring.len() as isize;
    ring[j.rem_euclid(n) as usize]
}

/// Connects consecutive rings into a band of quads (or fans where a ring is a
/// pole). Rings must run so that (ring direction) × (next-ring direction)
/// points outward; `skip(i, j)` leaves out the quad between rings `i`, `i + 1`
/// and columns `j`, `j + 1`, leaving a hole whose boundary the caller stitches.
pub(crate) fn loft(
    b: &mut MeshBuilder,
    rings: &[RingVertices],
    skip: impl Fn(usize, usize) -> bool,
) {
    for (i, pair) in rings.windows(2).enumerate() {
        let (lo, hi) = (&pair[0], &pair[1]);
        let n = lo.len().max(hi.len());
        if lo.len() == 1 && hi.len() == 1 {
            continue;
        }
        for j in 0..n {
            if skip(i, j) {
                continue;
            }
            let (j0, j1) = (j as isize, j as isize + 1);
            let (a, bb) = (ring_vertex(lo, j0), ring_vertex(lo, j1));
            let (c, d) = (ring_vertex(hi, j1), ring_vertex(hi, j0));
            if lo.len() == 1 {
                b.triangle(a, c, d);
            } else if hi.len() == 1 {
                b.triangle(a, bb, c);
            } else {
                b.quad(a, bb, c, d);
            }
        }
    }
}

/// Surface of revolution about +z. `profile` runs from a pole at the bottom to a
/// pole at the top with the material on its left in the (r, z) half-plane
/// (counter-clockwise around the solid's meridian section), which makes the
/// triangles face outward. Returns each ring's vertices.
pub(crate) fn lathe(
    b: &mut MeshBuilder,
    profile: &[Ring],
    segments: usize,
    skip: impl Fn(usize, usize) -> bool,
) -> Vec<RingVertices> {
    let rings: Vec<RingVertices> = profile
        .iter()
        .map(|ring| {
            if ring.is_pole() {
                vec![b.vertex(Point3::new(0.0, 0.0, ring.z))]
            } else {
                (0..segments)
                    .map(|j| {
                        let theta = TAU * j as f32 / segments as f32;
                        let (x, y) = superellipse(ring.rx, ring.ry, ring.exponent, theta);
                        b.vertex(Point3::new(x, y, ring.z))
                    })
                    .collect()
            }
        })
        .collect();
    loft(b, &rings, skip);
    rings
}

/// One centreline sample of a tube sweep: the cross-section is the ellipse with
/// half-axis `a` along the transported normal and `b` along the binormal.
/// `a = b = 0` at the first or last sample is a pole (a rounded or flat end,
/// depending on where it sits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SweepSample {
    pub centre: Point3<f32>,
    pub a: f32,
    pub b: f32,
}

/// Sweeps an elliptical tube along `path`. The frame is transported along the
/// path (projection method) starting from `normal_hint` made perpendicular to the
/// first tangent, so there is no twist on smooth paths. Ends without a pole are
/// left open; their rings come back as (first, last) for stitching.
pub(crate) fn sweep(
    b: &mut MeshBuilder,
    path: &[SweepSample],
    segments: usize,
    normal_hint: Vector3<f32>,
) -> (RingVertices, RingVertices) {
    let n = path.len();
    let tangent_at = |k: usize| {
        let lo = k.saturating_sub(1);
        let hi = (k + 1).min(n - 1);
        (path[hi].centre - path[lo].centre).try_normalize(1e-12)
    };
    let mut tangent = (0..n).find_map(tangent_at).unwrap_or_else(Vector3::z);
    let mut normal = perpendicular(&tangent, &normal_hint);
    let mut rings = Vec::with_capacity(n);
    for (k, s) in path.iter().enumerate() {
        if let Some(t) = tangent_at(k) {
            tangent = t;
        }
        normal = perpendicular(&tangent, &normal);
        let binormal = tangent.cross(&normal);
        if s.a == 0.0 && s.b == 0.0 && (k == 0 || k == n - 1) {
            rings.push(vec![b.vertex(s.centre)]);
            continue;
        }
        rings.push(
            (0..segments)
                .map(|j| {
                    let (sin, cos) = (TAU * j as f32 / segments as f32).sin_cos();
                    b.vertex(s.centre + normal * (s.a * cos) + binormal * (s.b * sin))
                })
                .collect(),
        );
    }
    loft(b, &rings, |_, _| false);
    let first = rings.first().cloned().unwrap_or_default();
    let last = rings.last().cloned().unwrap_or_default();
    (first, last)
}

/// The part of `hint` perpendicular to `axis`, normalised; any perpendicular when
/// `hint` is (nearly) parallel.
fn perpendicular(axis: &Vector3<f32>, hint: &Vector3<f32>) -> Vector3<f32> {
    let candidates = [*hint, Vector3::x(), Vector3::y(), Vector3::z()];
    candidates
        .iter()
        .find_map(|h| (h - axis * axis.dot(h)).try_normalize(1e-3))
        .unwrap_or_else(Vector3::x)
}

/// Closed box with corners `min`, `max`, each face split along `diagonal`.
pub(crate) fn cuboid(
    b: &mut MeshBuilder,
    min: Point3<f32>,
    max: Point3<f32>,
    diagonal: FaceDiagonal,
) {
    let v: Vec<u32> = (0..8)
        .map(|i| {
            b.vertex(Point3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            ))
        })
        .collect();
    // Corner i has bit 0 = x, bit 1 = y, bit 2 = z; each face counter-clockwise
    // seen from outside, starting at its lowest corner so that a–c is its
    // min–max diagonal.
    for [a, bb, c, d] in [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ] {
        let halves = match diagonal {
            FaceDiagonal::MinMax => [[a, bb, c], [a, c, d]],
            FaceDiagonal::Mixed => [[a, bb, d], [bb, c, d]],
        };
        // Each triangle starts at its lowest corner: the meshes that datasets were
        // rendered from list them so, and the rasteriser's rounding depends on it.
        for t in halves {
            let first = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            let [p, q, r] = [0, 1, 2].map(|k| v[t[(first + k) % 3]]);
            b.triangle(p, q, r);
        }
    }
}

/// Twice the signed area of a 2-D polygon (positive when counter-clockwise).
pub(crate) fn polygon_area2(poly: &[Point2<f32>]) -> f32 {
    (0..poly.len())
        .map(|i| {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            p.x * q.y - q.x * p.y
        })
        .sum()
}

fn cross2(o: Point2<f32>, a: Point2<f32>, b: Point2<f32>) -> f32 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Ear-clipping triangulation of a simple counter-clockwise polygon; triangles
/// come back counter-clockwise as index triples into `poly`.
pub(crate) fn triangulate_polygon(poly: &[Point2<f32>]) -> Result<Vec<[usize; 3]>> {
    if poly.len() < 3 || polygon_area2(poly) <= 0.0 {
        return Err(CloudError::invalid(
            "polygon",
            format!(
                "needs at least 3 vertices in counter-clockwise order (got {} with signed area {})",
                poly.len(),
                polygon_area2(poly) / 2.0
            ),
        ));
    }
    let mut remaining: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::with_capacity(poly.len() - 2);
    while remaining.len() > 3 {
        let m = remaining.len();
        let ear = (0..m).find(|&i| {
            let (ia, ib, ic) = (
                remaining[(i + m - 1) % m],
                remaining[i],
                remaining[(i + 1) % m],
            );
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross2(a, b, c) <= 0.0 {
                return false;
            }
            remaining.iter().all(|&k| {
                k == ia
                    || k == ib
                    || k == ic
                    || cross2(a, b, poly[k]) < 0.0
                    || cross2(b, c, poly[k]) < 0.0
                    || cross2(c, a, poly[k]) < 0.0
            })
        });
        let Some(i) = ear else {
            return Err(CloudError::invalid(
                "polygon",
                "is not simple (no ear left to clip)",
            ));
        };
        out.push([
            remaining[(i + m - 1) % m],
            remaining[i],
            remaining[(i + 1) % m],
        ]);
        remaining.remove(i);
    }
    out.push([remaining[0], remaining[1], remaining[2]]);
    Ok(out)
}

/// Prism over a simple counter-clockwise polygon in the xy-plane, from `z0` to
/// `z1 > z0`.
pub(crate) fn extrude_polygon(
    b: &mut MeshBuilder,
    poly: &[Point2<f32>],
    z0: f32,
    z1: f32,
) -> Result<()> {
    let caps = triangulate_polygon(poly)?;
    let bottom: Vec<u32> = poly
        .iter()
        .map(|p| b.vertex(Point3::new(p.x, p.y, z0)))
        .collect();
    let top: Vec<u32> = poly
        .iter()
        .map(|p| b.vertex(Point3::new(p.x, p.y, z1)))
        .collect();
    for [i, j, k] in caps {
        b.triangle(top[i], top[j], top[k]);
        b.triangle(bottom[k], bottom[j], bottom[i]);
    }
    let n = poly.len();
    for i in 0..n {
        let j = (i + 1) % n;
        b.quad(bottom[i], bottom[j], top[j], top[i]);
    }
    Ok(())
}

/// A flat ring (washer) between two counter-clockwise loops of equal length in
/// the xy-plane, `outer` enclosing `inner`, from `z0` to `z1 > z0`.
pub(crate) fn extrude_annulus(
    b: &mut MeshBuilder,
    outer: &[Point2<f32>],
    inner: &[Point2<f32>],
    z0: f32,
    z1: f32,
) {
    let lift = |b: &mut MeshBuilder, loop_: &[Point2<f32>], z: f32| -> Vec<u32> {
        loop_
            .iter()
            .map(|p| b.vertex(Point3::new(p.x, p.y, z)))
            .collect()
    };
    let (ob, ot) = (lift(b, outer, z0), lift(b, outer, z1));
    let (ib, it) = (lift(b, inner, z0), lift(b, inner, z1));
    let n = outer.len().min(inner.len());
    for i in 0..n {
        let j = (i + 1) % n;
        b.quad(ot[i], ot[j], it[j], it[i]);
        b.quad(ob[j], ob[i], ib[i], ib[j]);
        b.quad(ob[i], ob[j], ot[j], ot[i]);
        b.quad(ib[j], ib[i], it[i], it[j]);
    }
}

/// Orders a boundary loop so the existing triangles walk `loop[k] → loop[k+1]`.
fn orient_boundary(b: &MeshBuilder, loop_: &[u32]) -> Result<Vec<u32>> {
    let (first, second) = (loop_[0], loop_[1]);
    if b.has_directed_edge(first, second) {
        Ok(loop_.to_vec())
    } else if b.has_directed_edge(second, first) {
        let mut reversed = vec![first];
        reversed.extend(loop_[1..].iter().rev());
        Ok(reversed)
    } else {
        Err(CloudError::invalid(
            "bridge loop",
            format!("vertices {first} and {second} share no triangle edge"),
        ))
    }
}

/// Stitches two open boundary loops of the mesh built so far with a band of
/// triangles, turning two holes into one tube-like join. Both loops must be
/// boundaries (each edge used by one triangle) and star-shaped around the line
/// through `centre` along `axis`; their winding is read from the mesh, so the
/// band's orientation agrees with the parts it joins. Vertices are merged in
/// order of their angle about that line, which keeps every band triangle
/// spanning a thin wedge: no folds, whatever the two loops' vertex counts.
pub(crate) fn bridge(
    b: &mut MeshBuilder,
    loop_a: &[u32],
    loop_b: &[u32],
    centre: Point3<f32>,
    axis: Vector3<f32>,
) -> Result<()> {
    if loop_a.len() < 3 || loop_b.len() < 3 {
        return Err(CloudError::invalid(
            "bridge loop",
            "needs at least 3 vertices",
        ));
    }
    let axis = axis
        .try_normalize(1e-12)
        .ok_or_else(|| CloudError::invalid("bridge axis", "is zero"))?;
    let e1 = perpendicular(&axis, &Vector3::x());
    let e2 = axis.cross(&e1);
    let angle = |v: u32| {
        let d = b.position(v) - centre;
        d.dot(&e2).atan2(d.dot(&e1))
    };
    let a = orient_boundary(b, loop_a)?;
    // The band walks each existing edge backwards: A forwards with its edges
    // reversed, B in reverse order; both then turn the same way about the axis.
    let mut b_rev: Vec<u32> = orient_boundary(b, loop_b)?.into_iter().rev().collect();
    let turn: f32 = (0..a.len())
        .map(|i| {
            let (p, q) = (angle(a[i]), angle(a[(i + 1) % a.len()]));
            (q - p + std::f32::consts::PI).rem_euclid(TAU) - std::f32::consts::PI
        })
        .sum();
    let sense = if turn >= 0.0 { 1.0 } else { -1.0 };
    let start = angle(a[0]);
    let progress = |v: u32| (sense * (angle(v) - start)).rem_euclid(TAU);
    let first_b = (0..b_rev.len())
        .min_by(|&i, &j| progress(b_rev[i]).total_cmp(&progress(b_rev[j])))
        .unwrap_or(0);
    b_rev.rotate_left(first_b);
    let fa: Vec<f32> = (0..=a.len())
        .map(|i| {
            if i == a.len() {
                TAU
            } else if i == 0 {
                0.0
            } else {
                progress(a[i])
            }
        })
        .collect();
    let fb: Vec<f32> = (0..=b_rev.len())
        .map(|k| progress(b_rev[k % b_rev.len()]) + if k == b_rev.len() { TAU } else { 0.0 })
        .collect();
    let (m, n) = (a.len(), b_rev.len());
    let (mut i, mut k) = (0, 0);
    while i < m || k < n {
        let advance_a = k == n || (i < m && fa[i + 1] <= fb[k + 1]);
        if advance_a {
            b.triangle(a[(i + 1) % m], a[i], b_rev[k % n]);
            i += 1;
        } else {
            b.triangle(b_rev[k], b_rev[(k + 1) % n], a[i % m]);
            k += 1;
        }
    }
    Ok(())
}

/// Undirected edges used by other than exactly two triangles, and directed
/// edges used more than once (an inconsistently oriented pair). Both empty means
/// closed and consistently oriented.
#[cfg(test)]
pub(crate) fn manifold_defects(mesh: &TriangleMesh) -> (usize, usize) {
    use std::collections::{HashMap, HashSet};
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    let mut directed: HashSet<(u32, u32)> = HashSet::new();
    let mut repeated = 0;
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
            if !directed.insert((a, b)) {
                repeated += 1;
            }
        }
    }
    (undirected.values().filter(|&&c| c != 2).count(), repeated)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lathe_cylinder_matches_polygon_prism_volume() {
        let mut b = MeshBuilder::new();
        let (r, h, n) = (0.5f32, 2.0f32, 24usize);
        lathe(
            &mut b,
            &[
                Ring::circle(0.0, 0.0),
                Ring::circle(r, 0.0),
                Ring::circle(r, h),
                Ring::circle(0.0, h),
            ],
            n,
            |_, _| false,
        );
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        let polygon_area = 0.5 * n as f64 * (r as f64).powi(2) * (TAU as f64 / n as f64).sin();
        assert!((mesh.signed_volume() - polygon_area * h as f64).abs() < 1e-5);
    }

    #[test]
    fn ear_clipping_covers_a_non_convex_polygon_exactly() {
        // An L: area 3 of a 2x2 square missing one unit corner.
        let l = [(0., 0.), (2., 0.), (2., 1.), (1., 1.), (1., 2.), (0., 2.)]
            .map(|(x, y)| Point2::new(x, y));
        let tris = triangulate_polygon(&l).unwrap();
        assert_eq!(tris.len(), 4);
        let area: f32 = tris
            .iter()
            .map(|&[i, j, k]| cross2(l[i], l[j], l[k]) / 2.0)
            .inspect(|&a| assert!(a > 0.0))
            .sum();
        assert!((area - 3.0).abs() < 1e-6);
        let mut b = MeshBuilder::new();
        extrude_polygon(&mut b, &l, 0.0, 0.5).unwrap();
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        assert!((mesh.signed_volume() - 1.5).abs() < 1e-6);
        let mut cw = l;
        cw.reverse();
        assert_err!(
            triangulate_polygon(&cw),
            crate::CloudError::InvalidParameter { .. }
        );
    }

    #[test]
    fn annulus_volume_is_outer_minus_inner() {
        let square = |s: f32| [(-s, -s), (s, -s), (s, s), (-s, s)].map(|(x, y)| Point2::new(x, y));
        let mut b = MeshBuilder::new();
        extrude_annulus(&mut b, &square(2.0), &square(1.0), 0.0, 1.0);
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        assert!((mesh.signed_volume() - 12.0).abs() < 1e-6);
    }

    #[test]
    fn cuboid_and_capped_sweep_are_closed_and_outward() {
        let mut b = MeshBuilder::new();
        cuboid(
            &mut b,
            Point3::new(0., 0., 0.),
            Point3::new(1., 2., 3.),
            FaceDiagonal::MinMax,
        );
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        assert!((mesh.signed_volume() - 6.0).abs() < 1e-6);

        // A straight capped tube is an elliptic prism: volume n/2 a b sin(2π/n) L.
        let (a, bb, len, n) = (0.3f32, 0.2f32, 2.0f32, 32usize);
        let s = |z: f32, a: f32, b: f32| SweepSample {
            centre: Point3::new(0., 0., z),
            a,
            b,
        };
        let mut b = MeshBuilder::new();
        sweep(
            &mut b,
            &[s(0., 0., 0.), s(0., a, bb), s(len, a, bb), s(len, 0., 0.)],
            n,
            Vector3::x(),
        );
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        let expected =
            0.5 * n as f64 * (a * bb) as f64 * (TAU as f64 / n as f64).sin() * len as f64;
        assert!(
            (mesh.signed_volume() - expected).abs() < 1e-5,
            "{}",
            mesh.signed_volume()
        );
    }

    #[test]
    fn bridging_two_open_tubes_closes_them_into_one() {
        // Two open cylinders along z, [0,1] and [2,3], each capped at its far end;
        // the bridge joins them into a closed can from 0 to 3.
        let s = |z: f32, r: f32| SweepSample {
            centre: Point3::new(0., 0., z),
            a: r,
            b: r,
        };
        let mut b = MeshBuilder::new();
        let (_, open_low) = sweep(&mut b, &[s(0., 0.), s(0., 1.), s(1., 1.)], 16, Vector3::x());
        let (open_high, _) = sweep(&mut b, &[s(2., 1.), s(3., 1.), s(3., 0.)], 12, Vector3::x());
        let before = b.clone().build().unwrap();
        assert!(manifold_defects(&before).0 > 0);
        bridge(
            &mut b,
            &open_low,
            &open_high,
            Point3::origin(),
            Vector3::z(),
        )
        .unwrap();
        let mesh = b.build().unwrap();
        assert_eq!(manifold_defects(&mesh), (0, 0));
        assert!(mesh.signed_volume() > 0.0);
        assert!(mesh.signed_volume() < 3.0 * std::f64::consts::PI);
        assert!(mesh.signed_volume() > 2.5);
    }
}
