//! Row-major matrix products through faer.
//!
//! Every buffer in this crate is a contiguous row-major `f32` slice; this module is the one place
//! that turns such slices into faer views (a transposed operand is a transposed view, never a
//! copy) and calls `faer::linalg::matmul::matmul`. Products whose `m·n·k` is tiny go to a plain
//! loop, because faer's dispatch costs more than the arithmetic there.

use crate::error::{NnError, Result, check_len};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Whether an operand is used as stored or transposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// Use the operand as stored.
    N,
    /// Use the operand's transpose.
    T,
}

/// Products with fewer multiply-adds than this run in a plain loop.
const SMALL_PRODUCT: usize = 4096;

/// `dst[m, n] = alpha · op(a)[m, k] · op(b)[k, n]`, or `dst += …` when `accumulate`.
///
/// `a` is stored row-major as `[m, k]` (`Op::N`) or `[k, m]` (`Op::T`); `b` as `[k, n]` or
/// `[n, k]`; `dst` as `[m, n]`. Lengths must match those shapes exactly.
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    dst: &mut [f32],
    a: &[f32],
    op_a: Op,
    b: &[f32],
    op_b: Op,
    (m, n, k): (usize, usize, usize),
    alpha: f32,
    accumulate: bool,
    par: Par,
) -> Result<()> {
    let shape = || format!("[m={m}, n={n}, k={k}]");
    check_len("gemm", "dst", dst.len(), m * n, shape)?;
    check_len("gemm", "a", a.len(), m * k, shape)?;
    check_len("gemm", "b", b.len(), k * n, shape)?;
    let (lda, ldb) = (stored_cols(op_a, m, k), stored_cols(op_b, k, n));
    gemm_strided(
        Strided::new(dst, n),
        Strided::new(a, lda),
        op_a,
        Strided::new(b, ldb),
        op_b,
        (m, n, k),
        alpha,
        accumulate,
        par,
    )
}

/// Columns of the stored matrix behind `op(x)` of shape `[rows, cols]`.
fn stored_cols(op: Op, rows: usize, cols: usize) -> usize {
    match op {
        Op::N => cols,
        Op::T => rows,
    }
}

/// A row-major matrix in a slice whose rows start `row_stride` elements apart (a block of
/// columns of a wider matrix, e.g. part of a weight).
#[derive(Debug)]
pub struct Strided<S> {
    /// The elements; row `r` starts at `r · row_stride`.
    pub data: S,
    /// Distance between row starts.
    pub row_stride: usize,
}

impl<S> Strided<S> {
    /// Wraps `data` with rows `row_stride` apart.
    pub fn new(data: S, row_stride: usize) -> Self {
        Strided { data, row_stride }
    }
}

/// Elements a `[rows, cols]` matrix with rows `stride` apart spans.
fn span(rows: usize, cols: usize, stride: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * stride + cols
    }
}

fn check_strided(
    buffer: &'static str,
    len: usize,
    rows: usize,
    cols: usize,
    stride: usize,
) -> Result<()> {
    if stride < cols && rows > 1 {
        return Err(NnError::InvalidParameter {
            op: "gemm",
            name: buffer,
            message: format!("row stride {stride} is smaller than the {cols} columns"),
        });
    }
    let need = span(rows, cols, stride);
    if len < need {
        return Err(NnError::Shape {
            op: "gemm",
            buffer,
            expected: need,
            got: len,
            shape: format!("[rows={rows}, cols={cols}, row_stride={stride}]"),
        });
    }
    Ok(())
}

/// [`gemm`] over strided operands: `dst[m, n] (+)= alpha · op(a) · op(b)` where each matrix
/// is row-major with its own row stride (the stride of the *stored* matrix, i.e. of `[k, m]`
/// when `op_a` is `Op::T`). Slices may be longer than the span they are read over.
#[allow(clippy::too_many_arguments)]
pub fn gemm_strided(
    dst: Strided<&mut [f32]>,
    a: Strided<&[f32]>,
    op_a: Op,
    b: Strided<&[f32]>,
    op_b: Op,
    (m, n, k): (usize, usize, usize),
    alpha: f32,
    accumulate: bool,
    par: Par,
) -> Result<()> {
    let (ar, ac) = match op_a {
        Op::N => (m, k),
        Op::T => (k, m),
    };
    let (br, bc) = match op_b {
        Op::N => (k, n),
        Op::T => (n, k),
    };
    check_strided("dst", dst.data.len(), m, n, dst.row_stride)?;
    check_strided("a", a.data.len(), ar, ac, a.row_stride)?;
    check_strided("b", b.data.len(), br, bc, b.row_stride)?;
    if m == 0 || n == 0 {
        return Ok(());
    }
    let (dst_data, lds) = (dst.data, dst.row_stride);
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst_data[r * lds..r * lds + n].fill(0.0);
            }
        }
        return Ok(());
    }
    if m * n * k < SMALL_PRODUCT {
        small_gemm(
            dst_data,
            lds,
            &a,
            op_a,
            &b,
            op_b,
            (m, n, k),
            alpha,
            accumulate,
        );
        return Ok(());
    }
    // Views cover exactly the spans checked above, so faer's own bounds checks cannot fire.
    let a_view = MatRef::from_row_major_slice_with_stride(
        &a.data[..span(ar, ac, a.row_stride)],
        ar,
        ac,
        a.row_stride.max(ac),
    );
    let a_view = if op_a == Op::T {
        a_view.transpose()
    } else {
        a_view
    };
    let b_view = MatRef::from_row_major_slice_with_stride(
        &b.data[..span(br, bc, b.row_stride)],
        br,
        bc,
        b.row_stride.max(bc),
    );
    let b_view = if op_b == Op::T {
        b_view.transpose()
    } else {
        b_view
    };
    let need = span(m, n, lds);
    // Built as the transpose of a column-major view: faer 0.24.4's
    // `MatMut::from_row_major_slice_with_stride_mut` swaps the two strides (it yields a
    // column-major view), unlike its `MatRef` counterpart.
    let dst_view =
        MatMut::from_column_major_slice_with_stride_mut(&mut dst_data[..need], n, m, lds.max(n))
            .transpose_mut();
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    let pieces = match par {
        Par::Seq => 1,
        Par::Rayon(threads) => pieces_for(m, n, k, threads.get()),
    };
    split_matmul(dst_view, accum, a_view, b_view, alpha, pieces);
    Ok(())
}

/// Products with fewer multiply-adds than this run on one thread even when `par` allows more.
const PARALLEL_PRODUCT: usize = 1 << 21;

/// Into how many blocks of `dst` a product is cut: one per thread, none thinner than 32
/// rows (or columns).
fn pieces_for(m: usize, n: usize, k: usize, threads: usize) -> usize {
    if threads <= 1 || m * n * k < PARALLEL_PRODUCT {
        return 1;
    }
    threads.min((m.max(n) / 32).max(1))
}

/// `dst (+)= alpha · a · b` as `pieces` independent single-threaded products over blocks of
/// `dst`'s rows (or columns, when it is wider than tall), run as rayon tasks.
///
/// Why not faer's own parallel product: it synchronises its threads with spinning barriers
/// at every packed panel, which a profile showed costing ~18 % of a training step once the
/// two cores were shared with other processes; independent blocks need no barrier, and a
/// task whose thread is busy is run by the thread that queued it. Each block is computed by
/// the same sequential kernel over the full depth `k`, and the cut depends only on the shape
/// and the thread count, so results are deterministic for a thread count.
fn split_matmul(
    dst: MatMut<'_, f32>,
    accum: Accum,
    a: MatRef<'_, f32>,
    b: MatRef<'_, f32>,
    alpha: f32,
    pieces: usize,
) {
    let (m, n) = (dst.nrows(), dst.ncols());
    if pieces <= 1 || m.max(n) < 2 {
        matmul(dst, accum, a, b, alpha, Par::Seq);
        return;
    }
    let first = pieces / 2;
    // Cut at a multiple of 16 (a vector of f32 on AVX-512) where the size allows.
    let cut = |len: usize| {
        let c = (len * first / pieces + 8) / 16 * 16;
        c.clamp(1, len - 1)
    };
    if m >= n {
        let mid = cut(m);
        let (d0, d1) = dst.split_at_row_mut(mid);
        let (a0, a1) = a.split_at_row(mid);
        rayon::join(
            || split_matmul(d0, accum, a0, b, alpha, first),
            || split_matmul(d1, accum, a1, b, alpha, pieces - first),
        );
    } else {
        let mid = cut(n);
        let (d0, d1) = dst.split_at_col_mut(mid);
        let (b0, b1) = b.split_at_col(mid);
        rayon::join(
            || split_matmul(d0, accum, a, b0, alpha, first),
            || split_matmul(d1, accum, a, b1, alpha, pieces - first),
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn small_gemm(
    dst: &mut [f32],
    lds: usize,
    a: &Strided<&[f32]>,
    op_a: Op,
    b: &Strided<&[f32]>,
    op_b: Op,
    (m, n, k): (usize, usize, usize),
    alpha: f32,
    accumulate: bool,
) {
    let (ad, lda, bd, ldb) = (a.data, a.row_stride, b.data, b.row_stride);
    let a_at = |i: usize, p: usize| match op_a {
        Op::N => ad[i * lda + p],
        Op::T => ad[p * lda + i],
    };
    let b_at = |p: usize, j: usize| match op_b {
        Op::N => bd[p * ldb + j],
        Op::T => bd[j * ldb + p],
    };
    for i in 0..m {
        for j in 0..n {
            let mut s = 0.0f32;
            for p in 0..k {
                s += a_at(i, p) * b_at(p, j);
            }
            let d = &mut dst[i * lds + j];
            *d = if accumulate {
                *d + alpha * s
            } else {
                alpha * s
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn naive(a: &[f32], op_a: Op, b: &[f32], op_b: Op, m: usize, n: usize, k: usize) -> Vec<f64> {
        let mut out = vec![0.0f64; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for p in 0..k {
                    let av = if op_a == Op::N {
                        a[i * k + p]
                    } else {
                        a[p * m + i]
                    };
                    let bv = if op_b == Op::N {
                        b[p * n + j]
                    } else {
                        b[j * k + p]
                    };
                    s += av as f64 * bv as f64;
                }
                out[i * n + j] = s;
            }
        }
        out
    }

    #[test]
    fn matches_naive_triple_loop_for_all_transposes_and_sizes() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for &(m, n, k) in &[
            (3, 4, 5),
            (37, 29, 41),
            (64, 48, 3),
            (130, 70, 90),
            (1, 200, 33),
        ] {
            for op_a in [Op::N, Op::T] {
                for op_b in [Op::N, Op::T] {
                    let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let init: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let want = naive(&a, op_a, &b, op_b, m, n, k);
                    for accumulate in [false, true] {
                        for par in [Par::Seq, Par::rayon(2)] {
                            let mut dst = init.clone();
                            gemm(
                                &mut dst,
                                &a,
                                op_a,
                                &b,
                                op_b,
                                (m, n, k),
                                0.5,
                                accumulate,
                                par,
                            )
                            .unwrap();
                            for i in 0..m * n {
                                let base = if accumulate { init[i] as f64 } else { 0.0 };
                                let w = base + 0.5 * want[i];
                                assert!(
                                    (dst[i] as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                                    "({m},{n},{k}) {op_a:?}{op_b:?} acc={accumulate}: {} vs {w}",
                                    dst[i]
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn parallel_blocks_match_naive_and_repeat_bit_identically() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Tall (cut by rows) and wide (cut by columns) shapes above PARALLEL_PRODUCT, with 2
        // and 3 pieces (an uneven cut).
        for &(m, n, k) in &[(160, 150, 100), (40, 600, 100)] {
            assert!(m * n * k >= PARALLEL_PRODUCT);
            for op_a in [Op::N, Op::T] {
                for op_b in [Op::N, Op::T] {
                    let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let init: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let want = naive(&a, op_a, &b, op_b, m, n, k);
                    for threads in [2, 3] {
                        assert_eq!(pieces_for(m, n, k, threads), threads);
                        let run = || {
                            let mut dst = init.clone();
                            gemm(
                                &mut dst,
                                &a,
                                op_a,
                                &b,
                                op_b,
                                (m, n, k),
                                -1.5,
                                true,
                                Par::rayon(threads),
                            )
                            .unwrap();
                            dst
                        };
                        let dst = run();
                        for i in 0..m * n {
                            let w = init[i] as f64 - 1.5 * want[i];
                            assert!(
                                (dst[i] as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                                "({m},{n},{k}) {op_a:?}{op_b:?} threads={threads}: {} vs {w}",
                                dst[i]
                            );
                        }
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(&dst), bits(&run()));
                    }
                }
            }
        }
        assert_eq!(pieces_for(1000, 1000, 1000, 1), 1);
        assert_eq!(pieces_for(10, 10, 10, 4), 1);
    }

    #[test]
    fn strided_blocks_match_naive_on_copied_blocks() {
        // dst[:, 2..2+n] += a[:, 1..1+k] · w[:, 3..3+n]ᵀ-style products on blocks of wider
        // matrices, compared with the same product on compacted copies.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for &(m, n, k) in &[(5, 4, 3), (40, 33, 27)] {
            for op_b in [Op::N, Op::T] {
                let (lda, ldb, ldd) = (k + 3, if op_b == Op::N { n + 5 } else { k + 5 }, n + 4);
                let b_rows = if op_b == Op::N { k } else { n };
                let b_cols = if op_b == Op::N { n } else { k };
                let a: Vec<f32> = (0..m * lda).map(|_| rng.random_range(-1.0..1.0)).collect();
                let b: Vec<f32> = (0..b_rows * ldb)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let mut dst: Vec<f32> = (0..m * ldd).map(|_| rng.random_range(-1.0..1.0)).collect();
                let a_c: Vec<f32> = (0..m)
                    .flat_map(|r| a[r * lda + 1..r * lda + 1 + k].to_vec())
                    .collect();
                let b_c: Vec<f32> = (0..b_rows)
                    .flat_map(|r| b[r * ldb + 2..r * ldb + 2 + b_cols].to_vec())
                    .collect();
                let want = naive(&a_c, Op::N, &b_c, op_b, m, n, k);
                let before = dst.clone();
                gemm_strided(
                    Strided::new(&mut dst[2..], ldd),
                    Strided::new(&a[1..], lda),
                    Op::N,
                    Strided::new(&b[2..], ldb),
                    op_b,
                    (m, n, k),
                    1.0,
                    true,
                    Par::Seq,
                )
                .unwrap();
                for r in 0..m {
                    for c in 0..ldd {
                        let i = r * ldd + c;
                        if (2..2 + n).contains(&c) {
                            let w = before[i] as f64 + want[r * n + c - 2];
                            assert!((dst[i] as f64 - w).abs() < 1e-4, "{m},{n},{k}");
                        } else {
                            assert_eq!(dst[i], before[i], "outside the block must be untouched");
                        }
                    }
                }
            }
        }
        let mut d = vec![0.0f32; 10];
        let err = gemm_strided(
            Strided::new(&mut d, 4),
            Strided::new(&[0.0; 6], 2),
            Op::N,
            Strided::new(&[0.0; 8], 4),
            Op::N,
            (3, 4, 2),
            1.0,
            false,
            Par::Seq,
        );
        assert!(matches!(
            err,
            Err(crate::NnError::Shape {
                buffer: "dst",
                expected: 12,
                ..
            })
        ));
    }

    #[test]
    fn rejects_wrong_lengths_and_handles_empty_depth() {
        let mut dst = vec![1.0f32; 6];
        let err = gemm(
            &mut dst,
            &[0.0; 5],
            Op::N,
            &[0.0; 12],
            Op::N,
            (2, 3, 4),
            1.0,
            false,
            Par::Seq,
        );
        assert!(matches!(
            err,
            Err(crate::NnError::Shape {
                buffer: "a",
                expected: 8,
                got: 5,
                ..
            })
        ));
        gemm(
            &mut dst,
            &[],
            Op::N,
            &[],
            Op::N,
            (2, 3, 0),
            1.0,
            true,
            Par::Seq,
        )
        .unwrap();
        assert_eq!(dst, vec![1.0; 6]);
        gemm(
            &mut dst,
            &[],
            Op::N,
            &[],
            Op::N,
            (2, 3, 0),
            1.0,
            false,
            Par::Seq,
        )
        .unwrap();
        assert_eq!(dst, vec![0.0; 6]);
    }
}
