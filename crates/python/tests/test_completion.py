"""transsc.Completer: the shipped model, and the same bytes as `cargo xtask complete`."""

import numpy as np
import pytest

import transsc


def test_the_shipped_model_completes_a_real_partial_view(partial_view):
    completer = transsc.Completer(threads=2)
    assert completer.path.name == "transsc-cpu.safetensors"
    full = completer.complete(partial_view, seed=0)
    assert full.dtype == np.float32 and full.shape == (completer.output_points, 3)
    # Metres in the partial's frame: the completion lies around the partial, not at the
    # origin of some normalised frame.
    extent = np.ptp(partial_view, axis=0).max()
    assert np.linalg.norm(full.mean(0) - partial_view.mean(0)) < extent
    assert 0.3 * extent < np.ptp(full, axis=0).max() < 3 * extent
    # Deterministic, whatever the thread count.
    np.testing.assert_array_equal(full, transsc.Completer(threads=1).complete(partial_view))
    dense = completer.complete(partial_view, min_points=2048)
    assert len(dense) >= 2048


def test_the_completion_equals_xtask_complete_bit_for_bit(tmp_path, partial_view, xtask):
    src = tmp_path / "partial.npy"
    np.save(src, partial_view)
    out = tmp_path / "full.npy"
    xtask("complete", "--input", src, "--output", out, "--seed", 3, "--threads", 1)
    from_cli = transsc.read_cloud(out)
    from_python = transsc.Completer().complete(transsc.read_cloud(src), seed=3)
    assert from_cli.tobytes() == from_python.tobytes()


def test_bad_models_and_inputs_raise(tmp_path, partial_view):
    with pytest.raises(FileNotFoundError, match="nothing.safetensors"):
        transsc.Completer(tmp_path / "nothing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{}not a checkpoint")
    with pytest.raises(ValueError, match="junk.safetensors"):
        transsc.Completer(junk)
    completer = transsc.Completer()
    with pytest.raises(ValueError, match="points"):
        completer.complete(partial_view[:, :2])
    bad = partial_view.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        completer.complete(bad)


def test_complete_fused_equals_xtask_complete_fuse_and_keeps_the_seen_points(
    tmp_path, partial_view, xtask
):
    src = tmp_path / "partial.npy"
    np.save(src, partial_view)
    out = tmp_path / "fused.npy"
    eye = (0.1, -0.05, 0.0)
    xtask(
        "complete", "--input", src, "--output", out, "--seed", 2, "--threads", 1,
        "--fuse", "--viewpoint", ",".join(str(c) for c in eye),
    )
    partial = transsc.read_cloud(src)
    fused = transsc.Completer().complete_fused(partial, viewpoint=eye, seed=2)
    assert transsc.read_cloud(out).tobytes() == fused.points.tobytes()
    assert fused.seen_points == len(partial)
    np.testing.assert_array_equal(fused.points[: len(partial)], partial)
    assert len(fused) - len(partial) == fused.occluded_kept + fused.outside_kept
    assert fused.free_space_dropped + fused.on_surface_dropped > 0
    assert len(fused.snap_translation_m) == 3
    assert fused.outside_dropped == 0
    # The whole silhouette: as `--whole-silhouette`, the plain fusion less its outside points.
    out_whole = tmp_path / "fused-whole.npy"
    xtask(
        "complete", "--input", src, "--output", out_whole, "--seed", 2, "--threads", 1,
        "--fuse", "--viewpoint", ",".join(str(c) for c in eye), "--whole-silhouette",
    )
    whole = transsc.Completer().complete_fused(partial, viewpoint=eye, seed=2, whole_silhouette=True)
    assert transsc.read_cloud(out_whole).tobytes() == whole.points.tobytes()
    assert whole.outside_kept == 0 and whole.outside_dropped == fused.outside_kept
    assert len(whole) == len(partial) + fused.occluded_kept
    with pytest.raises(ValueError, match="viewpoint"):
        transsc.Completer().complete_fused(partial, viewpoint=(0.0, float("inf"), 0.0))
