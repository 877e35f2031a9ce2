"""transsc.torch's losses: forward equal to transsc.emd/chamfer, backward equal to finite
differences and to the Rust gradient. Skipped where torch is not installed."""

import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import transsc  # noqa: E402
from transsc.torch import ChamferLoss, EMDLoss  # noqa: E402

from conftest import ROOT  # noqa: E402


def batch(seed, b=3, n=64):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, n, 3, generator=g, dtype=torch.float64)


def test_forward_equals_the_numpy_functions():
    a, b = batch(0), batch(1)
    costs = transsc.emd_batch(a.numpy(), b.numpy()).cost
    assert EMDLoss()(a, b).item() == pytest.approx(costs.mean(), rel=1e-12)
    per_pair = EMDLoss(reduction="none")(a, b)
    np.testing.assert_allclose(per_pair.numpy(), costs, rtol=1e-12)
    cd = transsc.chamfer_batch(a.numpy(), b.numpy(), "l1")
    assert ChamferLoss("l1", reduction="sum")(a, b).item() == pytest.approx(cd.sum(), rel=1e-12)
    # A single (N, 3) pair gives a scalar.
    assert EMDLoss()(a[0], b[0]).item() == pytest.approx(costs[0], rel=1e-12)


@pytest.mark.parametrize("loss", [EMDLoss(eps=1e-5), ChamferLoss("l2"), ChamferLoss("l1")])
def test_backward_equals_finite_differences(loss):
    a = batch(2, b=2, n=8).requires_grad_()
    b = (batch(3, b=2, n=8) * 0.5 + 0.6).requires_grad_()
    weights = torch.tensor([0.3, 1.7], dtype=torch.float64)
    # A weighted sum of the per-pair values exercises the backward's per-pair scaling.
    loss.reduction = "none"
    (loss(a, b) * weights).sum().backward()

    def numeric(x, other, first):
        g = torch.zeros_like(x)
        h = 1e-4
        for idx in np.ndindex(*x.shape):
            up, down = x.detach().clone(), x.detach().clone()
            up[idx] += h
            down[idx] -= h
            f = lambda y: (loss(y, other) if first else loss(other, y)) @ weights  # noqa: E731
            g[idx] = (f(up) - f(down)) / (2 * h)
        return g

    torch.testing.assert_close(a.grad, numeric(a, b.detach(), True), atol=2e-3, rtol=0)
    torch.testing.assert_close(b.grad, numeric(b, a.detach(), False), atol=2e-3, rtol=0)


def test_backward_equals_the_rust_gradient():
    a = batch(4).float().requires_grad_()
    b = batch(5).float()
    EMDLoss(reduction="sum")(a, b).backward()
    _, grad_a, _ = transsc._core.emd_with_gradients(a.detach().numpy(), b.numpy(), None, None)
    np.testing.assert_array_equal(a.grad.numpy(), grad_a.reshape(a.shape))


def test_bad_tensors_raise():
    a = batch(0)
    with pytest.raises(ValueError, match=r"shape \(B, N, 3\)"):
        EMDLoss()(a[..., :2], a[..., :2])
    with pytest.raises(ValueError, match="float32 or float64"):
        EMDLoss()(a.int(), a.int())
    with pytest.raises(ValueError, match="reduction"):
        EMDLoss(reduction="max")(a, a)


def test_the_toy_training_example_lowers_the_loss():
    script = ROOT / "crates" / "python" / "examples" / "train_toy.py"
    out = subprocess.run(
        [sys.executable, str(script), "--steps", "60"], capture_output=True, text=True, check=True
    )
    values = dict(line.rsplit(" ", 1) for line in out.stdout.splitlines() if "EMD " in line[:12])
    first, last = float(values["initial EMD"]), float(values["final EMD"])
    assert last < 0.7 * first, out.stdout
