"""Aligning a reconstruction to a ground-truth scan whose camera is unknown.

The surface metrics need both meshes in one frame. When the reconstruction's camera (and
so its scale and placement relative to the scan) is unknown, it is aligned to the ground
truth first with a similarity transform ``x -> s R x + t``:

1. an initial guess (:func:`initial_similarity`): centroids matched, and with scale the
   root-mean-square spread about the centroid (the principal axes' overall scale) matched;
   no rotation; or a given initial transform, e.g. :func:`through_image` when both meshes
   have cameras that see the same image;
2. point-to-surface ICP (:func:`icp_align`): each step finds, for every reconstruction
   vertex, the closest point on the ground-truth *surface* (:class:`MeshQuery`) and refits
   the full similarity from the original vertices to those points in closed form
   (:func:`similarity_align`, Umeyama 1991); it stops when the mean distance changes by
   less than ``tolerance`` (1e-6 m) or after ``iterations`` steps.

**One-way or two-way pairs** (``symmetric``). The default pairs points one way only,
reconstruction -> ground-truth surface. Nothing then penalises ground truth the
reconstruction does not cover, so with scale free a reconstruction whose shape differs
(fins, a thicker or thinner side, surfaces the scan lacks) is pulled towards a smaller
copy of itself that hides inside the ground truth's surfaces: the scale shrinks. With
``symmetric=True`` every step also pairs ``n`` points sampled on the ground-truth surface
(area-weighted, seeded; ``n`` = the number of reconstruction vertices used) with their
closest points on the reconstruction's *surface* (it needs the reconstruction's faces;
the closest point is found in the reconstruction's own frame, which a similarity
transform does not change, and taken back there by its barycentric coordinates), and
ONE Umeyama fit per step maps both sets of pairs, reconstruction side to ground-truth
side, with equal weight per pair. A shrunken reconstruction then leaves ground-truth
points far from it, which pull it back out. The stopping rule uses the mean of both
directions' distances (ground-truth units).

Aligning with scale lets the alignment absorb a wrong reconstruction scale, which the
metrics then do not see; report which alignment was used next to the numbers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from icon.geometry.check import check_mesh
from icon.geometry.query import MeshQuery
from icon.metrics.surface import sample_surface
from icon.render.camera import OrthoCamera

#: ICP stops when the mean point-to-surface distance changes by less than this (metres).
ICP_TOLERANCE_M = 1e-6

#: Default maximum number of ICP steps.
ICP_ITERATIONS = 30

#: ICP fits on at most this many reconstruction vertices (a seeded random subset).
ICP_MAX_POINTS = 50_000


def _points(x: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(x, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"{name} must be a non-empty (N, 3), got {p.shape}")
    return p


@dataclasses.dataclass(frozen=True)
class SimilarityTransform:
    """``x -> scale * rotation @ x + translation``.

    Attributes:
        scale: float, > 0 (1 for a rigid transform).
        rotation: (3, 3) float64 proper rotation (det +1).
        translation: (3,) float64, the units of the points it maps (metres).
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def identity(cls) -> SimilarityTransform:
        return cls(1.0, np.eye(3), np.zeros(3))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points -> (..., 3) float64 transformed points."""
        p = np.asarray(points, dtype=np.float64)
        return self.scale * p @ self.rotation.T + self.translation

    def compose(self, first: SimilarityTransform) -> SimilarityTransform:
        """The transform that applies ``first``, then ``self``."""
        return SimilarityTransform(
            scale=self.scale * first.scale,
            rotation=self.rotation @ first.rotation,
            translation=self.scale * self.rotation @ first.translation + self.translation)

    def inverse(self) -> SimilarityTransform:
        r_inv = self.rotation.T
        return SimilarityTransform(scale=1.0 / self.scale, rotation=r_inv,
                                   translation=-(r_inv @ self.translation) / self.scale)

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m


def similarity_align(source_points: np.ndarray, target_points: np.ndarray,
                     with_scale: bool = True) -> SimilarityTransform:
    """Least-squares similarity mapping corresponding points (Umeyama 1991).

    Minimises ``sum_i |s R x_i + t - y_i|^2`` over proper rotations R (reflections are
    excluded), s > 0 (or s = 1 without scale) and t.

    Args:
        source_points: (N, 3) float x_i, any frame.
        target_points: (N, 3) float y_i, corresponding row by row.
        with_scale: fit the scale too (else rigid).

    Returns:
        The transform mapping source to target.
    """
    x = _points(source_points, "source_points")
    y = _points(target_points, "target_points")
    if x.shape != y.shape:
        raise ValueError(f"source {x.shape} and target {y.shape} must correspond row by row")
    mu_x, mu_y = x.mean(0), y.mean(0)
    xc, yc = x - mu_x, y - mu_y
    cov = yc.T @ xc / len(x)  # (3, 3) cross-covariance, target x source
    u, d, vt = np.linalg.svd(cov)
    sign = np.ones(3)
    sign[2] = 1.0 if np.linalg.det(u) * np.linalg.det(vt) >= 0 else -1.0  # no reflection
    rotation = (u * sign) @ vt
    scale = 1.0
    if with_scale:
        var_x = float((xc**2).sum(1).mean())
        if var_x <= 0:
            raise ValueError("source points are all identical; the scale is undefined")
        scale = float((d * sign).sum() / var_x)
    translation = mu_y - scale * rotation @ mu_x
    return SimilarityTransform(scale=scale, rotation=rotation, translation=translation)


def initial_similarity(source_points: np.ndarray, target_points: np.ndarray,
                       with_scale: bool = True) -> SimilarityTransform:
    """Centroid (and RMS-spread) matching, no rotation: the ICP starting guess.

    The scale is ``sqrt(trace(C_target) / trace(C_source))`` with C the points' covariance
    (the root-mean-square of the principal axes' standard deviations). The point sets
    need not correspond or have the same size.

    Args:
        source_points: (N, 3) float; target_points: (M, 3) float.
    """
    x = _points(source_points, "source_points")
    y = _points(target_points, "target_points")
    mu_x, mu_y = x.mean(0), y.mean(0)
    scale = 1.0
    if with_scale:
        var_x = float(((x - mu_x) ** 2).sum(1).mean())
        var_y = float(((y - mu_y) ** 2).sum(1).mean())
        if var_x <= 0:
            raise ValueError("source points are all identical; the scale is undefined")
        scale = float(np.sqrt(var_y / var_x))
    return SimilarityTransform(scale=scale, rotation=np.eye(3),
                               translation=mu_y - scale * mu_x)


def through_image(source_camera: OrthoCamera, target_camera: OrthoCamera
                  ) -> SimilarityTransform:
    """The similarity that carries points seen by ``source_camera`` to the points
    ``target_camera`` sees at the same image position and NDC depth:
    ``target_camera.from_ndc(source_camera.to_ndc(x))``.

    Both cameras must map into the NDC of the same image. An orthographic camera does not
    see the depth offset, so the result's offset along the viewing axis is only as good
    as the two cameras' depth conventions agree (correct it separately if needed).
    """
    s1, r1, t1 = source_camera.scale, np.asarray(source_camera.rotation), source_camera.translation
    s2, r2, t2 = target_camera.scale, np.asarray(target_camera.rotation), target_camera.translation
    rotation = r2.T @ r1
    return SimilarityTransform(scale=float(s1 / s2), rotation=rotation,
                               translation=r2.T @ (np.asarray(t1) - np.asarray(t2)) / s2)


def icp_align(rec_v: np.ndarray, gt_v: np.ndarray, gt_f: np.ndarray,
              iterations: int = ICP_ITERATIONS, with_scale: bool = True,
              init: SimilarityTransform | None = None, tolerance: float = ICP_TOLERANCE_M,
              max_points: int | None = ICP_MAX_POINTS,
              seed: int = 0, *, symmetric: bool = False,
              rec_f: np.ndarray | None = None) -> tuple[np.ndarray, SimilarityTransform]:
    """Point-to-surface ICP of a reconstruction onto a ground-truth mesh (see the module
    docstring; one-way by default, two-way with ``symmetric``).

    Args:
        rec_v: (V, 3) float reconstruction vertices, its own frame and units.
        gt_v: (W, 3) float ground-truth vertices, metres; gt_f: (F, 3) int its faces.
        iterations: maximum number of refits.
        with_scale: similarity (True) or rigid (False) alignment.
        init: starting transform (default :func:`initial_similarity` of the vertices).
        tolerance: stop when the mean closest-point distance changes by less (metres).
        max_points: fit on at most this many vertices (seeded subset; None: all). The
            result is applied to all of them. With ``symmetric``, as many ground-truth
            surface points are sampled.
        seed: seed of that subset (and of the ground-truth samples).
        symmetric: also pair ground-truth surface points with the reconstruction's
            surface, in the same fit.
        rec_f: (G, 3) int the reconstruction's faces (needed with ``symmetric``).

    Returns:
        (V, 3) float64 aligned reconstruction vertices (ground-truth frame, metres) and the
        transform from the reconstruction's frame to the ground truth's.
    """
    rec = _points(rec_v, "rec_v")
    gt_vertices, gt_faces = check_mesh(gt_v, gt_f, name="gt", allow_empty=False)
    rng = np.random.default_rng(seed)
    source = rec
    if max_points is not None and len(rec) > max_points:
        pick = rng.choice(len(rec), size=max_points, replace=False)
        source = rec[pick]
    rec_query = gt_points = None
    if symmetric:
        if rec_f is None:
            raise ValueError("symmetric ICP needs the reconstruction's faces (rec_f)")
        rec_vertices, rec_faces = check_mesh(rec, rec_f, name="reconstruction",
                                             allow_empty=False)
        rec_query = MeshQuery(rec_vertices, rec_faces)
        gt_points = sample_surface(gt_vertices, gt_faces, len(source), rng)
    transform = init if init is not None else initial_similarity(rec, gt_vertices, with_scale)
    query = MeshQuery(gt_vertices, gt_faces)
    previous = np.inf
    for _ in range(iterations):
        moved = transform.apply(source)
        closest = query.closest(moved, sign=False).points.astype(np.float64)
        distances = np.linalg.norm(moved - closest, axis=1)
        src, dst = source, closest
        if rec_query is not None:
            back = transform.inverse().apply(gt_points)  # ground truth in the rec's frame
            on_rec = rec_query.closest(back, sign=False).points.astype(np.float64)
            distances = np.concatenate(
                [distances, transform.scale * np.linalg.norm(back - on_rec, axis=1)])
            src, dst = np.concatenate([source, on_rec]), np.concatenate([closest, gt_points])
        mean = float(distances.mean())
        if abs(previous - mean) < tolerance:
            break
        previous = mean
        transform = similarity_align(src, dst, with_scale=with_scale)
    return transform.apply(rec), transform
