"""read_cloud / write_cloud round trips of every format, and the geometry functions against
brute-force numpy references."""

import numpy as np
import pytest

import transsc

from conftest import ROOT


def sample(n=257, seed=0):
    rng = np.random.default_rng(seed)
    points = (rng.random((n, 3)) * [0.2, 0.1, 0.3] - 0.05).astype(np.float32)
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points, normals


@pytest.mark.parametrize("ext", ["ply", "pcd", "npy", "xyz", "txt", "pts"])
def test_points_round_trip_exactly(tmp_path, ext):
    points, _ = sample()
    path = tmp_path / f"cloud.{ext}"
    transsc.write_cloud(path, points)
    back = transsc.read_cloud(path)
    assert back.dtype == np.float32 and back.shape == points.shape
    np.testing.assert_array_equal(back, points)


@pytest.mark.parametrize("ext", ["ply", "pcd", "xyzn"])
def test_normals_round_trip(tmp_path, ext):
    points, normals = sample()
    path = tmp_path / f"cloud.{ext}"
    transsc.write_cloud(path, points, normals=normals)
    back, back_normals = transsc.read_cloud(path, normals=True)
    np.testing.assert_array_equal(back, points)
    np.testing.assert_array_equal(back_normals, normals)


def test_a_file_without_normals_reads_none(tmp_path):
    points, _ = sample()
    transsc.write_cloud(tmp_path / "c.npy", points)
    back, normals = transsc.read_cloud(tmp_path / "c.npy", normals=True)
    assert normals is None


def test_meshes_and_other_tools_files_are_read(scan_mesh):
    # A shipped PLY mesh's vertices, and the STL beside it.
    vertices = transsc.read_cloud(scan_mesh)
    stl = transsc.read_cloud(scan_mesh.with_name("collision.stl"))
    assert vertices.shape[1] == 3 and len(vertices) > 1000 and len(stl) > 100
    assert 0.05 < np.ptp(vertices, axis=0).max() < 0.5  # metres


def test_bad_files_raise_with_the_file_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.ply"):
        transsc.read_cloud(tmp_path / "missing.ply")
    bad = tmp_path / "bad.xyz"
    bad.write_text("0 0 0\n1 2\n")
    with pytest.raises(ValueError, match=r"bad.xyz.*line 2"):
        transsc.read_cloud(bad)
    with pytest.raises(ValueError, match="unknown extension"):
        transsc.read_cloud(tmp_path / "cloud.abc")
    with pytest.raises(ValueError, match=r"points: expected"):
        transsc.write_cloud(tmp_path / "c.ply", np.zeros((4, 4)))
    assert not (tmp_path / "c.ply").exists()


def brute_force_fps(points, n, start=0):
    d = np.full(len(points), np.inf)
    picked = [start]
    for _ in range(n - 1):
        d = np.minimum(d, ((points - points[picked[-1]]) ** 2).sum(1))
        picked.append(int(np.argmax(d)))  # first index on ties, as Open3D
    return np.array(picked)


def test_farthest_point_sample_equals_the_plain_loop():
    points, _ = sample(2000, seed=4)
    p64 = points.astype(np.float64)
    for start in (0, 17):
        idx = transsc.farthest_point_sample(points, 64, start_index=start, return_indices=True)
        np.testing.assert_array_equal(idx, brute_force_fps(p64, 64, start))
    picked = transsc.farthest_point_sample(points, 64)
    np.testing.assert_array_equal(picked, points[brute_force_fps(p64, 64)])
    with pytest.raises(ValueError):
        transsc.farthest_point_sample(points, 5000)


def test_voxel_down_sample_averages_each_voxel():
    points, _ = sample(3000, seed=2)
    size = 0.05
    down = transsc.voxel_down_sample(points, size)
    origin = points.min(0) - size / 2
    keys = np.floor((points.astype(np.float64) - origin) / size).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    means = np.stack([points[inverse == k].mean(0) for k in range(len(uniq))])
    assert down.shape == means.shape
    # Sorted by voxel (x, then y, then z): np.unique sorts the keys the same way.
    np.testing.assert_allclose(down, means, atol=1e-6)
    with pytest.raises(ValueError, match="voxel_size"):
        transsc.voxel_down_sample(points, 0.0)


def test_normals_of_a_plane_face_the_camera():
    rng = np.random.default_rng(9)
    plane = np.column_stack([rng.random((500, 2)), np.zeros(500)]).astype(np.float32)
    normals = transsc.estimate_normals(plane, knn=12, camera=(0.5, 0.5, -1.0), threads=2)
    np.testing.assert_allclose(normals, np.tile([0, 0, -1], (500, 1)), atol=1e-5)
    hybrid = transsc.estimate_normals(plane, knn=12, radius=0.2)
    np.testing.assert_allclose(np.abs(hybrid[:, 2]), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="neighbour count"):
        transsc.estimate_normals(plane, knn=0)
