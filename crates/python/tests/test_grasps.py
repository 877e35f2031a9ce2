"""propose_grasps and simulate_grasps: the same grasps and trials as the CLI, and errors."""

import json

import numpy as np
import pytest

import transsc


@pytest.fixture(scope="module")
def scan_cloud(scan_mesh):
    return transsc.voxel_down_sample(transsc.read_cloud(scan_mesh), 0.004)


def test_propose_grasps_equals_xtask_grasps(tmp_path, scan_cloud, xtask):
    src = tmp_path / "object.npy"
    np.save(src, scan_cloud)
    table = (0.0, 0.0, 1.0, -float(scan_cloud[:, 2].min()))
    grasps = transsc.propose_grasps(scan_cloud, table=table, top=8, samples=60, seed=1, threads=2)
    cli = json.loads(
        xtask(
            "grasps", "--input", src, "--top", 8, "--samples", 60, "--seed", 1, "--json",
            f"--table={','.join(map(str, table))}",
        )
    )
    assert len(grasps) == len(cli["grasps"]) > 0
    for i, g in enumerate(cli["grasps"]):
        np.testing.assert_array_equal(grasps.positions[i], np.float32(g["position"]))
        np.testing.assert_array_equal(grasps.quaternions[i], np.float32(g["rotation"]))
        assert grasps.widths[i] == np.float32(g["width"])
        assert grasps.scores[i] == np.float32(g["score"])
    assert grasps.rejected == cli["rejected"]
    # Best first, unit quaternions, approach from above the table.
    assert (np.diff(grasps.scores) <= 0).all()
    np.testing.assert_allclose(np.linalg.norm(grasps.quaternions, axis=1), 1.0, atol=1e-5)
    assert (grasps.approaches[:, 2] <= 1e-6).all()
    # Filled down to the table, as `grasps --fill-below`.
    filled = transsc.propose_grasps(
        scan_cloud, table=table, top=8, samples=60, seed=1, threads=2, fill_below=0.004
    )
    cli = json.loads(
        xtask(
            "grasps", "--input", src, "--top", 8, "--samples", 60, "--seed", 1, "--json",
            f"--table={','.join(map(str, table))}", "--fill-below", 0.004,
        )
    )
    assert len(filled) == len(cli["grasps"]) > 0
    for i, g in enumerate(cli["grasps"]):
        np.testing.assert_array_equal(filled.positions[i], np.float32(g["position"]))
        assert filled.scores[i] == np.float32(g["score"])


def test_gripper_plans_as_xtask_grasps_gripper(tmp_path, scan_cloud, xtask):
    src = tmp_path / "object.npy"
    np.save(src, scan_cloud)
    table = (0.0, 0.0, 1.0, -float(scan_cloud[:, 2].min()))
    grasps = transsc.propose_grasps(
        scan_cloud, table=table, top=8, samples=60, seed=1, fill_below=0.004,
        gripper="three-finger",
    )
    cli = json.loads(
        xtask(
            "grasps", "--input", src, "--top", 8, "--samples", 60, "--seed", 1, "--json",
            f"--table={','.join(map(str, table))}", "--fill-below", 0.004,
            "--gripper", "three-finger",
        )
    )
    assert len(grasps) == len(cli["grasps"]) > 0
    for i, g in enumerate(cli["grasps"]):
        np.testing.assert_array_equal(grasps.positions[i], np.float32(g["position"]))
        assert grasps.widths[i] == np.float32(g["width"])
        assert grasps.scores[i] == np.float32(g["score"])
    assert grasps.rejected == cli["rejected"]
    # Its own fingers: not the default hand's grasps.
    default = transsc.propose_grasps(
        scan_cloud, table=table, top=8, samples=60, seed=1, fill_below=0.004
    )
    assert not np.array_equal(default.scores, grasps.scores)
    with pytest.raises(ValueError, match="gripper: expected"):
        transsc.propose_grasps(scan_cloud, gripper="suction")
    with pytest.raises(ValueError, match="hand="):
        transsc.propose_grasps(scan_cloud, gripper="three-finger", hand="params.json")
    with pytest.raises(ValueError, match="mesh="):
        transsc.propose_grasps(scan_cloud, gripper="three-finger", mesh="mesh.ply")


def test_simulated_trials_equal_xtask_sim_grasp(tmp_path, scan_mesh, scan_cloud, xtask):
    grasps = transsc.propose_grasps(scan_cloud, top=3, samples=40, seed=2)
    trials = transsc.simulate_grasps(scan_mesh, grasps, seed=5, threads=2)
    assert len(trials) == len(grasps) == 3
    assert trials.passed.dtype == bool
    assert set(trials.outcomes) <= {"held", "no_contact", "slipped", "dropped", "unstable"}
    records = [
        {"position": p.tolist(), "rotation": q.tolist(), "width": float(w), "score": None}
        for p, q, w in zip(grasps.positions, grasps.quaternions, grasps.widths)
    ]
    path = tmp_path / "grasps.json"
    path.write_text(json.dumps({"grasps": records}))
    cli = json.loads(
        xtask("sim-grasp", "--mesh", scan_mesh, "--grasps", path, "--seed", 5, "--json")
    )
    assert [r["passed"] for r in cli["records"]] == trials.passed.tolist()
    # The same trials from a tuple of arrays, on one thread.
    again = transsc.simulate_grasps(
        scan_mesh, (grasps.positions, grasps.quaternions, grasps.widths), seed=5, threads=1
    )
    assert again.reports == trials.reports


def test_bad_grasp_arguments_raise(tmp_path, scan_mesh, scan_cloud):
    with pytest.raises(ValueError, match="scorer"):
        transsc.propose_grasps(scan_cloud, scorer="best")
    with pytest.raises(ValueError, match="checkpoint"):
        transsc.propose_grasps(scan_cloud, scorer="pointnetgpd")
    with pytest.raises(ValueError, match="table"):
        transsc.propose_grasps(scan_cloud, table=(0, 0, 0, 1))
    with pytest.raises(ValueError, match="fill_below= needs table="):
        transsc.propose_grasps(scan_cloud, fill_below=0.004)
    with pytest.raises(ValueError, match="step_m"):
        transsc.propose_grasps(scan_cloud, table=(0, 0, 1, 0), fill_below=-1.0)
    one = (np.zeros((1, 3)), np.float32([[2.0, 0, 0, 0]]), np.float32([0.05]))
    with pytest.raises(ValueError, match=r"quaternions\[0\].*unit"):
        transsc.simulate_grasps(scan_mesh, one)
    good = (np.zeros((1, 3)), np.float32([[1.0, 0, 0, 0]]), np.float32([0.05]))
    with pytest.raises(ValueError, match="gripper: expected one of parallel"):
        transsc.simulate_grasps(scan_mesh, good, gripper="suction")
    with pytest.raises(FileNotFoundError, match="none.ply"):
        transsc.simulate_grasps(tmp_path / "none.ply", good)
    with pytest.raises(ValueError, match="as many grasps"):
        transsc.simulate_grasps(scan_mesh, (good[0], good[1], np.float32([0.05, 0.04])))
    with pytest.raises(ValueError, match="grasps"):
        transsc.simulate_grasps(scan_mesh, "grasps.json")
    # The same scan in millimetres.
    stl = tmp_path / "mm.stl"
    _write_scaled_stl(scan_mesh.with_name("collision.stl"), stl, 1000.0)
    with pytest.raises(ValueError, match=r"m across; expected an object between"):
        transsc.simulate_grasps(stl, good)


def _write_scaled_stl(src, dst, factor):
    """A binary STL's vertices scaled by `factor` (header, normals and attributes kept)."""
    data = bytearray(src.read_bytes())
    count = int.from_bytes(data[80:84], "little")
    triangles = np.frombuffer(bytes(data[84 : 84 + 50 * count]), dtype=np.uint8).reshape(count, 50)
    vertices = triangles[:, 12:48].copy().view("<f4") * np.float32(factor)
    out = triangles.copy()
    out[:, 12:48] = vertices.view(np.uint8)
    dst.write_bytes(bytes(data[:84]) + out.tobytes())
