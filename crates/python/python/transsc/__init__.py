"""transsc: shape completion, point-cloud metrics and grasp planning from transsc-rs, on the CPU.

Numpy in, numpy out: every cloud is a float32 or float64 array of shape ``(N, 3)`` in metres
(``(B, N, 3)`` for the ``*_batch`` forms), C-ordered or not; anything else raises a
``ValueError`` naming the argument. Results are float32 points and float64 metrics. The GIL is
released while the Rust code runs; ``threads=`` (default: every core) sets the worker count
where the work is parallel, and never changes a result.

>>> import numpy as np, transsc
>>> a = np.random.default_rng(0).random((2048, 3), dtype=np.float32)
>>> cost, assignment, gap = transsc.emd(a, a + np.float32([0.002, 0, 0]))
>>> cost - gap <= 0.002 + 1e-6 and cost >= 0.002 - 1e-6   # a shift's EMD is its length
True

The PyTorch losses are in :mod:`transsc.torch` (``pip install torch`` first).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import NamedTuple, Optional, Sequence, Union

import numpy as np

from . import _core

__version__ = _core.__version__

PathLike = Union[str, "os.PathLike[str]"]

__all__ = [
    "EmdResult",
    "FScore",
    "Grasps",
    "Trials",
    "Completer",
    "FusedCompletion",
    "emd",
    "emd_batch",
    "chamfer",
    "chamfer_batch",
    "fscore",
    "fscore_batch",
    "read_cloud",
    "write_cloud",
    "farthest_point_sample",
    "voxel_down_sample",
    "estimate_normals",
    "propose_grasps",
    "simulate_grasps",
    "shipped_model",
]


class EmdResult(NamedTuple):
    """An auction EMD: ``cost`` (mean matched distance, m), ``assignment`` (``a[i]`` is matched
    to ``b[assignment[i]]``, a permutation) and ``gap_bound``, a proof that the optimal cost lies
    in ``[cost - gap_bound, cost]``."""

    cost: Union[float, np.ndarray]
    assignment: np.ndarray
    gap_bound: Union[float, np.ndarray]


class FScore(NamedTuple):
    """F-score of a prediction at a distance threshold, with its precision and recall."""

    fscore: Union[float, np.ndarray]
    precision: Union[float, np.ndarray]
    recall: Union[float, np.ndarray]


def emd(a, b, eps: Optional[float] = None) -> EmdResult:
    """Earth Mover's Distance of two clouds of equal size by an ε-scaling auction: a true
    bijection whose mean distance is within ``eps`` metres of the optimum (default 1e-4 m,
    raised only where f32 cannot resolve it), proven by the returned ``gap_bound``."""
    return EmdResult(*_core.emd(a, b, eps))


def emd_batch(a, b, eps: Optional[float] = None, threads: Optional[int] = None) -> EmdResult:
    """:func:`emd` of each pair of two ``(B, N, 3)`` batches: costs ``(B,)``, assignments
    ``(B, N)``, gap bounds ``(B,)``; pairs run in parallel."""
    return EmdResult(*_core.emd_batch(a, b, eps, threads))


def chamfer(a, b, convention: str = "l2") -> float:
    """Chamfer distance: ``"l2"`` is TransSC's and MSN's CD (the sum of both directions' mean
    squared nearest distances, m²), ``"l1"`` PCN's and PoinTr's (the average of both
    directions' mean nearest distances, m). Sizes may differ."""
    return _core.chamfer(a, b, convention)


def chamfer_batch(a, b, convention: str = "l2", threads: Optional[int] = None) -> np.ndarray:
    """:func:`chamfer` of each pair of a ``(B, N, 3)`` and a ``(B, M, 3)`` batch: ``(B,)``."""
    return _core.chamfer_batch(a, b, convention, threads)


def fscore(a, b, threshold: float) -> FScore:
    """F-score of the prediction ``a`` against the ground truth ``b`` at ``threshold`` metres:
    precision is the fraction of ``a`` within the threshold of ``b``, recall the reverse."""
    return FScore(*_core.fscore(a, b, threshold))


def fscore_batch(a, b, threshold: float, threads: Optional[int] = None) -> FScore:
    """:func:`fscore` of each pair of two batches: three ``(B,)`` arrays."""
    return FScore(*_core.fscore_batch(a, b, threshold, threads))


def read_cloud(path: PathLike, normals: bool = False):
    """The points of a cloud file (``.ply .pcd .npy .xyz .xyzn .xyzrgb .txt .pts .obj .stl``),
    ``(N, 3)`` float32; with ``normals=True`` a pair ``(points, normals or None)``. Points with
    a NaN or infinite coordinate are dropped (as Open3D does)."""
    return _core.read_cloud(os.fspath(path), normals)


def write_cloud(path: PathLike, points, normals=None) -> None:
    """Writes ``points`` (and ``normals``) in the format of the extension (``.ply`` and ``.pcd``
    binary, ``.npy``, ``.xyz``/``.xyzn``, ``.pts``), replacing the file atomically."""
    _core.write_cloud(os.fspath(path), points, normals)


def farthest_point_sample(points, n: int, start_index: int = 0, return_indices: bool = False):
    """Exact farthest-point sampling of ``n`` points from ``start_index`` (Open3D's rule): the
    ``(n, 3)`` points in selection order, or their int64 indices."""
    return _core.farthest_point_sample(points, n, start_index, return_indices)


def voxel_down_sample(points, voxel_size: float) -> np.ndarray:
    """The centroid of the points in each cube of ``voxel_size`` metres (Open3D's grid)."""
    return _core.voxel_down_sample(points, voxel_size)


def estimate_normals(
    points,
    knn: int = 30,
    radius: Optional[float] = None,
    camera: Optional[Sequence[float]] = None,
    threads: Optional[int] = None,
) -> np.ndarray:
    """Unit normals ``(N, 3)`` by PCA of the ``knn`` nearest neighbours (within ``radius``
    metres when given, Open3D's hybrid search), turned towards ``camera`` when given."""
    cam = None if camera is None else tuple(float(c) for c in camera)
    return _core.estimate_normals(points, knn, radius, cam, threads)


def shipped_model() -> Path:
    """The completion model this package ships (``models/transsc-cpu.safetensors``)."""
    return Path(__file__).with_name("transsc-cpu.safetensors")


class Completer:
    """A trained completion model: ``Completer()`` loads the shipped one, ``Completer(path)``
    a checkpoint of ``cargo xtask train`` or ``export-model``. Partial views in metres go in,
    completions in metres in the same frame come out, normalised as the model was trained."""

    def __init__(self, path: Optional[PathLike] = None, threads: int = 1):
        model = shipped_model() if path is None else Path(path)
        self._inner = _core.Completer(os.fspath(model), threads)

    def complete(self, points, seed: int = 0, min_points: Optional[int] = None) -> np.ndarray:
        """The completion of one object's partial view ``(N, 3)``: ``output_points`` points
        (or, with ``min_points``, completions with seeds ``seed, seed + 1, ...`` until at
        least that many). The same cloud and seed give the same bytes."""
        return self._inner.complete(points, seed, min_points)

    def complete_fused(
        self, points, viewpoint=(0.0, 0.0, 0.0), seed: int = 0, whole_silhouette: bool = False
    ) -> "FusedCompletion":
        """The single-view job, as ``cargo xtask complete --fuse``: the completion (as dense as
        ``points``) snapped onto the seen points and fused with them by what a camera at
        ``viewpoint`` (metres, the cloud's frame; the origin for a camera-frame cloud) could
        see. The seen points stay as measured and come first; a completion point is dropped
        when it lies in front of the seen surface on its ray (space the camera saw through)
        or within 1 cm of it. ``whole_silhouette=True`` (``--whole-silhouette``): the object
        stood alone and wholly inside the image, so completion points outside the seen
        silhouette are dropped too."""
        cloud, info = self._inner.complete_fused(
            points, tuple(float(c) for c in viewpoint), seed, bool(whole_silhouette)
        )
        return FusedCompletion(points=cloud, **info)

    @property
    def input_points(self) -> int:
        """Points the network takes (the partial is resampled to this many)."""
        return self._inner.input_points

    @property
    def output_points(self) -> int:
        """Points the network outputs per completion."""
        return self._inner.output_points

    @property
    def path(self) -> Path:
        """The checkpoint file."""
        return Path(self._inner.path)

    def __repr__(self) -> str:
        return repr(self._inner)


@dataclasses.dataclass
class FusedCompletion:
    """What ``Completer.complete_fused`` gives: ``points`` ``(N, 3)`` metres, the first
    ``seen_points`` of them the partial as given; how many completion points were kept behind
    the seen surface (``occluded_kept``) or outside its silhouette (``outside_kept``), and
    dropped in seen free space (``free_space_dropped``), outside a whole silhouette
    (``outside_dropped``) or on the seen surface (``on_surface_dropped``); and the shift that snapped the completion onto the seen points
    (``snap_translation_m``)."""

    points: np.ndarray
    seen_points: int
    occluded_kept: int
    outside_kept: int
    outside_dropped: int
    free_space_dropped: int
    on_surface_dropped: int
    snap_translation_m: tuple

    def __len__(self) -> int:
        return len(self.points)


@dataclasses.dataclass
class Grasps:
    """Ranked parallel-jaw grasps, best first, GPG's convention: ``positions`` ``(K, 3)`` the
    palm centre between the finger bases, ``quaternions`` ``(K, 4)`` the hand frame as
    ``(w, x, y, z)`` (its x axis the approach, y the closing direction), ``widths`` ``(K,)`` the
    opening; metres, the cloud's frame. ``scores`` ``(K,)`` (NaN when unscored), ``rejected``
    the candidates each GPG filter removed, ``candidates`` how many were tried, ``kept`` how
    many passed before ``top``."""

    positions: np.ndarray
    quaternions: np.ndarray
    widths: np.ndarray
    scores: np.ndarray
    rejected: dict
    candidates: int
    kept: int

    def __len__(self) -> int:
        return len(self.widths)

    @property
    def approaches(self) -> np.ndarray:
        """Unit approach directions ``(K, 3)`` (the hand's x axis)."""
        return _rotate(self.quaternions, np.array([1.0, 0.0, 0.0], dtype=np.float32))

    @property
    def closings(self) -> np.ndarray:
        """Unit closing directions ``(K, 3)`` (the hand's y axis)."""
        return _rotate(self.quaternions, np.array([0.0, 1.0, 0.0], dtype=np.float32))


def _rotate(quaternions: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = (quaternions[:, i : i + 1] for i in range(4))
    u = np.concatenate([x, y, z], axis=1)
    t = 2.0 * np.cross(u, v)
    return (v + w * t + np.cross(u, t)).astype(np.float32)


def propose_grasps(
    points,
    table: Optional[Sequence[float]] = None,
    top: Optional[int] = 10,
    scorer: str = "analytic",
    *,
    approach_cone: Optional[float] = None,
    mesh: Optional[PathLike] = None,
    checkpoint: Optional[PathLike] = None,
    hand: Optional[PathLike] = None,
    viewpoint: Optional[Sequence[float]] = None,
    samples: int = 100,
    seed: int = 0,
    threads: Optional[int] = None,
    fill_below: Optional[float] = None,
    gripper: Optional[str] = None,
) -> Grasps:
    """GPG grasps on one object's cloud ``(N, 3)``, ranked best first, the ``top`` best kept
    (``None``: all), as ``cargo xtask grasps`` plans them.

    ``table``: the plane ``(A, B, C, D)`` with ``A x + B y + C z + D = 0`` the object stands on,
    its normal pointing to the free side; GPG then keeps the hand above it and approaches
    within ``approach_cone`` radians of its normal. ``scorer``: ``"analytic"`` (force closure,
    Ferrari-Canny and geometry from contacts on the cloud, or on ``mesh``), ``"pointnetgpd"``
    (a trained classifier at ``checkpoint``) or ``"none"``. ``hand``: a PointNetGPD
    ``params.json`` (default Robotiq 2F-85). ``viewpoint``: the camera position for a
    single-view cloud (normals turned towards it); without it normals point away from the
    centroid, right for complete clouds. ``fill_below`` (with ``table``): plan and score on the
    cloud filled down to the table, a column of points under each point this many metres
    apart (0.004 in the experiments), since no camera above the table sees under an object.
    ``gripper``: ``"parallel"``, ``"three-finger"`` or ``"barrett"`` plans for that shipped
    gripper as the experiments do (``cargo xtask grasps --gripper``): its open fingers' boxes
    instead of ``hand``, the height every finger needs of the object, and the analytic score
    reading each finger's contact where that finger is; not with ``hand`` or ``mesh``."""
    fs = lambda p: None if p is None else os.fspath(p)  # noqa: E731
    out = _core.propose_grasps(
        points,
        table=None if table is None else tuple(float(c) for c in table),
        approach_cone=approach_cone,
        top=top,
        scorer=scorer,
        mesh=fs(mesh),
        checkpoint=fs(checkpoint),
        hand=fs(hand),
        viewpoint=None if viewpoint is None else tuple(float(c) for c in viewpoint),
        samples=samples,
        seed=seed,
        threads=threads,
        fill_below=fill_below,
        gripper=gripper,
    )
    return Grasps(**out)


@dataclasses.dataclass
class Trials:
    """Simulated trials, one per grasp in order: ``passed`` ``(K,)`` bool, ``outcomes`` the
    end of each (``"held"``, ``"no_contact"``, ``"slipped"``, ``"dropped"``, ``"unstable"``),
    and ``reports`` every measured quantity per trial (slip, lift, contacts, ...)."""

    passed: np.ndarray
    outcomes: list
    reports: list

    def __len__(self) -> int:
        return len(self.reports)

    @property
    def success_rate(self) -> float:
        """Fraction of trials passed (NaN for none)."""
        return float(self.passed.mean()) if len(self.passed) else float("nan")


def simulate_grasps(
    mesh_path: PathLike,
    grasps,
    gripper: str = "parallel",
    seed: int = 0,
    threads: Optional[int] = None,
) -> Trials:
    """One rapier trial per grasp (approach, close, lift, shake, hold) of ``gripper``
    (``"parallel"``, ``"three-finger"`` or ``"barrett"``) on the object mesh at ``mesh_path``
    (metres, the grasps' frame, standing on a table under its lowest point). ``grasps``: a
    :class:`Grasps`, or a tuple ``(positions, quaternions, widths)`` in its convention. Trial
    ``i`` is shaken with a seed drawn from ``seed`` and ``i``: the same call gives the same
    trials whatever ``threads`` is."""
    if isinstance(grasps, Grasps):
        positions, quaternions, widths = grasps.positions, grasps.quaternions, grasps.widths
    else:
        try:
            positions, quaternions, widths = grasps
        except (TypeError, ValueError):
            raise ValueError(
                "grasps: expected a transsc.Grasps or a tuple (positions, quaternions, widths)"
            ) from None
    text = _core.simulate_grasps(
        os.fspath(mesh_path), positions, quaternions, widths, gripper, seed, threads
    )
    reports = json.loads(text)
    return Trials(
        passed=np.array([r["passed"] for r in reports], dtype=bool),
        outcomes=[r["outcome"] for r in reports],
        reports=reports,
    )
