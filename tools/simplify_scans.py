#!/usr/bin/env python3
"""Writes the simplified YCB scans that `cargo xtask demo` runs on by default.

For each object directory of SRC (Google 16k scans: textured.obj, textured_vhacd.stl):
- `mesh.ply`: the scan decimated by quadric edge collapse (fast-simplification, the
  Fast-Quadric-Mesh-Simplification library) to about --triangles triangles, binary PLY;
- `collision.stl`: one convex hull per V-HACD piece of textured_vhacd.stl, each the hull of
  at most --hull-vertices (8) of the piece's vertices picked by farthest-point sampling,
  binary STL. Scene settling reads it as it reads textured_vhacd.stl (the grasp simulator
  decomposes the render mesh itself).

Deterministic: same inputs, same bytes. Usage:
  pip install fast-simplification==0.2.0 numpy scipy
  python3 tools/simplify_scans.py --src ../shared/data/ycb-val --out datasets/ycb-val
"""

import argparse
import pathlib
import struct
import sys

import fast_simplification
import numpy as np
from scipy.spatial import ConvexHull


def read_obj(path):
    vertices, faces = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            ids = [int(p.split("/")[0]) for p in parts[1:]]
            ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
            for k in range(1, len(ids) - 1):
                faces.append([ids[0], ids[k], ids[k + 1]])
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def read_binary_stl(path):
    data = path.read_bytes()
    (count,) = struct.unpack_from("<I", data, 80)
    if len(data) != 84 + 50 * count:
        sys.exit(f"{path}: binary STL of {count} triangles should be {84 + 50 * count} bytes")
    tris = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                         count=count, offset=84)
    return tris["v"].astype(np.float64)


def pieces(triangles):
    """The convex pieces of a V-HACD file: V-HACD writes them one after another, each a closed
    surface, so a piece ends where the triangles read so far close up (every edge in two of
    them). The pieces touch (shared vertices, even shared edges), so connectivity would fuse
    them. The same rule as the dataset crate's `closed_pieces`."""
    flat = triangles.reshape(-1, 3)
    unique, index = np.unique(flat, axis=0, return_inverse=True)
    index = index.reshape(-1, 3)
    out, start, open_edges = [], 0, set()
    for k, (a, b, c) in enumerate(index):
        for u, v in ((a, b), (b, c), (c, a)):
            open_edges ^= {(min(u, v), max(u, v))}
        if not open_edges:
            out.append(unique[np.unique(index[start:k + 1])])
            start = k + 1
    if start != len(index):
        sys.exit("the decomposition does not end with a closed piece")
    return out


def farthest_points(points, k):
    if len(points) <= k:
        return points
    chosen = [int(np.argmin(points @ np.array([1.0, 1e-3, 1e-6])))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(points - points[i], axis=1))
    return points[chosen]


def write_ply(path, vertices, faces):
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment simplified from a YCB Google 16k scan (CC BY 4.0), tools/simplify_scans.py\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = bytearray(header.encode())
    body += vertices.astype("<f4").tobytes()
    rows = np.zeros(len(faces), dtype=np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    rows["n"] = 3
    rows["i"] = faces
    body += rows.tobytes()
    path.write_bytes(bytes(body))


def write_stl(path, triangles):
    header = b"convex pieces simplified from a YCB V-HACD decomposition (CC BY 4.0)".ljust(80)
    rows = np.zeros(len(triangles), dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    e1 = triangles[:, 1] - triangles[:, 0]
    e2 = triangles[:, 2] - triangles[:, 0]
    n = np.cross(e1, e2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    rows["n"] = n
    rows["v"] = triangles
    path.write_bytes(header + struct.pack("<I", len(triangles)) + rows.tobytes())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=pathlib.Path, required=True)
    ap.add_argument("--out", type=pathlib.Path, required=True)
    ap.add_argument("--triangles", type=int, default=3000)
    ap.add_argument("--hull-vertices", type=int, default=8)
    args = ap.parse_args()
    for obj_dir in sorted(p for p in args.src.iterdir() if p.is_dir()):
        vertices, faces = read_obj(obj_dir / "textured.obj")
        reduction = 1.0 - args.triangles / len(faces)
        v, f = fast_simplification.simplify(vertices.astype(np.float32), faces.astype(np.int32),
                                            target_reduction=reduction)
        out = args.out / obj_dir.name
        out.mkdir(parents=True, exist_ok=True)
        write_ply(out / "mesh.ply", np.asarray(v), np.asarray(f))
        hulls = []
        for piece in pieces(read_binary_stl(obj_dir / "textured_vhacd.stl")):
            pts = farthest_points(piece, args.hull_vertices)
            try:
                hull = ConvexHull(pts)
            except Exception:
                continue  # a flat sliver: no volume to collide with
            hulls.append(pts[hull.simplices])
        write_stl(out / "collision.stl", np.concatenate(hulls))
        print(f"{obj_dir.name}: {len(faces)} → {len(f)} triangles, {len(hulls)} convex pieces")


if __name__ == "__main__":
    main()
