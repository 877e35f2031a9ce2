//! [`TriangleMesh`]: an indexed triangle mesh in metres.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{CloudError, Result};
use crate::point_cloud::{aabb, check_finite_points};

/// Which diagonal of each face a box's two triangles share
/// ([`TriangleMesh::axis_aligned_box`]). Both give the same closed surface; the
/// choice only matters where results must repeat bit for bit, as rasterised depth
/// does.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum FaceDiagonal {
    /// The diagonal from the face's corner with both in-plane coordinates at their
    /// minimum to the one with both at their maximum: [`TriangleMesh::cuboid`] and
    /// the procedural objects.
    #[default]
    MinMax,
    /// The other diagonal, joining the two corners that mix a minimum and a
    /// maximum: the synthetic scenes' table, so their rendered depth stays as it
    /// was.
    Mixed,
}

/// An indexed triangle soup in metres. Triangles are counter-clockwise seen from
/// outside when the producer follows that convention (OBJ/STL/PLY exporters
/// usually do); nothing here relies on it except [`TriangleMesh::signed_volume`].
///
/// Constructors check that every index is in range and every vertex is finite.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    vertices: Vec<Point3<f32>>,
    triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// A mesh of `vertices` (metres) and `triangles` indexing them; errors on a
    /// non-finite vertex or an index past the last vertex.
    pub fn new(vertices: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        check_finite_points(&vertices).map_err(|e| match e {
            CloudError::NonFinite { index, .. } => CloudError::NonFinite {
                what: "vertex",
                index,
            },
            e => e,
        })?;
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= vertices.len()) {
                return Err(CloudError::BadTriangle {
                    triangle: t,
                    vertex: v,
                    vertex_count: vertices.len(),
                });
            }
        }
        Ok(TriangleMesh {
            vertices,
            triangles,
        })
    }

    /// A closed box of edge lengths `size` (metres) centred on the origin, with
    /// counter-clockwise (outward-facing) triangles, each face split along its
    /// [`FaceDiagonal::MinMax`] diagonal. The procedural `Box` object instead
    /// stands on z = 0. Errors when a size is not finite or is negative.
    pub fn cuboid(size: [f32; 3]) -> Result<TriangleMesh> {
        let h = Point3::from(Vector3::from(size.map(|s| 0.5 * s)));
        TriangleMesh::axis_aligned_box(Point3::from(-h.coords), h, FaceDiagonal::MinMax)
    }

    /// A closed box with opposite corners `min` and `max` (metres), counter-clockwise
    /// (outward-facing) triangles, each face split in two along `diagonal`. The eight
    /// vertices are the corners in order, bit 0 of the index choosing max x, bit 1
    /// max y, bit 2 max z. Errors when a coordinate is not finite or `min` exceeds
    /// `max` on an axis (the box would face inward).
    pub fn axis_aligned_box(
        min: Point3<f32>,
        max: Point3<f32>,
        diagonal: FaceDiagonal,
    ) -> Result<TriangleMesh> {
        if let Some(axis) = (0..3).find(|&i| min[i] > max[i]) {
            return Err(CloudError::InvalidParameter {
                name: "box corners",
                message: format!(
                    "min {} > max {} on axis {}",
                    min[axis],
                    max[axis],
                    ["x", "y", "z"][axis]
                ),
            });
        }
        let mut b = crate::procedural::primitives::MeshBuilder::new();
        crate::procedural::primitives::cuboid(&mut b, min, max, diagonal);
        b.build()
    }

    /// The vertices, metres.
    pub fn vertices(&self) -> &[Point3<f32>] {
        &self.vertices
    }

    /// The triangles, three vertex indices each.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The three corners of triangle `t`.
    pub fn triangle(&self, t: usize) -> [Point3<f32>; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Area of triangle `t` in square metres.
    pub fn triangle_area(&self, t: usize) -> f32 {
        let [a, b, c] = self.triangle(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Unit normal of triangle `t` by the right-hand rule, or zero if degenerate.
    pub fn triangle_normal(&self, t: usize) -> Vector3<f32> {
        let [a, b, c] = self.triangle(t);
        (b - a)
            .cross(&(c - a))
            .try_normalize(f32::EPSILON)
            .unwrap_or_else(Vector3::zeros)
    }

    /// Total surface area in square metres (accumulated in f64).
    pub fn surface_area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| self.triangle_area(t) as f64)
            .sum()
    }

    /// Signed enclosed volume in cubic metres (divergence theorem); positive for a
    /// closed mesh with outward-facing counter-clockwise triangles.
    pub fn signed_volume(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.triangle(t).map(|p| p.coords.cast::<f64>());
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// The edges used by exactly one triangle, as vertex-index pairs (lower
    /// index first, sorted), with vertices at the same position counted as one
    /// (OBJ files split vertices at texture seams). Empty for a watertight
    /// mesh; an edge used by more than two triangles (non-manifold) is not open.
    pub fn open_edges(&self) -> Vec<[u32; 2]> {
        let mut first_at: std::collections::HashMap<[u32; 3], u32> =
            std::collections::HashMap::with_capacity(self.vertices.len());
        let welded: Vec<u32> = self
            .vertices
            .iter()
            .enumerate()
            .map(|(i, p)| {
                // `+ 0.0` turns −0.0 into 0.0: a seam vertex and its twin must weld even
                // when one was written with the sign of zero flipped.
                *first_at
                    .entry(p.coords.map(|c| (c + 0.0).to_bits()).into())
                    .or_insert(i as u32)
            })
            .collect();
        let mut uses: std::collections::HashMap<[u32; 2], u32> = std::collections::HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (welded[t[k] as usize], welded[t[(k + 1) % 3] as usize]);
                if a != b {
                    *uses.entry([a.min(b), a.max(b)]).or_default() += 1;
                }
            }
        }
        let mut open: Vec<[u32; 2]> = uses
            .into_iter()
            .filter(|&(_, n)| n == 1)
            .map(|(e, _)| e)
            .collect();
        open.sort_unstable();
        open
    }

    /// Axis-aligned bounds `(min, max)` of the vertices, or `None` when there are none.
    pub fn aabb(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        aabb(&self.vertices)
    }

    /// Moves every vertex by `pose`, in place.
    pub fn transform(&mut self, pose: &Isometry3<f32>) {
        for v in &mut self.vertices {
            *v = pose * *v;
        }
    }

    /// A copy with every vertex moved by `pose`.
    pub fn transformed(&self, pose: &Isometry3<f32>) -> TriangleMesh {
        let mut out = self.clone();
        out.transform(pose);
        out
    }

    /// Uniform scale about the origin (e.g. millimetre models to metres: 0.001).
    pub fn scale(&mut self, factor: f32) {
        for v in &mut self.vertices {
            v.coords *= factor;
        }
    }

    /// Appends another mesh, re-indexing its triangles.
    pub fn append(&mut self, other: &TriangleMesh) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }

    /// The vertices and triangles, consuming the mesh.
    pub fn into_parts(self) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        (self.vertices, self.triangles)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_edges_weld_split_vertices_and_find_a_hole() {
        // Every triangle with its own three vertices, as an OBJ split at seams: still closed.
        let cube = TriangleMesh::cuboid([0.1, 0.2, 0.3]).unwrap();
        let split: Vec<Point3<f32>> = (0..cube.triangles().len())
            .flat_map(|t| cube.triangle(t))
            .collect();
        let tris: Vec<[u32; 3]> = (0..cube.triangles().len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        let mut seams = TriangleMesh::new(split, tris).unwrap();
        assert!(cube.open_edges().is_empty());
        assert!(seams.open_edges().is_empty());
        // One triangle fewer: its three edges are open (brute force: each used once).
        let (v, mut t) = std::mem::take(&mut seams).into_parts();
        t.pop();
        let holed = TriangleMesh::new(v, t).unwrap();
        assert_eq!(holed.open_edges().len(), 3);
    }

    #[test]
    fn open_edges_weld_across_the_sign_of_zero() {
        // A closed tetrahedron split at seams, with one copy of the origin written as −0.0.
        let corners = [
            [0.0f32, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let mut verts = Vec::new();
        for f in faces {
            for c in f {
                verts.push(Point3::from(corners[c]));
            }
        }
        verts[3] = Point3::new(-0.0, 0.0, -0.0);
        let tris: Vec<[u32; 3]> = (0..4u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
        let m = TriangleMesh::new(verts, tris).unwrap();
        assert!(m.open_edges().is_empty(), "{:?}", m.open_edges());
    }

    #[test]
    fn cuboid_is_closed_outward_and_centred() {
        let m = TriangleMesh::cuboid([0.05, 0.07, 0.12]).unwrap();
        assert_err!(
            TriangleMesh::cuboid([f32::NAN, 1.0, 1.0]),
            crate::CloudError::NonFinite { .. }
        );
        assert_err!(
            TriangleMesh::cuboid([0.1, -1.0, 1.0]),
            crate::CloudError::InvalidParameter { .. }
        );
        assert!((m.signed_volume() - 0.05 * 0.07 * 0.12).abs() < 1e-9);
        let area = 2.0 * (0.05 * 0.07 + 0.05 * 0.12 + 0.07 * 0.12);
        assert!((m.surface_area() - area).abs() < 1e-7);
        let (lo, hi) = m.aabb().unwrap();
        assert!((lo.coords + hi.coords).norm() < 1e-7);
        // Every face's normal points away from the centre.
        for t in 0..m.triangles().len() {
            let [a, b, c] = m.triangle(t);
            let centre = (a.coords + b.coords + c.coords) / 3.0;
            assert!(m.triangle_normal(t).dot(&centre) > 0.0, "triangle {t}");
        }
    }

    /// The triangles the synthetic table and the test cubes were written out with by
    /// hand before [`FaceDiagonal::Mixed`]; datasets rendered from them must not move.
    const HAND_WRITTEN_BOX: [[u32; 3]; 12] = [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];

    #[test]
    fn both_box_diagonals_are_closed_outward_and_differ_only_in_the_diagonal() {
        let (min, max) = (Point3::new(-0.1, 0.2, -0.3), Point3::new(0.05, 0.27, 0.12));
        let e = (max - min).cast::<f64>();
        let boxes = [FaceDiagonal::MinMax, FaceDiagonal::Mixed]
            .map(|d| TriangleMesh::axis_aligned_box(min, max, d).unwrap());
        let centre = nalgebra::center(&min, &max);
        for m in &boxes {
            assert!(m.open_edges().is_empty(), "{:?}", m.open_edges());
            assert!((m.signed_volume() - e.x * e.y * e.z).abs() < 1e-8);
            let area = 2.0 * (e.x * e.y + e.x * e.z + e.y * e.z);
            assert!((m.surface_area() - area).abs() < 1e-6);
            for t in 0..m.triangles().len() {
                let [a, b, c] = m.triangle(t);
                let mid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
                assert!(
                    m.triangle_normal(t).dot(&(mid - centre)) > 0.0,
                    "triangle {t}"
                );
            }
        }
        assert_eq!(boxes[0].vertices(), boxes[1].vertices());
        assert_eq!(boxes[1].triangles(), HAND_WRITTEN_BOX);
        // Triangles 2f and 2f + 1 are face f: the same four corners either way, and
        // the two corners the halves share are the face's min–max or mixed diagonal.
        let face = |m: &TriangleMesh, f: usize| {
            let [s, t] = [m.triangles()[2 * f], m.triangles()[2 * f + 1]];
            let mut corners: Vec<u32> = s.iter().chain(&t).copied().collect();
            corners.sort_unstable();
            corners.dedup();
            let shared: Vec<u32> = s.iter().filter(|v| t.contains(v)).copied().collect();
            (corners, shared)
        };
        for f in 0..6 {
            let ((corners, min_max), (mixed_corners, mixed)) =
                (face(&boxes[0], f), face(&boxes[1], f));
            assert_eq!(corners.len(), 4, "face {f}");
            assert_eq!(corners, mixed_corners, "face {f}");
            let mut both = [min_max.clone(), mixed.clone()].concat();
            both.sort_unstable();
            assert_eq!(
                both, corners,
                "face {f}: the diagonals are not complementary"
            );
            // Bits of a corner index choose max x, y, z; the in-plane bits are those
            // the diagonal's ends differ in.
            let in_plane = |d: &[u32]| (d[0] ^ d[1], d[0].min(d[1]));
            let (bits, low) = in_plane(&min_max);
            assert_eq!((bits.count_ones(), low & bits), (2, 0), "face {f}");
            let (bits, low) = in_plane(&mixed);
            assert_eq!((bits.count_ones(), (low & bits).count_ones()), (2, 1));
        }
        assert_err!(
            TriangleMesh::axis_aligned_box(max, min, FaceDiagonal::Mixed),
            CloudError::InvalidParameter { .. }
        );
        assert_err!(
            TriangleMesh::axis_aligned_box(
                min,
                Point3::new(f32::NAN, 1.0, 1.0),
                FaceDiagonal::Mixed
            ),
            CloudError::NonFinite { .. }
        );
    }

    /// A unit cube [0,1]^3 with outward counter-clockwise faces.
    fn unit_cube() -> TriangleMesh {
        let mut m = TriangleMesh::cuboid([1.0; 3]).unwrap();
        m.transform(&Isometry3::translation(0.5, 0.5, 0.5));
        m
    }

    #[test]
    fn cube_area_and_volume() {
        let m = unit_cube();
        assert!((m.surface_area() - 6.0).abs() < 1e-9);
        assert!((m.signed_volume() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_out_of_range_index_and_nan_vertex() {
        let err = TriangleMesh::new(vec![Point3::origin(); 2], vec![[0, 1, 2]]).unwrap_err();
        assert!(matches!(
            err,
            CloudError::BadTriangle {
                triangle: 0,
                vertex: 2,
                vertex_count: 2
            }
        ));
        let err = TriangleMesh::new(vec![Point3::new(f32::NAN, 0.0, 0.0)], vec![]).unwrap_err();
        assert!(matches!(
            err,
            CloudError::NonFinite {
                what: "vertex",
                index: 0
            }
        ));
    }

    #[test]
    fn append_reindexes() {
        let mut a = unit_cube();
        let b = unit_cube();
        a.append(&b);
        assert_eq!(a.vertices().len(), 16);
        assert_eq!(a.triangles()[12], b.triangles()[0].map(|i| i + 8));
        assert!((a.signed_volume() - 2.0).abs() < 1e-9);
    }
}
