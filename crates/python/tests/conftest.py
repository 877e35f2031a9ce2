"""Shared fixtures: the repository, the xtask binary the Rust tests built, small real scans."""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import transsc

ROOT = Path(__file__).resolve().parents[3]
SCANS = ROOT / "datasets" / "ycb-val"


def xtask_binary():
    """`cargo xtask`'s binary: $TRANSSC_XTASK, else the one `cargo test` or `cargo build`
    left in target/ (debug first, as CI builds it)."""
    env = os.environ.get("TRANSSC_XTASK")
    if env:
        return Path(env)
    for profile in ("debug", "release"):
        p = ROOT / "target" / profile / "xtask"
        if p.exists():
            return p
    return None


@pytest.fixture(scope="session")
def xtask():
    """A callable running xtask with arguments, returning its stdout; the test is skipped
    when no binary was built, except under CI, where it fails."""
    binary = xtask_binary()
    if binary is None:
        if os.environ.get("CI"):
            pytest.fail("no xtask binary in target/: run `cargo build -p xtask` first")
        pytest.skip("no xtask binary in target/ (cargo build -p xtask)")

    def run(*args):
        done = subprocess.run(
            [str(binary), *map(str, args)], cwd=ROOT, capture_output=True, text=True
        )
        assert done.returncode == 0, f"xtask {' '.join(map(str, args))}: {done.stderr}"
        return done.stdout

    return run


@pytest.fixture(scope="session")
def scan_mesh():
    """A shipped, simplified real scan (YCB 022 windex bottle, metres, origin at the base)."""
    return SCANS / "022_windex_bottle" / "mesh.ply"


@pytest.fixture(scope="session")
def partial_view(scan_mesh):
    """The scan's vertices on one side of a vertical plane through its centroid: a crude
    single view of a real object, (N, 3) float32."""
    points = transsc.read_cloud(scan_mesh)
    side = (points - points.mean(axis=0)) @ np.float32([1.0, 0.3, 0.0]) > 0
    return points[side]
