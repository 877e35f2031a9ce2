//! Scaled dot-product attention over head-major buffers, memory-aware.
//!
//! Buffers are `[batch·heads, points, d_head]` (each (cloud, head) pair contiguous). Each pair is
//! one parallel task, and within it queries are processed `query_chunk` rows at a time, so the
//! scratch is `query_chunk × points` per thread instead of the full `points × points` score
//! matrix, and nothing of size `points²` is stored: the forward pass keeps each query row's
//! score maximum and the reciprocal of its exponential sum, and the backward pass recomputes the
//! probabilities from them — bit-identical to the forward ones, since the same products and the
//! same element-wise kernel run again.
//!
//! The products run on the crate's register-tiled AVX-512 kernels for 16- and 32-channel
//! heads (the keys and values transposed once per pair, score rows padded off 4 KiB multiples)
//! and through faer otherwise.

use crate::attention_kernels::{HeadKernels, Rows, add_transposed, scratch_stride, transpose_into};
use crate::error::{NnError, Result, check_len, check_nonzero};
use crate::gemm::{Op, gemm};
use crate::par::chunks3_mut;
use crate::simd::{
    exp_rows_given_max, softmax_rows, softmax_rows_backward, softmax_rows_recompute,
};
use faer::Par;

/// Per-query softmax statistics kept by [`attention_forward`], `[batch·heads, points]` each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AttentionStats {
    /// Maximum scaled score of each query row.
    pub row_max: Vec<f32>,
    /// `1 / Σ_j exp(s_ij − max_i)` of each query row.
    pub row_inv_sum: Vec<f32>,
}

/// Shape of an attention call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AttentionShape {
    /// Independent (cloud, head) pairs.
    pub batch_heads: usize,
    /// Points per cloud (queries = keys = values).
    pub points: usize,
    /// Channels per head.
    pub d_head: usize,
    /// Query rows processed at once (memory: `query_chunk · points` floats per thread).
    pub query_chunk: usize,
}

impl AttentionShape {
    fn check(&self, op: &'static str, bufs: &[(&'static str, usize)]) -> Result<()> {
        check_nonzero(op, "points", self.points)?;
        check_nonzero(op, "d_head", self.d_head)?;
        check_nonzero(op, "query_chunk", self.query_chunk)?;
        let len = self.batch_heads * self.points * self.d_head;
        for &(name, got) in bufs {
            check_len(op, name, got, len, || format!("{self:?}"))?;
        }
        Ok(())
    }

    fn scale(&self) -> f32 {
        1.0 / (self.d_head as f32).sqrt()
    }
}

/// `o = softmax(q·kᵀ/√d_head)·v` for every (cloud, head) pair; fills `stats`.
pub fn attention_forward(
    o: &mut [f32],
    stats: &mut AttentionStats,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    shape: AttentionShape,
    par: Par,
) -> Result<()> {
    shape.check(
        "attention_forward",
        &[
            ("o", o.len()),
            ("q", q.len()),
            ("k", k.len()),
            ("v", v.len()),
        ],
    )?;
    let AttentionShape {
        batch_heads,
        points: n,
        d_head: dh,
        query_chunk,
    } = shape;
    let chunk = query_chunk.min(n);
    let scale = shape.scale();
    stats.row_max.resize(batch_heads * n, 0.0);
    stats.row_inv_sum.resize(batch_heads * n, 0.0);
    let result = std::sync::Mutex::new(Ok(()));
    chunks3_mut(
        par,
        o,
        n * dh,
        &mut stats.row_max,
        n,
        &mut stats.row_inv_sum,
        n,
        |t, o_t, rm_t, ri_t| {
            let base = t * n * dh;
            let (q_t, k_t, v_t) = (
                &q[base..base + n * dh],
                &k[base..base + n * dh],
                &v[base..base + n * dh],
            );
            let kernels = HeadKernels::new(dh);
            let ld = scratch_stride(kernels, n);
            let kt_len = if kernels.is_some() { dh * ld } else { 0 };
            with_scratch(chunk * ld + kt_len, kernels.is_none(), |buf| {
                let (s, kt) = buf.split_at_mut(chunk * ld);
                if kernels.is_some() {
                    transpose_into(kt, ld, k_t, (n, dh), scale);
                }
                let mut run = || -> Result<()> {
                    for i0 in (0..n).step_by(chunk) {
                        let rows = chunk.min(n - i0);
                        let s = &mut s[..rows * ld];
                        let q_c = &q_t[i0 * dh..(i0 + rows) * dh];
                        let o_c = &mut o_t[i0 * dh..(i0 + rows) * dh];
                        let (rm, ri) = (&mut rm_t[i0..i0 + rows], &mut ri_t[i0..i0 + rows]);
                        if let Some(kern) = kernels {
                            let io = ChunkIo { q_c, kt, v_t, o_c };
                            kernel_chunk_forward(kern, s, io, rm, ri, (n, ld, dh));
                            continue;
                        }
                        gemm(
                            s,
                            q_c,
                            Op::N,
                            k_t,
                            Op::T,
                            (rows, n, dh),
                            scale,
                            false,
                            Par::Seq,
                        )?;
                        softmax_rows(s, n, n, rm, ri);
                        gemm(
                            o_c,
                            s,
                            Op::N,
                            v_t,
                            Op::N,
                            (rows, dh, n),
                            1.0,
                            false,
                            Par::Seq,
                        )?;
                    }
                    Ok(())
                };
                record(&result, run());
            });
        },
    );
    take(result)
}

/// One query chunk's operands for [`kernel_chunk_forward`].
pub(crate) struct ChunkIo<'a> {
    pub(crate) q_c: &'a [f32],
    /// The keys transposed (and scaled by `1/√d_head`), rows `ld` apart.
    pub(crate) kt: &'a [f32],
    pub(crate) v_t: &'a [f32],
    pub(crate) o_c: &'a mut [f32],
}

/// `o_c = softmax(q_c·ktᵀ)·v` for one query chunk on the AVX-512 kernels, `s` its score
/// scratch, recording each row's maximum and `1/Σ exp`. The score kernel finds the maxima; the
/// exponentials weight the values unnormalised and the `d_head`-wide output rows are divided
/// instead of the `points`-wide probability rows. Training's forward and inference share it.
pub(crate) fn kernel_chunk_forward(
    kern: HeadKernels,
    s: &mut [f32],
    io: ChunkIo<'_>,
    row_max: &mut [f32],
    row_inv_sum: &mut [f32],
    (n, ld, dh): (usize, usize, usize),
) {
    row_max.fill(f32::NEG_INFINITY);
    let (s_rows, kt_rows) = (Rows::new(&mut *s, n, ld), Rows::new(io.kt, n, ld));
    kern.scores(s_rows, io.q_c, kt_rows, Some(&mut *row_max));
    exp_rows_given_max(s, n, ld, row_max, row_inv_sum);
    kern.weighted_values(io.o_c, Rows::new(&*s, n, ld), io.v_t, 1.0, false);
    for (row, &r) in io.o_c.chunks_exact_mut(dh).zip(&*row_inv_sum) {
        row.iter_mut().for_each(|x| *x *= r);
    }
}

thread_local! {
    /// Each thread's attention scratch, reused from one (cloud, head) pair to the next.
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` on `len` floats of this thread's scratch. Their contents are whatever an earlier
/// pair left unless `zeroed`: the kernel paths write every element they read (a fresh zeroed
/// buffer per pair cost tens of MiB of memset and page faults a pass), and faer's path asks for
/// zeros.
pub(crate) fn with_scratch<R>(len: usize, zeroed: bool, f: impl FnOnce(&mut [f32]) -> R) -> R {
    let mut buf = SCRATCH.with(|c| c.take());
    if buf.len() < len {
        buf.resize(len, 0.0);
    }
    if zeroed {
        buf[..len].fill(0.0);
    }
    let r = f(&mut buf[..len]);
    SCRATCH.with(|c| *c.borrow_mut() = buf);
    r
}

/// Keeps the first error a parallel task reports.
pub(crate) fn record(slot: &std::sync::Mutex<Result<()>>, r: Result<()>) {
    if let Err(e) = r
        && let Ok(mut g) = slot.lock()
        && g.is_ok()
    {
        *g = Err(e);
    }
}

pub(crate) fn take(slot: std::sync::Mutex<Result<()>>) -> Result<()> {
    slot.into_inner().unwrap_or_else(|p| p.into_inner())
}

/// Gradients of [`attention_forward`]: adds into `dq`, `dk` and `dv` given `d_o` and the
/// forward pass's inputs, output and statistics.
#[allow(clippy::too_many_arguments)]
pub fn attention_backward(
    dq: &mut [f32],
    dk: &mut [f32],
    dv: &mut [f32],
    d_o: &[f32],
    q: &[f32],
    k: &[f32],
    v: &[f32],
    o: &[f32],
    stats: &AttentionStats,
    shape: AttentionShape,
    par: Par,
) -> Result<()> {
    let op = "attention_backward";
    shape.check(
        op,
        &[
            ("dq", dq.len()),
            ("dk", dk.len()),
            ("dv", dv.len()),
            ("d_o", d_o.len()),
            ("q", q.len()),
            ("k", k.len()),
            ("v", v.len()),
            ("o", o.len()),
        ],
    )?;
    let AttentionShape {
        batch_heads,
        points: n,
        d_head: dh,
        query_chunk,
    } = shape;
    for (name, len) in [
        ("stats.row_max", stats.row_max.len()),
        ("stats.row_inv_sum", stats.row_inv_sum.len()),
    ] {
        if len != batch_heads * n {
            return Err(NnError::Shape {
                op,
                buffer: name,
                expected: batch_heads * n,
                got: len,
                shape: format!("{shape:?}"),
            });
        }
    }
    let chunk = query_chunk.min(n);
    let scale = shape.scale();
    let result = std::sync::Mutex::new(Ok(()));
    let task = |t: usize, dq_t: &mut [f32], dk_t: &mut [f32], dv_t: &mut [f32]| {
        let base = t * n * dh;
        let span = base..base + n * dh;
        let (q_t, k_t, v_t) = (&q[span.clone()], &k[span.clone()], &v[span.clone()]);
        let (o_t, do_t) = (&o[span.clone()], &d_o[span]);
        let rm = &stats.row_max[t * n..(t + 1) * n];
        let ri = &stats.row_inv_sum[t * n..(t + 1) * n];
        let kernels = HeadKernels::new(dh);
        let ld = scratch_stride(kernels, n);
        let t_len = if kernels.is_some() { dh * ld } else { 0 };
        let len = 2 * chunk * ld + chunk + 2 * dh * ld + 2 * t_len;
        with_scratch(len, kernels.is_none(), |buf| {
            let (p, rest) = buf.split_at_mut(chunk * ld);
            let (dp, rest) = rest.split_at_mut(chunk * ld);
            let (delta, rest) = rest.split_at_mut(chunk);
            // dKᵀ and dVᵀ, `[d_head, points]`: as `dh × n` products of depth `rows` they run
            // markedly faster than `n × dh` ones; transposed into dk/dv once at the end. They
            // accumulate, so they start at zero.
            let (dkt, rest) = rest.split_at_mut(dh * ld);
            let (dvt, rest) = rest.split_at_mut(dh * ld);
            dkt.fill(0.0);
            dvt.fill(0.0);
            let (kt, vt) = rest.split_at_mut(t_len);
            if kernels.is_some() {
                transpose_into(kt, ld, k_t, (n, dh), scale);
                transpose_into(vt, ld, v_t, (n, dh), 1.0);
            }
            let mut run = || -> Result<()> {
                for i0 in (0..n).step_by(chunk) {
                    let rows = chunk.min(n - i0);
                    let (p, dp) = (&mut p[..rows * ld], &mut dp[..rows * ld]);
                    let delta = &mut delta[..rows];
                    let rs = i0 * dh..(i0 + rows) * dh;
                    let (q_c, do_c) = (&q_t[rs.clone()], &do_t[rs.clone()]);
                    // δ_i = Σ_j P_ij dP_ij = dO_i · O_i.
                    for (r, d) in delta.iter_mut().enumerate() {
                        let a = &do_c[r * dh..(r + 1) * dh];
                        let b = &o_t[(i0 + r) * dh..(i0 + r + 1) * dh];
                        *d = a.iter().zip(b).map(|(x, y)| x * y).sum();
                    }
                    if let Some(kern) = kernels {
                        let (rm, ri) = (&rm[i0..i0 + rows], &ri[i0..i0 + rows]);
                        kern.scores_softmax(
                            Rows::new(&mut *p, n, ld),
                            q_c,
                            Rows::new(&*kt, n, ld),
                            rm,
                            ri,
                        );
                        let pr = Rows::new(&*p, n, ld);
                        kern.transposed_times(Rows::new(&mut *dvt, n, ld), do_c, pr, 1.0);
                        kern.scores_softmax_grad(
                            Rows::new(&mut *dp, n, ld),
                            do_c,
                            Rows::new(&*vt, n, ld),
                            Rows::new(&*p, n, ld),
                            delta,
                        );
                        let dpr = Rows::new(&*dp, n, ld);
                        kern.weighted_values(&mut dq_t[rs], dpr, k_t, scale, true);
                        let dpr = Rows::new(&*dp, n, ld);
                        kern.transposed_times(Rows::new(&mut *dkt, n, ld), q_c, dpr, scale);
                        continue;
                    }
                    gemm(
                        p,
                        q_c,
                        Op::N,
                        k_t,
                        Op::T,
                        (rows, n, dh),
                        scale,
                        false,
                        Par::Seq,
                    )?;
                    softmax_rows_recompute(p, n, n, &rm[i0..i0 + rows], &ri[i0..i0 + rows]);
                    gemm(
                        &mut *dvt,
                        do_c,
                        Op::T,
                        p,
                        Op::N,
                        (dh, n, rows),
                        1.0,
                        true,
                        Par::Seq,
                    )?;
                    gemm(
                        dp,
                        do_c,
                        Op::N,
                        v_t,
                        Op::T,
                        (rows, n, dh),
                        1.0,
                        false,
                        Par::Seq,
                    )?;
                    softmax_rows_backward(dp, p, n, n, delta);
                    let dq_c = &mut dq_t[rs];
                    gemm(
                        dq_c,
                        dp,
                        Op::N,
                        k_t,
                        Op::N,
                        (rows, dh, n),
                        scale,
                        true,
                        Par::Seq,
                    )?;
                    gemm(
                        &mut *dkt,
                        q_c,
                        Op::T,
                        dp,
                        Op::N,
                        (dh, n, rows),
                        scale,
                        true,
                        Par::Seq,
                    )?;
                }
                add_transposed(dk_t, dkt, ld, n, dh);
                add_transposed(dv_t, dvt, ld, n, dh);
                Ok(())
            };
            record(&result, run());
        });
    };
    chunks3_mut(par, dq, n * dh, dk, n * dh, dv, n * dh, task);
    take(result)
}

/// One head's row of `d_head` floats. The common widths get a copy of constant length, which
/// compiles to a few vector moves; a length known only at run time is a `memcpy` call per
/// 64-byte row, about a million calls a training step at the paper's sizes.
#[inline(always)]
fn copy_head_row(dst: &mut [f32], src: &[f32]) {
    match dst.len() {
        16 => dst[..16].copy_from_slice(&src[..16]),
        32 => dst[..32].copy_from_slice(&src[..32]),
        _ => dst.copy_from_slice(src),
    }
}

/// Copies `[batch·points, ld]` token-major columns `col0 + h·d_head ..` into head-major
/// `[batch, heads, points, d_head]` (`col0` picks Q, K or V out of a fused projection).
#[allow(clippy::too_many_arguments)]
pub(crate) fn split_heads(
    dst: &mut [f32],
    src: &[f32],
    ld: usize,
    col0: usize,
    heads: usize,
    points: usize,
    dh: usize,
    par: Par,
) {
    let per_batch = heads * points * dh;
    if per_batch == 0 {
        return;
    }
    crate::par::chunks_mut(par, dst, per_batch, |b, d_b| {
        for h in 0..heads {
            for n in 0..points {
                let s = (b * points + n) * ld + col0 + h * dh;
                let d = (h * points + n) * dh;
                copy_head_row(&mut d_b[d..d + dh], &src[s..s + dh]);
            }
        }
    });
}

/// The inverse of [`split_heads`]: head-major `src` into columns `col0 + h·d_head ..` of the
/// token-major `dst [batch·points, ld]` (other columns untouched).
#[allow(clippy::too_many_arguments)]
pub(crate) fn merge_heads(
    dst: &mut [f32],
    ld: usize,
    col0: usize,
    src: &[f32],
    heads: usize,
    points: usize,
    dh: usize,
    par: Par,
) {
    if points == 0 || ld == 0 {
        return;
    }
    crate::par::chunks_mut(par, dst, points * ld, |b, d_b| {
        for h in 0..heads {
            for n in 0..points {
                let s = ((b * heads + h) * points + n) * dh;
                let d = n * ld + col0 + h * dh;
                copy_head_row(&mut d_b[d..d + dh], &src[s..s + dh]);
            }
        }
    });
}
