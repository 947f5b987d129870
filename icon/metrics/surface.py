"""Surface reconstruction metrics: point-to-surface (P2S) and Chamfer distance, in cm.

Protocol (ICON, Sec. 4, following PIFu / PIFuHD; the official evaluator samples points
with pytorch3d and measures exact point-to-triangle distances):

- Meshes are in **metres**, in one common frame (the ground truth's; align first with
  :mod:`icon.metrics.align` when the reconstruction's camera is unknown). Results are in
  **centimetres** (:data:`CM_PER_M`).
- ``n`` points (default :data:`DEFAULT_SAMPLES` = 20 000) are drawn uniformly on a surface
  (area-weighted triangle choice, then uniform barycentric coordinates) and their exact
  unsigned distance to the *other* triangle mesh (not to its vertices or its samples) is
  taken with :class:`icon.geometry.query.MeshQuery`.
- **P2S** = mean distance from points sampled on the ground-truth surface to the
  reconstructed surface (a reconstruction that misses a part of the body is penalised; one
  with extra surface is not).
- **Chamfer** = "bi-directional point-to-surface": the average of the two directed means,
  ``(P2S(gt -> rec) + P2S(rec -> gt)) / 2``, with the same ``n`` on both surfaces.
- Both surfaces are sampled from a fresh ``numpy.random.default_rng(seed)`` each, with
  the same seed, so swapping the arguments of :func:`chamfer_cm` gives exactly the same
  number and P2S equals the gt -> rec half of the Chamfer distance.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from icon.geometry.check import check_mesh
from icon.geometry.query import MeshQuery

#: Mesh units are metres; the metrics are reported in centimetres.
CM_PER_M = 100.0

#: Points sampled on each surface (our choice; ICON's evaluator function defaults to 1 000,
#: whose sampling noise is about 4.5x larger).
DEFAULT_SAMPLES = 20_000

#: Default sampling seed.
DEFAULT_SEED = 0


class HasMesh(Protocol):
    """Anything with ``vertices`` (V, 3) and ``faces`` (F, 3), e.g. a ``trimesh.Trimesh``."""

    vertices: np.ndarray
    faces: np.ndarray


MeshLike = tuple[np.ndarray, np.ndarray] | HasMesh


def mesh_arrays(mesh: MeshLike) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of a ``(vertices, faces)`` pair or an object with those attributes."""
    if isinstance(mesh, tuple):
        vertices, faces = mesh
    else:
        vertices, faces = mesh.vertices, mesh.faces
    return check_mesh(vertices, faces, allow_empty=False)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 triangle areas (units of the vertices, squared)."""
    v, f = check_mesh(vertices, faces, allow_empty=False)
    tri = v[f]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Points uniformly distributed over a mesh's surface (area-weighted).

    A triangle is chosen with probability proportional to its area, then a point uniform
    in it: ``p = (1 - sqrt(u)) a + sqrt(u) (1 - w) b + sqrt(u) w c`` with u, w ~ U[0, 1).
    Zero-area triangles are never chosen.

    Args:
        vertices: (V, 3) float, any frame and units.
        faces: (F, 3) int.
        n: number of points.
        rng: the random generator (draws 3 n uniforms: triangle choice, then u, w).

    Returns:
        (n, 3) float64 points in the frame and units of ``vertices``.
    """
    v, f = check_mesh(vertices, faces, allow_empty=False)
    if n < 1:
        raise ValueError(f"n must be positive, got {n}")
    cdf = np.cumsum(face_areas(v, f))
    total = cdf[-1]
    if not total > 0.0:
        raise ValueError("the mesh has zero surface area")
    face = np.searchsorted(cdf, rng.random(n) * total, side="right")
    face = np.minimum(face, len(f) - 1)  # guards the rounding of the last cumulative sum
    u, w = rng.random((2, n))
    su = np.sqrt(u)
    bary = np.stack([1.0 - su, su * (1.0 - w), su * w], axis=1)  # (n, 3)
    return np.einsum("nk,nkc->nc", bary, v[f[face]])


def point_to_surface(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                     query: MeshQuery | None = None) -> np.ndarray:
    """Unsigned distance from each point to the closest point of a triangle mesh.

    Args:
        points: (N, 3) float, the mesh's frame and units.
        vertices: (V, 3) float; faces: (F, 3) int (ignored if ``query`` is given).
        query: a prebuilt :class:`MeshQuery` of the same mesh, to reuse its scene.

    Returns:
        (N,) float64 distances, units of the mesh (open3d computes in float32: ~1e-7 m).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {pts.shape}")
    if query is None:
        query = MeshQuery(*check_mesh(vertices, faces, allow_empty=False))
    closest = query.closest(pts, sign=False).points.astype(np.float64)
    return np.linalg.norm(pts - closest, axis=1)


def _directed_cm(source: tuple[np.ndarray, np.ndarray], target: tuple[np.ndarray, np.ndarray],
                 n: int, seed: int) -> float:
    """Mean distance (cm) from ``n`` points sampled on ``source`` (seed) to ``target``."""
    points = sample_surface(*source, n, np.random.default_rng(seed))
    return float(point_to_surface(points, *target).mean() * CM_PER_M)


def p2s_cm(gt_v: np.ndarray, gt_f: np.ndarray, rec_v: np.ndarray, rec_f: np.ndarray,
           n: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED) -> float:
    """Point-to-surface distance: mean distance, cm, from gt surface samples to the rec surface.

    Args:
        gt_v, rec_v: (V, 3) float vertices, metres, one common frame.
        gt_f, rec_f: (F, 3) int faces.
        n: points sampled on the ground-truth surface.
        seed: sampling seed (``numpy.random.default_rng(seed)``).
    """
    gt = check_mesh(gt_v, gt_f, name="gt", allow_empty=False)
    rec = check_mesh(rec_v, rec_f, name="reconstruction", allow_empty=False)
    return _directed_cm(gt, rec, n, seed)


def chamfer_cm(gt_v: np.ndarray, gt_f: np.ndarray, rec_v: np.ndarray, rec_f: np.ndarray,
               n: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED) -> float:
    """Chamfer distance as in ICON / PIFu: bi-directional point-to-surface, cm.

    ``(P2S(gt -> rec) + P2S(rec -> gt)) / 2`` with ``n`` points on each surface, each drawn
    from ``default_rng(seed)``; symmetric in its two meshes exactly. Arguments as
    :func:`p2s_cm`.
    """
    gt = check_mesh(gt_v, gt_f, name="gt", allow_empty=False)
    rec = check_mesh(rec_v, rec_f, name="reconstruction", allow_empty=False)
    return 0.5 * (_directed_cm(gt, rec, n, seed) + _directed_cm(rec, gt, n, seed))


@dataclasses.dataclass(frozen=True)
class SurfaceMetrics:
    """The paper's surface metrics of one reconstruction, centimetres.

    Attributes:
        chamfer_cm: bi-directional point-to-surface, ``(p2s_cm + rec_to_gt_cm) / 2``.
        p2s_cm: mean distance from ground-truth surface samples to the reconstruction.
        rec_to_gt_cm: mean distance from reconstruction surface samples to the ground truth.
    """

    chamfer_cm: float
    p2s_cm: float
    rec_to_gt_cm: float


def surface_metrics(gt: MeshLike, rec: MeshLike, n: int = DEFAULT_SAMPLES,
                    seed: int = DEFAULT_SEED) -> SurfaceMetrics:
    """Chamfer and P2S of a reconstruction (each direction computed once).

    Args:
        gt, rec: ``(vertices (V, 3), faces (F, 3))`` pairs or mesh objects, metres, one
            common frame.
        n: points sampled on each surface.
        seed: sampling seed, the same for both surfaces (see the module docstring).
    """
    gt_m, rec_m = mesh_arrays(gt), mesh_arrays(rec)
    p2s = _directed_cm(gt_m, rec_m, n, seed)
    back = _directed_cm(rec_m, gt_m, n, seed)
    return SurfaceMetrics(chamfer_cm=0.5 * (p2s + back), p2s_cm=p2s, rec_to_gt_cm=back)
