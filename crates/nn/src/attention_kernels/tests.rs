//! The kernels against f64 products and the unfused softmax passes.

use super::*;

fn values(len: usize, seed: u32) -> Vec<f32> {
    (0..len as u32)
        .map(|i| ((i.wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0)
        .collect()
}

/// `init + alpha · a·b` of shape `[m, n]` and depth `k` in f64, with `a(i, l)` and
/// `b(l, j)` given as closures; also each element's `|init| + Σ|alpha·a·b|`, the scale of
/// its rounding error.
fn reference(
    (m, n, k): (usize, usize, usize),
    a: impl Fn(usize, usize) -> f32,
    b: impl Fn(usize, usize) -> f32,
    alpha: f32,
    init: &[f32],
) -> (Vec<f64>, Vec<f64>) {
    let (mut val, mut mag) = (vec![0.0; m * n], vec![0.0; m * n]);
    for i in 0..m {
        for j in 0..n {
            let c0 = init.get(i * n + j).copied().unwrap_or(0.0) as f64;
            let (mut s, mut t) = (c0, c0.abs());
            for l in 0..k {
                let x = alpha as f64 * a(i, l) as f64 * b(l, j) as f64;
                s += x;
                t += x.abs();
            }
            val[i * n + j] = s;
            mag[i * n + j] = t;
        }
    }
    (val, mag)
}

/// An f32 sum of `k` terms is typically off by about `√k·ε·Σ|terms|`.
fn assert_close(got: &[f32], (want, mag): &(Vec<f64>, Vec<f64>), k: usize, what: &str) {
    let bound = 4.0 * ((k + 1) as f64).sqrt() * f32::EPSILON as f64;
    for (i, (&g, (&w, &m))) in got.iter().zip(want.iter().zip(mag)).enumerate() {
        assert!(
            (g as f64 - w).abs() <= bound * m,
            "{what}[{i}]: {g} against {w} (Σ|terms| {m})"
        );
    }
}

/// `m[rows, n]` copied into rows `ld` apart (padding filled with NaN, which must never be
/// read).
fn padded(m: &[f32], n: usize, ld: usize) -> Vec<f32> {
    let mut out = vec![f32::NAN; m.len() / n * ld];
    for (dst, src) in out.chunks_exact_mut(ld).zip(m.chunks_exact(n)) {
        dst[..n].copy_from_slice(src);
    }
    out
}

fn compact(m: &[f32], n: usize, ld: usize) -> Vec<f32> {
    m.chunks_exact(ld).flat_map(|r| r[..n].to_vec()).collect()
}

/// Every kernel against an f64 product, for both widths, padded and unpadded strides, and
/// row and key counts that leave partial tiles and partial vectors.
#[test]
fn kernels_match_f64_products() {
    for dh in [16, 32] {
        let Some(k) = HeadKernels::new(dh) else {
            eprintln!("no AVX-512 here: the kernels are not used, nothing to compare");
            return;
        };
        for (rows, n) in [(64, 128), (13, 77), (1, 5), (9, 64), (5, 16), (8, 2048)] {
            for ld in [n, padded_stride(n)] {
                let a = values(rows * dh, 1);
                let bt = values(dh * n, 2);
                let p = values(rows * n, 3);
                let v = values(n * dh, 4);
                let (bt_pad, p_pad) = (padded(&bt, n, ld), padded(&p, n, ld));

                let mut got = padded(&vec![0.0; rows * n], n, ld);
                let want = reference(
                    (rows, n, dh),
                    |i, l| a[i * dh + l],
                    |l, j| bt[l * n + j],
                    1.0,
                    &[],
                );
                let (s_rows, bt_rows) = (
                    Rows::new(&mut got[..], n, ld),
                    Rows::new(&bt_pad[..], n, ld),
                );
                let mut mx = vec![f32::NEG_INFINITY; rows];
                k.scores(s_rows, &a, bt_rows, Some(&mut mx));
                // The fused softmax backward: bit for bit the unfused pair.
                let delta = values(rows, 7);
                let mut want_ds = got.clone();
                crate::simd::softmax_rows_backward(&mut want_ds, &p_pad, n, ld, &delta);
                let mut ds = padded(&vec![0.0; rows * n], n, ld);
                k.scores_softmax_grad(
                    Rows::new(&mut ds[..], n, ld),
                    &a,
                    Rows::new(&bt_pad[..], n, ld),
                    Rows::new(&p_pad[..], n, ld),
                    &delta,
                );
                let bits = |m: &[f32]| {
                    compact(m, n, ld)
                        .iter()
                        .map(|x| x.to_bits())
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&ds), bits(&want_ds), "scores_softmax_grad");
                // The fused recomputation: bit for bit the unfused pair.
                let inv: Vec<f32> = values(rows, 8).iter().map(|x| x.abs() + 0.1).collect();
                let mut want_p = got.clone();
                crate::simd::softmax_rows_recompute(&mut want_p, n, ld, &mx, &inv);
                let mut pr = padded(&vec![0.0; rows * n], n, ld);
                k.scores_softmax(
                    Rows::new(&mut pr[..], n, ld),
                    &a,
                    Rows::new(&bt_pad[..], n, ld),
                    &mx,
                    &inv,
                );
                assert_eq!(bits(&pr), bits(&want_p), "scores_softmax");
                let got = compact(&got, n, ld);
                assert_close(&got, &want, dh, "scores");
                for (r, &m) in mx.iter().enumerate() {
                    let row = &got[r * n..(r + 1) * n];
                    assert_eq!(m, row.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b)));
                }

                for accumulate in [false, true] {
                    let mut got = values(rows * dh, 5);
                    let init = if accumulate { got.clone() } else { Vec::new() };
                    let want = reference(
                        (rows, dh, n),
                        |i, l| p[i * n + l],
                        |l, j| v[l * dh + j],
                        0.5,
                        &init,
                    );
                    k.weighted_values(&mut got, Rows::new(&p_pad[..], n, ld), &v, 0.5, accumulate);
                    assert_close(&got, &want, n, "weighted_values");
                }

                let c0 = values(dh * n, 6);
                let mut got = padded(&c0, n, ld);
                let want = reference(
                    (dh, n, rows),
                    |i, l| a[l * dh + i],
                    |l, j| p[l * n + j],
                    2.0,
                    &c0,
                );
                let (c_rows, p_rows) =
                    (Rows::new(&mut got[..], n, ld), Rows::new(&p_pad[..], n, ld));
                k.transposed_times(c_rows, &a, p_rows, 2.0);
                assert_close(&compact(&got, n, ld), &want, rows, "transposed_times");
            }
        }
    }
}

#[test]
fn other_widths_fall_back() {
    for dh in [1, 8, 24, 48, 64] {
        assert_eq!(HeadKernels::new(dh), None);
    }
}

#[test]
fn transpose_round_trips() {
    let (n, d) = (7, 3);
    let src = values(n * d, 9);
    let ld = padded_stride(n);
    let mut t = vec![0.0; d * ld];
    transpose_into(&mut t, ld, &src, (n, d), 1.0);
    assert_eq!(t[2 * ld + 5], src[5 * d + 2]);
    let mut back = vec![1.0; n * d];
    add_transposed(&mut back, &t, ld, n, d);
    let want: Vec<f32> = src.iter().map(|x| x + 1.0).collect();
    assert_eq!(back, want);
}
