#!/usr/bin/env python3
"""transsc's EMD and Chamfer beside scipy's and POT's, measured side by side on one core.

    pip install ./crates/python scipy pot
    python3 tools/bench_python.py --points 2048 --repeats 7

Clouds: two independent samplings of the unit sphere's surface (the metrics crate's EMD
benchmark pair) and two uniform samplings of the unit cube. EMD: transsc.emd (auction, the
default eps = 1e-4 m, and eps = 1e-3 m) against the exact optimum by scipy's
linear_sum_assignment and by POT's network simplex (ot.emd2), each timed with the cost
matrix they need (cdist). Chamfer: transsc.chamfer against two scipy cKDTrees built and
queried both ways. Prints a markdown table of median wall times and the values, so that the
agreement is on the same page as the speed.
"""

import argparse
import os
import platform
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import ot  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from scipy.spatial.distance import cdist  # noqa: E402

import transsc  # noqa: E402


def sphere(n, rng):
    p = rng.normal(size=(n, 3))
    return (p / np.linalg.norm(p, axis=1, keepdims=True)).astype(np.float32)


def timed(f, repeats):
    times, value = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        value = f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), value


def scipy_emd(a, b):
    m = cdist(a.astype(np.float64), b.astype(np.float64))
    r, c = linear_sum_assignment(m)
    return m[r, c].mean()


def pot_emd(a, b):
    m = cdist(a.astype(np.float64), b.astype(np.float64))
    w = np.full(len(a), 1.0 / len(a))
    return ot.emd2(w, w, m, numItermax=10_000_000)


def kdtree_chamfer(a, b):
    d_ab, _ = cKDTree(b).query(a)
    d_ba, _ = cKDTree(a).query(b)
    return (d_ab**2).mean() + (d_ba**2).mean()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = args.points
    pairs = {
        "sphere": (sphere(n, rng), sphere(n, rng)),
        "cube": (rng.random((n, 3), dtype=np.float32), rng.random((n, 3), dtype=np.float32)),
    }
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numpy {np.__version__}, POT {ot.__version__}, {n} points, median of {args.repeats}")
    print()
    print("| pair | method | time (ms) | value |")
    print("|---|---|---|---|")
    for name, (a, b) in pairs.items():
        rows = [
            ("transsc.emd (eps 1e-4 m)", lambda: transsc.emd(a, b).cost),
            ("transsc.emd (eps 1e-3 m)", lambda: transsc.emd(a, b, eps=1e-3).cost),
            ("scipy linear_sum_assignment + cdist", lambda: scipy_emd(a, b)),
            ("POT ot.emd2 + cdist", lambda: pot_emd(a, b)),
            ("transsc.chamfer (CD-L2)", lambda: transsc.chamfer(a, b)),
            ("scipy cKDTree x2 (CD-L2)", lambda: kdtree_chamfer(a, b)),
        ]
        for method, f in rows:
            seconds, value = timed(f, args.repeats)
            print(f"| {name} | {method} | {seconds * 1e3:.1f} | {value:.6f} |")


if __name__ == "__main__":
    main()
