"""Small meshes the tests share (importable from every test folder: tests/ is on sys.path
through its conftest.py)."""

from __future__ import annotations

import numpy as np
import trimesh


def sphere(subdivisions: int = 3, radius: float = 0.5, centre=(0.0, 0.0, 0.0)):
    """(V, 3) float64 vertices, (F, 3) int64 faces of an icosphere, metres."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces, dtype=np.int64)


def join(*meshes):
    """One (vertices, faces) of several, faces re-indexed."""
    vs, fs, n = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def trimesh_watertight(v, f) -> bool:
    """trimesh's opinion: watertight and consistently wound."""
    m = trimesh.Trimesh(v, f, process=False)
    return bool(m.is_watertight and m.is_winding_consistent)


def bar():
    """A bar along body +X from 0 to 2 m skinned to 2 joints (heads at x = 0 and x = 1):
    vertices, faces, weights, joint names, parents, rest heads."""
    xs = np.linspace(0.0, 2.0, 5)
    vertices = np.array([[x, dy, dz] for x in xs for dy, dz in ((0, 0), (0, 0.1), (0.1, 0))])
    faces = np.array([[3 * i + a, 3 * i + b, 3 * (i + 1) + a]
                      for i in range(4) for a, b in ((0, 1), (1, 2), (2, 0))])
    weights = np.stack([vertices[:, 0] < 1.0, vertices[:, 0] >= 1.0], 1).astype(float)
    return vertices, faces, weights, ["base", "tip"], [-1, 0], np.array([[0.0, 0, 0], [1, 0, 0]])
