"""EMD and Chamfer as PyTorch losses on the CPU, with no CUDA extension to compile.

``EMDLoss`` and ``ChamferLoss`` are ``torch.nn.Module``s over ``torch.autograd.Function``s
that call transsc's Rust code: the forward value is :func:`transsc.emd_batch`'s (or
:func:`transsc.chamfer_batch`'s), and the backward pass is the exact gradient of that value
with the matching held fixed (the auction's bijection for EMD, the nearest neighbours for
Chamfer), which is the gradient wherever the matching is unique. Both take ``(B, N, 3)`` (or
``(N, 3)``) float32/float64 CPU tensors and return the mean over the batch (``reduction=
"mean"``), the per-pair values (``"none"``) or their sum (``"sum"``).

Unlike the CUDA "EMD" of MSN, which is not a bijection, the EMD here is a true one-to-one
matching within ``eps`` metres of the optimum, proven per pair (``transsc.emd``'s
``gap_bound``).

Requires ``torch`` (``pip install torch``); nothing else in transsc does.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import torch

from . import _core

__all__ = ["EMDLoss", "ChamferLoss", "emd_loss", "chamfer_loss"]


def _as_batch(t: torch.Tensor, name: str) -> tuple[np.ndarray, bool]:
    if not isinstance(t, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got a {type(t).__name__}")
    if t.device.type != "cpu":
        raise ValueError(f"{name}: expected a CPU tensor, got one on {t.device}; call .cpu()")
    if t.dtype not in (torch.float32, torch.float64):
        raise ValueError(f"{name}: expected float32 or float64, got {t.dtype}")
    single = t.dim() == 2
    if single:
        t = t.unsqueeze(0)
    if t.dim() != 3 or t.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (B, N, 3) or (N, 3), got {tuple(t.shape)}")
    return t.detach().contiguous().numpy(), single


def _reduce(values: torch.Tensor, reduction: str) -> torch.Tensor:
    if reduction == "mean":
        return values.mean()
    if reduction == "sum":
        return values.sum()
    if reduction == "none":
        return values
    raise ValueError(f'reduction: expected "mean", "sum" or "none", got {reduction!r}')


class _MatchedDistance(torch.autograd.Function):
    """Per-pair values of a matching-based distance; backward scales the stored gradients."""

    @staticmethod
    def forward(ctx, a, b, kind, option, threads):  # noqa: D401 - torch's signature
        a_np, single = _as_batch(a, "a")
        b_np, _ = _as_batch(b, "b")
        if kind == "emd":
            values, grad_a, grad_b = _core.emd_with_gradients(a_np, b_np, option, threads)
        else:
            values, grad_a, grad_b = _core.chamfer_with_gradients(a_np, b_np, option, threads)
        grad_a = torch.from_numpy(grad_a.reshape(a_np.shape)).to(a.dtype)
        grad_b = torch.from_numpy(grad_b.reshape(b_np.shape)).to(b.dtype)
        if single:
            grad_a, grad_b = grad_a[0], grad_b[0]
        ctx.save_for_backward(grad_a, grad_b)
        ctx.single = single
        out = torch.from_numpy(values).to(a.dtype)
        return out[0] if single else out

    @staticmethod
    def backward(ctx, grad_out):
        grad_a, grad_b = ctx.saved_tensors
        if ctx.single:
            scale = grad_out
        else:
            scale = grad_out.view(-1, 1, 1)
        ga = grad_a * scale if ctx.needs_input_grad[0] else None
        gb = grad_b * scale if ctx.needs_input_grad[1] else None
        return ga, gb, None, None, None


def emd_loss(
    a: torch.Tensor,
    b: torch.Tensor,
    eps: Optional[float] = None,
    reduction: str = "mean",
    threads: Optional[int] = None,
) -> torch.Tensor:
    """The auction EMD (mean matched distance, metres) of each pair, reduced; see the module."""
    return _reduce(_MatchedDistance.apply(a, b, "emd", eps, threads), reduction)


def chamfer_loss(
    a: torch.Tensor,
    b: torch.Tensor,
    convention: str = "l2",
    reduction: str = "mean",
    threads: Optional[int] = None,
) -> torch.Tensor:
    """Chamfer distance (``"l2"``: m², ``"l1"``: m) of each pair, reduced; see the module."""
    if convention not in ("l1", "l2"):
        raise ValueError(f'convention: expected "l2" or "l1", got {convention!r}')
    return _reduce(_MatchedDistance.apply(a, b, "chamfer", convention, threads), reduction)


class EMDLoss(torch.nn.Module):
    """``EMDLoss(eps=None, reduction="mean")(pred, gt)``: :func:`emd_loss` as a module."""

    def __init__(self, eps: Optional[float] = None, reduction: str = "mean", threads: Optional[int] = None):
        super().__init__()
        self.eps, self.reduction, self.threads = eps, reduction, threads

    def forward(self, pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
        return emd_loss(pred, gt, self.eps, self.reduction, self.threads)


class ChamferLoss(torch.nn.Module):
    """``ChamferLoss(convention="l2", reduction="mean")(pred, gt)``: :func:`chamfer_loss`."""

    def __init__(self, convention: str = "l2", reduction: str = "mean", threads: Optional[int] = None):
        super().__init__()
        self.convention, self.reduction, self.threads = convention, reduction, threads

    def forward(self, pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
        return chamfer_loss(pred, gt, self.convention, self.reduction, self.threads)
