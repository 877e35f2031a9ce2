"""transsc.emd / chamfer / fscore against independent references: scipy's exact assignment
(linear_sum_assignment) and scipy's kd-tree (cKDTree)."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

import transsc


def exact_emd(a, b):
    cost = cdist(a.astype(np.float64), b.astype(np.float64))
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols].mean()


def clouds():
    rng = np.random.default_rng(7)
    cube = rng.random((300, 3), dtype=np.float32)
    sphere = rng.normal(size=(400, 3)).astype(np.float32)
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    g = np.arange(8, dtype=np.float32) * 0.01
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return {
        "random": (cube, rng.random((300, 3), dtype=np.float32)),
        "sphere vs shifted sphere": (sphere, sphere[::-1] + np.float32([0.05, 0.0, 0.0])),
        # A grid against itself shifted by half a step: many equally good matchings.
        "grid, ties": (grid, grid + np.float32([0.005, 0.0, 0.0])),
        "duplicated points": (np.repeat(cube[:50], 4, axis=0), cube[:200]),
        "millimetre scale": (cube * 1e-3, cube[::-1] * 1e-3 + 1e-4),
    }


@pytest.mark.parametrize("name", list(clouds()))
def test_emd_is_within_its_bound_of_the_exact_assignment(name):
    a, b = clouds()[name]
    cost, assignment, gap = transsc.emd(a, b)
    exact = exact_emd(a, b)
    assert sorted(assignment.tolist()) == list(range(len(a))), "not a bijection"
    matched = np.linalg.norm(a.astype(np.float64) - b[assignment].astype(np.float64), axis=1)
    assert cost == pytest.approx(matched.mean(), rel=1e-6, abs=1e-12)
    # The proof: the optimum lies in [cost - gap, cost] (rounding of f32 allowed for).
    assert cost - gap <= exact * (1 + 1e-6) + 1e-12
    assert exact <= cost * (1 + 1e-6) + 1e-12
    assert gap <= 1e-4 + 1e-12


def test_emd_eps_sets_the_guarantee():
    a, b = clouds()["random"]
    coarse = transsc.emd(a, b, eps=1e-2)
    fine = transsc.emd(a, b, eps=1e-5)
    exact = exact_emd(a, b)
    assert coarse.gap_bound <= 1e-2 and fine.gap_bound <= 1e-5
    assert fine.cost - exact <= 1e-5 + 1e-9
    with pytest.raises(ValueError, match="invalid eps"):
        transsc.emd(a, b, eps=-1.0)


def test_emd_takes_float64_and_strided_arrays():
    a, b = clouds()["random"]
    ref = transsc.emd(a, b)
    # Fortran order, a float64 copy and a strided view hold the same points.
    got64 = transsc.emd(a.astype(np.float64), np.asfortranarray(b))
    assert got64.cost == ref.cost and (got64.assignment == ref.assignment).all()
    wide = np.zeros((len(a), 6), dtype=np.float32)
    wide[:, ::2] = a
    strided = wide[:, ::2]
    assert not strided.flags.c_contiguous
    assert transsc.emd(strided, b).cost == ref.cost


def test_batched_forms_equal_the_single_ones():
    rng = np.random.default_rng(3)
    a = rng.random((4, 128, 3), dtype=np.float32)
    b = rng.random((4, 128, 3), dtype=np.float32)
    c = rng.random((4, 90, 3), dtype=np.float32)
    costs, assignments, gaps = transsc.emd_batch(a, b, threads=2)
    assert costs.shape == (4,) and assignments.shape == (4, 128) and gaps.shape == (4,)
    for i in range(4):
        single = transsc.emd(a[i], b[i])
        assert costs[i] == single.cost and (assignments[i] == single.assignment).all()
    for conv in ("l1", "l2"):
        batch = transsc.chamfer_batch(a, c, convention=conv)
        assert batch.tolist() == [transsc.chamfer(a[i], c[i], conv) for i in range(4)]
    f = transsc.fscore_batch(a, c, 0.05)
    assert f.fscore.tolist() == [transsc.fscore(a[i], c[i], 0.05).fscore for i in range(4)]
    # The thread count never changes a result.
    assert (transsc.emd_batch(a, b, threads=1).cost == costs).all()


def test_chamfer_matches_a_kd_tree():
    rng = np.random.default_rng(11)
    a = rng.random((500, 3), dtype=np.float32)
    b = rng.random((700, 3), dtype=np.float32) * 1.2
    d_ab, _ = cKDTree(b.astype(np.float64)).query(a.astype(np.float64))
    d_ba, _ = cKDTree(a.astype(np.float64)).query(b.astype(np.float64))
    assert transsc.chamfer(a, b) == pytest.approx((d_ab**2).mean() + (d_ba**2).mean(), rel=1e-5)
    assert transsc.chamfer(a, b, convention="l1") == pytest.approx(
        0.5 * (d_ab.mean() + d_ba.mean()), rel=1e-5
    )
    with pytest.raises(ValueError, match="convention"):
        transsc.chamfer(a, b, convention="l3")


def test_fscore_matches_a_kd_tree():
    rng = np.random.default_rng(5)
    a = rng.random((400, 3), dtype=np.float32)
    b = rng.random((300, 3), dtype=np.float32)
    t = 0.04
    d_ab, _ = cKDTree(b).query(a)
    d_ba, _ = cKDTree(a).query(b)
    precision, recall = (d_ab < t).mean(), (d_ba < t).mean()
    f = transsc.fscore(a, b, t)
    assert f.precision == pytest.approx(precision) and f.recall == pytest.approx(recall)
    assert f.fscore == pytest.approx(2 * precision * recall / (precision + recall))


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((10, 2), np.float32), r"a: expected .* shape \(N, 3\), got shape \(10, 2\)"),
        (np.zeros(30, np.float32), r"a: expected .* got shape \(30,\)"),
        (np.zeros((10, 3), np.int64), r"a: expected a float32 or float64 .* got dtype"),
        ([[0.0, 0.0, 0.0]] * 10, r"a: expected .* numpy array .* got a list"),
        (np.full((10, 3), np.nan, np.float32), r"a point 0 has a non-finite coordinate"),
        (np.zeros((9, 3), np.float32), r"a has 9 points but b has 10"),
    ],
)
def test_bad_arrays_raise_value_errors_naming_the_argument(bad, message):
    good = np.zeros((10, 3), np.float32)
    with pytest.raises(ValueError, match=message):
        transsc.emd(bad, good)


def test_empty_clouds_are_refused():
    empty = np.zeros((0, 3), np.float32)
    with pytest.raises(ValueError, match="a is an empty point cloud"):
        transsc.emd(empty, empty)
    with pytest.raises(ValueError, match="b is an empty point cloud"):
        transsc.chamfer(np.zeros((4, 3)), empty)


def test_bad_batches_raise_value_errors():
    a = np.zeros((2, 10, 3), np.float32)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        transsc.emd_batch(a[0], a[0])
    with pytest.raises(ValueError, match="a holds 2 clouds but b holds 1"):
        transsc.chamfer_batch(a, a[:1])
    with pytest.raises(ValueError, match="threads"):
        transsc.emd_batch(a, a, threads=0)
    bad = a.copy()
    bad[1, 4, 2] = np.inf
    with pytest.raises(ValueError, match="batch pair 1: b point 4 has a non-finite"):
        transsc.chamfer_batch(a, bad)
    with pytest.raises(ValueError, match="invalid threshold"):
        transsc.fscore(a[0], a[0], -1.0)


def test_the_package_docstring_example_runs():
    import doctest

    failures, tried = doctest.testmod(transsc)
    assert tried > 0 and failures == 0
