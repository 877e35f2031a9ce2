//! Facets of the convex hull of a small point set in D dimensions (D = 3 or
//! 6 here), by the beneath–beyond incremental algorithm with facet
//! adjacency: a new facet through a horizon ridge and the new point gets its
//! normal as the positive combination of the two old normals at that ridge,
//! so only the first simplex needs linear solves.
//!
//! Why our own: the only maintained hull crates are either C bindings (qhull,
//! a C build and a global-state library) or pure-Rust quickhulls that are not
//! robust on the degenerate inputs wrench sets are (each contact's friction
//! cone edges lie in one 2-flat). Wrench sets have tens of points, so a simple
//! algorithm over all facets is fast enough.
//!
//! Robustness, as qhull's `QJ` option: after checking that the points span D
//! dimensions at all (otherwise there is no full-dimensional hull and `None`
//! is returned), every point is joggled by a seeded uniform offset of
//! `joggle · scale` per coordinate (`scale` = largest |coordinate|), which
//! puts them in general position. The hull is then exact for the joggled
//! points, within `joggle · scale · √D` of the true one (Hausdorff distance),
//! and it is verified (every point beneath every facet, every ridge shared by
//! two facets); a failed check is retried with a new seed and a joggle ten
//! times larger.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One facet: its vertex indices (sorted), outward unit normal and offset
/// (`normal · x = offset` on the facet, `< offset` inside).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Facet<const D: usize> {
    pub verts: [usize; D],
    /// `verts` as a bit set, so ridges compare as integers.
    pub mask: u128,
    pub normal: [f64; D],
    pub offset: f64,
}

/// Relative joggle of the first attempt.
const JOGGLE: f64 = 1e-7;
const ATTEMPTS: usize = 3;

/// The hull facets of `points`, or `None` when they do not span D dimensions
/// (relative tolerance 1e-9). Errors only when every attempt failed its
/// consistency check.
pub(crate) fn hull_facets<const D: usize>(
    points: &[[f64; D]],
) -> Result<Option<Vec<Facet<D>>>, String> {
    if points.len() < D + 1 {
        return Ok(None);
    }
    if points.len() > 128 {
        return Err(format!("{} points, at most 128 supported", points.len()));
    }
    let scale = points
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    if !scale.is_finite() {
        return Err("a point is not finite".into());
    }
    let Some(simplex) = initial_simplex(points, 1e-9 * scale) else {
        return Ok(None);
    };
    let mut last = String::new();
    let mut joggle = JOGGLE;
    for attempt in 0..ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0000 + attempt as u64);
        let jogged: Vec<[f64; D]> = points
            .iter()
            .map(|p| {
                let mut q = *p;
                for v in q.iter_mut() {
                    *v += joggle * scale * rng.random_range(-1.0..1.0);
                }
                q
            })
            .collect();
        match build(&jogged, &simplex, scale) {
            Ok(facets) => return Ok(Some(facets)),
            Err(e) => last = e,
        }
        joggle *= 10.0;
    }
    Err(last)
}

/// D+1 indices of affinely independent points, chosen greedily (each the
/// farthest from the affine hull of those before), or None if the points
/// span fewer than D dimensions.
fn initial_simplex<const D: usize>(points: &[[f64; D]], tol: f64) -> Option<Vec<usize>> {
    let origin = points[0];
    let mut chosen = vec![0usize];
    let mut basis: Vec<[f64; D]> = Vec::with_capacity(D);
    for _ in 0..D {
        let mut best: Option<(usize, f64, [f64; D])> = None;
        for (i, p) in points.iter().enumerate() {
            let mut r = sub(p, &origin);
            for b in &basis {
                let d = dot(&r, b);
                for k in 0..D {
                    r[k] -= d * b[k];
                }
            }
            let n = dot(&r, &r).sqrt();
            if best.as_ref().is_none_or(|(_, bn, _)| n > *bn) {
                best = Some((i, n, r));
            }
        }
        let (i, n, r) = best?;
        if n <= tol {
            return None;
        }
        chosen.push(i);
        basis.push(r.map(|v| v / n));
    }
    Some(chosen)
}

/// A facet with its neighbours: `neighbors[k]` shares the ridge opposite
/// `facet.verts[k]`.
struct Node<const D: usize> {
    facet: Facet<D>,
    neighbors: [usize; D],
    alive: bool,
}

fn build<const D: usize>(
    points: &[[f64; D]],
    simplex: &[usize],
    scale: f64,
) -> Result<Vec<Facet<D>>, String> {
    let mut interior = [0.0f64; D];
    for &i in simplex {
        for k in 0..D {
            interior[k] += points[i][k] / simplex.len() as f64;
        }
    }
    let mut nodes: Vec<Node<D>> = Vec::new();
    for skip in 0..simplex.len() {
        let mut verts = [0usize; D];
        let mut n = 0;
        for (j, &i) in simplex.iter().enumerate() {
            if j != skip {
                verts[n] = i;
                n += 1;
            }
        }
        verts.sort_unstable();
        let facet = make_facet(points, verts, &interior, scale).ok_or("degenerate simplex")?;
        // Across the ridge opposite simplex vertex s lies the facet skipping s.
        let neighbors = verts.map(|v| simplex.iter().position(|&s| s == v).unwrap_or(usize::MAX));
        nodes.push(Node {
            facet,
            neighbors,
            alive: true,
        });
    }
    let visible_tol = 1e-12 * scale;
    let mut in_simplex = vec![false; points.len()];
    for &i in simplex {
        in_simplex[i] = true;
    }
    let mut visible: Vec<bool> = Vec::new();
    let mut links: Vec<(u128, usize, usize)> = Vec::new();
    for (pi, p) in points.iter().enumerate() {
        if in_simplex[pi] {
            continue;
        }
        visible.clear();
        visible.extend(
            nodes
                .iter()
                .map(|n| n.alive && dot(&n.facet.normal, p) - n.facet.offset > visible_tol),
        );
        if !visible.iter().any(|&v| v) {
            continue;
        }
        let first_new = nodes.len();
        for fi in 0..first_new {
            if !visible[fi] {
                continue;
            }
            for k in 0..D {
                let g = nodes[fi].neighbors[k];
                if visible.get(g).copied().unwrap_or(true) {
                    continue;
                }
                // The new facet contains the horizon ridge, so its normal lies
                // in the plane of the two old normals (the ridge's orthogonal
                // complement): the positive combination through `p`. No
                // elimination, and no cancellation (both weights are ≥ 0).
                let (nf, ng) = (nodes[fi].facet.normal, nodes[g].facet.normal);
                let r0 = nodes[fi].facet.verts[(k + 1) % D];
                let d = sub(p, &points[r0]);
                let (b, a) = (dot(&nf, &d), dot(&ng, &d).min(0.0));
                let mut normal: [f64; D] = std::array::from_fn(|c| -a * nf[c] + b * ng[c]);
                let len = dot(&normal, &normal).sqrt();
                if !(len.is_finite() && len > 0.0) {
                    return Err("new facet has no normal".into());
                }
                normal = normal.map(|v| v / len);
                let offset = dot(&normal, p);
                if dot(&normal, &interior) >= offset {
                    return Err("new facet faces inwards".into());
                }
                let old = nodes[fi].facet;
                let mask = (old.mask & !(1u128 << old.verts[k])) | (1u128 << pi);
                let verts: [usize; D] = mask_to_verts(mask);
                let mut neighbors = [usize::MAX; D];
                let slot = verts.iter().position(|&v| v == pi).unwrap_or(0);
                neighbors[slot] = g;
                let new_index = nodes.len();
                if let Some(s) = nodes[g].neighbors.iter_mut().find(|n| **n == fi) {
                    *s = new_index;
                } else {
                    return Err("adjacency is inconsistent".into());
                }
                nodes.push(Node {
                    facet: Facet {
                        verts,
                        mask,
                        normal,
                        offset,
                    },
                    neighbors,
                    alive: true,
                });
            }
        }
        // New facets meet each other across the ridges through `p`.
        links.clear();
        for (ni, node) in nodes.iter().enumerate().skip(first_new) {
            for (k, &v) in node.facet.verts.iter().enumerate() {
                if v != pi {
                    links.push((node.facet.mask & !(1u128 << v), ni, k));
                }
            }
        }
        links.sort_unstable();
        if !links.len().is_multiple_of(2) {
            return Err("odd number of new ridges".into());
        }
        for pair in links.chunks_exact(2) {
            let ((ka, na, sa), (kb, nb, sb)) = (pair[0], pair[1]);
            if ka != kb {
                return Err("a new ridge is not shared by two new facets".into());
            }
            nodes[na].neighbors[sa] = nb;
            nodes[nb].neighbors[sb] = na;
        }
        for (node, &v) in nodes.iter_mut().zip(&visible) {
            if v {
                node.alive = false;
            }
        }
    }
    // Every live facet must have D live neighbours that point back.
    for (i, n) in nodes.iter().enumerate().filter(|(_, n)| n.alive) {
        for &g in &n.neighbors {
            let back = nodes
                .get(g)
                .is_some_and(|m| m.alive && m.neighbors.contains(&i));
            if !back {
                return Err("a ridge is not shared by two facets".into());
            }
        }
    }
    let facets: Vec<Facet<D>> = nodes
        .into_iter()
        .filter(|n| n.alive)
        .map(|n| n.facet)
        .collect();
    verify(points, &facets, scale)?;
    Ok(facets)
}

/// The D indices of a facet's bit set, ascending.
fn mask_to_verts<const D: usize>(mut mask: u128) -> [usize; D] {
    let mut verts = [0usize; D];
    for v in verts.iter_mut() {
        *v = mask.trailing_zeros() as usize;
        mask &= mask - 1;
    }
    verts
}

fn verify<const D: usize>(
    points: &[[f64; D]],
    facets: &[Facet<D>],
    scale: f64,
) -> Result<(), String> {
    let tol = 1e-9 * scale;
    for f in facets {
        if f.verts
            .iter()
            .any(|&v| (dot(&f.normal, &points[v]) - f.offset).abs() > tol)
        {
            return Err("a facet does not pass through its vertices".into());
        }
        for p in points {
            if dot(&f.normal, p) - f.offset > tol {
                return Err("a point lies outside a facet".into());
            }
        }
    }
    Ok(())
}

/// The hyperplane through `verts`, oriented away from `interior`.
fn make_facet<const D: usize>(
    points: &[[f64; D]],
    verts: [usize; D],
    interior: &[f64; D],
    scale: f64,
) -> Option<Facet<D>> {
    let mut rows = [[0.0f64; D]; D];
    for k in 1..D {
        rows[k - 1] = sub(&points[verts[k]], &points[verts[0]]);
    }
    let mut normal = null_vector(&rows[..D - 1], 1e-13 * scale)?;
    let mut offset = dot(&normal, &points[verts[0]]);
    if dot(&normal, interior) > offset {
        normal = normal.map(|v| -v);
        offset = -offset;
    }
    let mask = verts.iter().fold(0u128, |m, &v| m | (1u128 << v));
    Some(Facet {
        verts,
        mask,
        normal,
        offset,
    })
}

/// A unit vector orthogonal to the D−1 `rows`, by Gaussian elimination with
/// full pivoting; None when the rows are (numerically) dependent.
pub(crate) fn null_vector<const D: usize>(rows: &[[f64; D]], tol: f64) -> Option<[f64; D]> {
    let m = rows.len();
    debug_assert_eq!(m + 1, D);
    let mut a = [[0.0f64; D]; D];
    a[..m].copy_from_slice(rows);
    let a = &mut a[..m];
    let mut cols: [usize; D] = std::array::from_fn(|i| i);
    for r in 0..m {
        let (mut pr, mut pc, mut best) = (r, r, 0.0f64);
        for (i, row) in a.iter().enumerate().skip(r) {
            for c in r..D {
                let v = row[cols[c]].abs();
                if v > best {
                    (pr, pc, best) = (i, c, v);
                }
            }
        }
        if best <= tol {
            return None;
        }
        a.swap(r, pr);
        cols.swap(r, pc);
        let pivot = a[r][cols[r]];
        let pivot_row = a[r];
        for row in a.iter_mut().skip(r + 1) {
            let factor = row[cols[r]] / pivot;
            if factor != 0.0 {
                for c in r..D {
                    row[cols[c]] -= factor * pivot_row[cols[c]];
                }
            }
        }
    }
    // Free variable: the last permuted column.
    let mut x = [0.0f64; D];
    x[cols[D - 1]] = 1.0;
    for r in (0..m).rev() {
        let mut s = 0.0;
        for c in r + 1..D {
            s += a[r][cols[c]] * x[cols[c]];
        }
        x[cols[r]] = -s / a[r][cols[r]];
    }
    let n = dot(&x, &x).sqrt();
    (n.is_finite() && n > 0.0).then(|| x.map(|v| v / n))
}

pub(crate) fn dot<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn sub<const D: usize>(a: &[f64; D], b: &[f64; D]) -> [f64; D] {
    std::array::from_fn(|k| a[k] - b[k])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_has_twelve_triangles_at_unit_distance() {
        let mut pts = Vec::new();
        for i in 0..8 {
            pts.push([
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            ]);
        }
        pts.push([0.1, 0.2, -0.3]); // interior point, never a vertex
        let facets = hull_facets::<3>(&pts).unwrap().unwrap();
        // A joggled cube triangulates each square face into two triangles.
        assert_eq!(facets.len(), 12);
        for f in &facets {
            assert!((f.offset - 1.0).abs() < 1e-5, "{}", f.offset);
            assert!(!f.verts.contains(&8));
        }
    }

    #[test]
    fn flat_sets_have_no_hull() {
        let pts: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, (i * i) as f64, 0.0]).collect();
        assert!(hull_facets::<3>(&pts).unwrap().is_none());
        assert!(hull_facets::<6>(&[[0.0; 6]; 5]).unwrap().is_none());
    }

    #[test]
    fn cross_polytope_in_six_d_is_exact() {
        // conv{±e_i}: 64 facets, each at distance 1/√6 from the origin.
        let mut pts = Vec::new();
        for i in 0..6 {
            for s in [-1.0, 1.0] {
                let mut p = [0.0; 6];
                p[i] = s;
                pts.push(p);
            }
        }
        let facets = hull_facets::<6>(&pts).unwrap().unwrap();
        assert_eq!(facets.len(), 64);
        for f in &facets {
            assert!((f.offset - 1.0 / 6f64.sqrt()).abs() < 1e-5);
        }
    }
}
