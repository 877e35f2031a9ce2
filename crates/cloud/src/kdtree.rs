//! [`KdTree`]: exact nearest-neighbour, k-nearest and radius search over 3D points.
//!
//! A thin, deterministic wrapper around kiddo's `ImmutableKdTree` with the
//! squared-Euclidean metric. What it adds:
//!
//! - **Distances are squared** (square metres) in every result, as Open3D's
//!   `KDTreeFlann` returns them; radii passed *in* are plain metres.
//! - **Fully specified ties**: results are ordered by (squared distance, index), and
//!   when several points tie at the k-th distance the lowest indices win, so the
//!   answer equals a brute-force scan's, independent of how kiddo laid out the tree.
//!   (kiddo itself leaves the choice among tied points unspecified.)
//! - **Radius search is strict** (`d² < r²`), like nanoflann's `RadiusResultSet`
//!   that Open3D uses; kiddo's default is inclusive.
//! - **No panics on awkward input**: an empty slice gives a tree that finds
//!   nothing; points with a NaN or infinite coordinate are left out of the tree
//!   (they can never be anyone's neighbour) and non-finite queries find nothing.
//!
//! kiddo quirks worth knowing: its immutable tree uses "soft" buckets, so many
//! identical points (tested with 10 000 copies) build fine, whereas its *mutable*
//! tree refuses with `UnsplittableBucket`; items are `u32`, so a tree over more than
//! `u32::MAX` points cannot be built by kiddo; this wrapper then answers by a linear
//! scan instead of failing.

use std::cmp::Ordering;
use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

type Tree = ImmutableKdTree<f32, 3>;

/// A static 3D kd-tree over a point slice; results refer to indices of that slice.
pub struct KdTree {
    backend: Backend,
    /// How many input points were indexed (finite ones).
    indexed: usize,
}

enum Backend {
    Empty,
    Tree(Box<Tree>),
    /// Fallback when kiddo cannot index the input (more than `u32::MAX` points):
    /// `(original index, coordinates)` of each finite point.
    Linear(Vec<(usize, [f32; 3])>),
}

impl std::fmt::Debug for KdTree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTree")
            .field("indexed", &self.indexed)
            .finish_non_exhaustive()
    }
}

impl KdTree {
    /// Builds the tree. Points with a non-finite coordinate are not indexed.
    pub fn build(points: &[Point3<f32>]) -> KdTree {
        let finite = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()));
        if points.len() <= u32::MAX as usize {
            let entries: Vec<(u32, [f32; 3])> =
                finite.map(|(i, p)| (i as u32, [p.x, p.y, p.z])).collect();
            let indexed = entries.len();
            if entries.is_empty() {
                return KdTree {
                    backend: Backend::Empty,
                    indexed,
                };
            }
            if let Ok(tree) = Tree::new_from_entries(&entries) {
                return KdTree {
                    backend: Backend::Tree(Box::new(tree)),
                    indexed,
                };
            }
        }
        let entries: Vec<(usize, [f32; 3])> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
            .map(|(i, p)| (i, [p.x, p.y, p.z]))
            .collect();
        KdTree {
            indexed: entries.len(),
            backend: if entries.is_empty() {
                Backend::Empty
            } else {
                Backend::Linear(entries)
            },
        }
    }

    /// Number of indexed (finite) points.
    pub fn len(&self) -> usize {
        self.indexed
    }

    /// Whether no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.indexed == 0
    }

    /// The nearest indexed point to `q` as `(index, squared distance in m²)`;
    /// among equally near points the lowest index. `None` for an empty tree or a
    /// non-finite query.
    pub fn nearest(&self, q: &Point3<f32>) -> Option<(usize, f32)> {
        self.knn(q, 1).into_iter().next()
    }

    /// The `k` nearest indexed points to `q` as `(index, squared distance in m²)`,
    /// sorted by distance then index; ties at the k-th distance go to the lowest
    /// indices. Fewer than `k` when the tree holds fewer points; empty for `k = 0`
    /// or a non-finite query. A query point that is itself in the tree is returned
    /// (at distance 0), as in Open3D's `SearchKNN`.
    pub fn knn(&self, q: &Point3<f32>, k: usize) -> Vec<(usize, f32)> {
        let Some(q) = finite_query(q) else {
            return Vec::new();
        };
        let Some(k) = NonZeroUsize::new(k.min(self.indexed)) else {
            return Vec::new();
        };
        match &self.backend {
            Backend::Empty => Vec::new(),
            Backend::Linear(entries) => {
                let mut all: Vec<(usize, f32)> =
                    entries.iter().map(|(i, p)| (*i, dist2(p, &q))).collect();
                sort_results(&mut all);
                all.truncate(k.get());
                all
            }
            Backend::Tree(tree) => {
                // Ask for one more than needed: if the (k+1)-th ties with the k-th,
                // kiddo's pick among the tied points is arbitrary, so fetch every
                // point at that distance and choose by index.
                let want =
                    NonZeroUsize::new(k.get().saturating_add(1).min(self.indexed)).unwrap_or(k);
                let mut found: Vec<(usize, f32)> = tree
                    .query(&q)
                    .nearest_n::<SquaredEuclidean<f32>>(want)
                    .execute()
                    .into_iter()
                    .map(|r| (r.item as usize, r.distance))
                    .collect();
                sort_results(&mut found);
                let k = k.get();
                if found.len() > k && found[k].1 == found[k - 1].1 {
                    let kth = found[k - 1].1;
                    found = tree
                        .query(&q)
                        .within::<SquaredEuclidean<f32>>(kth)
                        .unsorted()
                        .execute()
                        .into_iter()
                        .map(|r| (r.item as usize, r.distance))
                        .collect();
                    sort_results(&mut found);
                }
                found.truncate(k);
                found
            }
        }
    }

    /// Every indexed point strictly within `radius_m` metres of `q` (squared
    /// distance `< radius_m²`, Open3D/nanoflann semantics), as `(index, squared
    /// distance in m²)` sorted by distance then index. Empty when `radius_m` is not
    /// positive or is NaN, or the query is non-finite.
    pub fn within_radius(&self, q: &Point3<f32>, radius_m: f32) -> Vec<(usize, f32)> {
        let mut found = self.within_radius_unsorted(q, radius_m);
        sort_results(&mut found);
        found
    }

    /// [`KdTree::within_radius`] without the sort: same set, in an unspecified
    /// (but deterministic) order. Cheaper when only the count or the set matters.
    pub fn within_radius_unsorted(&self, q: &Point3<f32>, radius_m: f32) -> Vec<(usize, f32)> {
        let Some(q) = finite_query(q) else {
            return Vec::new();
        };
        if radius_m.is_nan() || radius_m <= 0.0 {
            return Vec::new();
        }
        let r2 = radius_m * radius_m;
        match &self.backend {
            Backend::Empty => Vec::new(),
            Backend::Linear(entries) => entries
                .iter()
                .map(|(i, p)| (*i, dist2(p, &q)))
                .filter(|&(_, d)| d < r2)
                .collect(),
            Backend::Tree(tree) => tree
                .query(&q)
                .within::<SquaredEuclidean<f32>>(r2)
                .exclusive_boundaries()
                .unsorted()
                .execute()
                .into_iter()
                .map(|r| (r.item as usize, r.distance))
                .collect(),
        }
    }

    /// Open3D's hybrid search (`KDTreeSearchParamHybrid`): the `max_nn` nearest
    /// points, keeping only those with squared distance `< radius_m²`. Sorted by
    /// distance then index.
    pub fn knn_within_radius(
        &self,
        q: &Point3<f32>,
        max_nn: usize,
        radius_m: f32,
    ) -> Vec<(usize, f32)> {
        if radius_m.is_nan() || radius_m <= 0.0 {
            return Vec::new();
        }
        let r2 = radius_m * radius_m;
        let mut found = self.knn(q, max_nn);
        found.retain(|&(_, d)| d < r2);
        found
    }
}

fn finite_query(q: &Point3<f32>) -> Option<[f32; 3]> {
    q.iter().all(|c| c.is_finite()).then_some([q.x, q.y, q.z])
}

/// Squared distance summed in the same order as kiddo's scalar metric.
fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

fn sort_results(r: &mut [(usize, f32)]) {
    r.sort_unstable_by(|a, b| match a.1.total_cmp(&b.1) {
        Ordering::Equal => a.0.cmp(&b.0),
        o => o,
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<Point3<f32>> {
        let mut v = Vec::new();
        for x in 0..5 {
            for y in 0..5 {
                for z in 0..5 {
                    v.push(Point3::new(x as f32, y as f32, z as f32));
                }
            }
        }
        v
    }

    #[test]
    fn empty_tree_finds_nothing() {
        let t = KdTree::build(&[]);
        assert!(t.is_empty());
        assert_eq!(t.nearest(&Point3::origin()), None);
        assert!(t.knn(&Point3::origin(), 3).is_empty());
        assert!(t.within_radius(&Point3::origin(), 1.0).is_empty());
    }

    #[test]
    fn ties_on_a_grid_go_to_lowest_index() {
        let pts = grid();
        let t = KdTree::build(&pts);
        // The centre (2,2,2) has six neighbours at distance 1; asking for 4 of them
        // must give the four lowest indices among those six.
        let q = Point3::new(2.0, 2.0, 2.0);
        let got = t.knn(&q, 5);
        let mut expected: Vec<(usize, f32)> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (p - q).norm_squared()))
            .collect();
        sort_results(&mut expected);
        expected.truncate(5);
        assert_eq!(got, expected);
        assert_eq!(got[0], (62, 0.0));
    }

    #[test]
    fn radius_is_strict() {
        let pts = grid();
        let t = KdTree::build(&pts);
        let q = Point3::new(2.0, 2.0, 2.0);
        // Neighbours at exactly 1 m are excluded by a 1 m radius...
        assert_eq!(t.within_radius(&q, 1.0).len(), 1);
        // ...and included just above it.
        assert_eq!(t.within_radius(&q, 1.0001).len(), 7);
        assert!(t.within_radius(&q, 0.0).is_empty());
        assert!(t.within_radius(&q, f32::NAN).is_empty());
    }

    #[test]
    fn non_finite_points_and_queries_are_ignored() {
        let pts = vec![
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(f32::INFINITY, 0.0, 0.0),
        ];
        let t = KdTree::build(&pts);
        assert_eq!(t.len(), 1);
        assert_eq!(t.nearest(&Point3::origin()), Some((1, 1.0)));
        assert_eq!(t.nearest(&Point3::new(f32::NAN, 0.0, 0.0)), None);
    }

    #[test]
    fn ten_thousand_identical_points() {
        let p = Point3::new(0.25, -1.0, 3.0);
        let pts = vec![p; 10_000];
        let t = KdTree::build(&pts);
        assert_eq!(t.len(), 10_000);
        assert_eq!(t.nearest(&p), Some((0, 0.0)));
        let k = t.knn(&Point3::origin(), 7);
        assert_eq!(
            k.iter().map(|r| r.0).collect::<Vec<_>>(),
            (0..7).collect::<Vec<_>>()
        );
        assert_eq!(t.within_radius(&p, 0.1).len(), 10_000);
        assert_eq!(t.knn_within_radius(&p, 30, 0.1).len(), 30);
    }
}
