//! Deterministic parallel loops.
//!
//! Work is cut into chunks whose size depends only on the problem, never on the number of
//! threads, and every reduction combines per-chunk partial results in chunk order. So a result
//! is bit-identical whether it ran on one thread or many; `Par::Seq` simply runs the same
//! chunks in order. Parallel loops use the current rayon pool (run inside
//! `ThreadPool::install` to choose the thread count).

use faer::Par;
use rayon::prelude::*;

/// Runs `f(chunk_index, chunk)` over `chunk_len`-sized pieces of `data`.
pub(crate) fn chunks_mut<T, F>(par: Par, data: &mut [T], chunk_len: usize, f: F)
where
    T: Send,
    F: Fn(usize, &mut [T]) + Sync + Send,
{
    let chunk_len = chunk_len.max(1);
    match par {
        Par::Seq => data
            .chunks_mut(chunk_len)
            .enumerate()
            .for_each(|(i, c)| f(i, c)),
        Par::Rayon(_) => data
            .par_chunks_mut(chunk_len)
            .enumerate()
            .for_each(|(i, c)| f(i, c)),
    }
}

/// Runs `f(chunk_index, a_chunk, b_chunk)` over matching pieces of two buffers.
pub(crate) fn chunks2_mut<A, B, F>(
    par: Par,
    a: &mut [A],
    a_len: usize,
    b: &mut [B],
    b_len: usize,
    f: F,
) where
    A: Send,
    B: Send,
    F: Fn(usize, &mut [A], &mut [B]) + Sync + Send,
{
    let (a_len, b_len) = (a_len.max(1), b_len.max(1));
    match par {
        Par::Seq => a
            .chunks_mut(a_len)
            .zip(b.chunks_mut(b_len))
            .enumerate()
            .for_each(|(i, (x, y))| f(i, x, y)),
        Par::Rayon(_) => a
            .par_chunks_mut(a_len)
            .zip(b.par_chunks_mut(b_len))
            .enumerate()
            .for_each(|(i, (x, y))| f(i, x, y)),
    }
}

/// Runs `f(chunk_index, a_chunk, b_chunk, c_chunk)` over matching pieces of three buffers.
#[allow(clippy::too_many_arguments)]
pub(crate) fn chunks3_mut<A, B, C, F>(
    par: Par,
    a: &mut [A],
    a_len: usize,
    b: &mut [B],
    b_len: usize,
    c: &mut [C],
    c_len: usize,
    f: F,
) where
    A: Send,
    B: Send,
    C: Send,
    F: Fn(usize, &mut [A], &mut [B], &mut [C]) + Sync + Send,
{
    let (a_len, b_len, c_len) = (a_len.max(1), b_len.max(1), c_len.max(1));
    match par {
        Par::Seq => a
            .chunks_mut(a_len)
            .zip(b.chunks_mut(b_len))
            .zip(c.chunks_mut(c_len))
            .enumerate()
            .for_each(|(i, ((x, y), z))| f(i, x, y, z)),
        Par::Rayon(_) => a
            .par_chunks_mut(a_len)
            .zip(b.par_chunks_mut(b_len))
            .zip(c.par_chunks_mut(c_len))
            .enumerate()
            .for_each(|(i, ((x, y), z))| f(i, x, y, z)),
    }
}

/// Rows per chunk for row-wise kernels over `[rows, channels]` buffers: about 16 K values,
/// enough to amortise scheduling, few enough to balance two to sixteen threads.
pub(crate) fn rows_per_chunk(channels: usize) -> usize {
    (16 * 1024 / channels.max(1)).clamp(1, 4096)
}

/// Column sums of a row-major `[rows, cols]` matrix, each partial over a fixed block of rows
/// and the blocks added in order, so the result does not depend on the thread count.
/// `row_fn(row, acc)` adds one row's contribution to the `cols`-long accumulator `acc`.
pub(crate) fn column_reduce<F>(par: Par, rows: usize, cols: usize, out: &mut [f64], row_fn: F)
where
    F: Fn(usize, &mut [f32]) + Sync + Send,
{
    // Per-block sums are f32 (fast, and short: 256 rows), blocks combine in f64.
    const BLOCK: usize = 256;
    let blocks = rows.div_ceil(BLOCK);
    let mut partial = vec![0.0f32; blocks * cols];
    chunks_mut(par, &mut partial, cols, |blk, acc| {
        let end = ((blk + 1) * BLOCK).min(rows);
        for r in blk * BLOCK..end {
            row_fn(r, acc);
        }
    });
    out.fill(0.0);
    for p in partial.chunks_exact(cols.max(1)) {
        for (o, &v) in out.iter_mut().zip(p) {
            *o += v as f64;
        }
    }
}
