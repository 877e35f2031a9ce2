"""The gradients behind transsc.torch, without torch: equal to central finite differences of
the forward value, and to the closed form of the matched distance."""

import numpy as np
import pytest

from transsc import _core


def finite_difference(f, x, h):
    g = np.zeros_like(x, dtype=np.float64)
    for idx in np.ndindex(*x.shape):
        up, down = x.copy(), x.copy()
        up[idx] += h
        down[idx] -= h
        g[idx] = (f(up) - f(down)) / (2 * h)
    return g


def well_separated(n, seed):
    # Points on a coarse jittered grid: the optimal matching and the nearest neighbours stay
    # unique under a small perturbation, so the value is differentiable there.
    rng = np.random.default_rng(seed)
    g = np.arange(2) * 0.3
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n]
    return (grid + rng.random(grid.shape) * 0.05).astype(np.float64)


def test_emd_gradient_equals_finite_differences_both_ways():
    a = well_separated(8, 1)[None]
    b = (well_separated(8, 2) + [0.04, -0.02, 0.03])[None, ::-1].copy()
    value, grad_a, grad_b = _core.emd_with_gradients(a, b, 1e-5)
    f_a = lambda x: _core.emd_with_gradients(x, b, 1e-5)[0][0]  # noqa: E731
    f_b = lambda x: _core.emd_with_gradients(a, x, 1e-5)[0][0]  # noqa: E731
    np.testing.assert_allclose(grad_a, finite_difference(f_a, a, 1e-3)[0], atol=2e-3)
    np.testing.assert_allclose(grad_b, finite_difference(f_b, b, 1e-3)[0], atol=2e-3)
    # The closed form: unit vectors from the match, over n.
    cost, assignment, _ = _core.emd(a[0], b[0], 1e-5)
    diff = a[0] - b[0][assignment]
    np.testing.assert_allclose(
        grad_a, diff / np.linalg.norm(diff, axis=1, keepdims=True) / 8, rtol=1e-5, atol=1e-7
    )
    assert value[0] == cost


@pytest.mark.parametrize("convention", ["l2", "l1"])
def test_chamfer_gradient_equals_finite_differences(convention):
    a = well_separated(8, 3)[None]
    b = (well_separated(6, 4) + 0.02)[None]
    _, grad_a, grad_b = _core.chamfer_with_gradients(a, b, convention)
    f_a = lambda x: _core.chamfer(x[0], b[0], convention)  # noqa: E731
    f_b = lambda x: _core.chamfer(a[0], x[0], convention)  # noqa: E731
    np.testing.assert_allclose(grad_a, finite_difference(f_a, a, 1e-4)[0], atol=1e-4)
    np.testing.assert_allclose(grad_b, finite_difference(f_b, b, 1e-4)[0], atol=1e-4)
