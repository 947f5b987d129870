"""The paper's normal metric: L2 error between rendered normal images.

Protocol (what ICON's official evaluator computes, made explicit; PIFuHD introduced the
metric as "the L2 error of normal images"):

1. **Views.** Yaw 0, 90, 180, 270 degrees about the body's vertical axis
   (:func:`icon.render.camera.yaw_view`: 0 = front, 90 = the subject's left side), at
   512 x 512 pixels, orthographic. ONE camera per view, fitted to the *ground-truth* mesh
   (``OrthoCamera.fit(gt_v, rotation=yaw_view(yaw), image_size=512)``: bounding box
   centred, 10 % margin) and used for both meshes, so a misplaced or mis-scaled
   reconstruction is penalised. Both meshes must already be in the ground truth's frame
   (see :mod:`icon.metrics.align`).
2. **Normals.** Smooth normals (barycentric interpolation of area-weighted vertex
   normals), unit length, in each view's camera frame, by ray casting
   (:class:`icon.render.raycast.RayCaster`), in float (not 8-bit).
3. **Background.** A pixel no surface covers gets the normal :data:`BACKGROUND_NORMAL`
   = -(1, 1, 1)/sqrt(3). That is what the official code ends up with: it renders
   ``(n + 1)/2`` colours on a black background, decodes them back with ``2 c - 1``
   (black -> (-1, -1, -1)) and renormalises every pixel to unit length. So pixels that
   are background in both images contribute 0, and a pixel covered by only one mesh
   contributes ``|n - BACKGROUND_NORMAL|^2``, in [0, 4].
4. **Error.** Per pixel ``e = |n_gt - n_rec|^2`` (squared Euclidean distance between the
   unit normal vectors; equal to ``4 |c_gt - c_rec|^2`` for colours ``c = (n + 1)/2``).
   Per view: the mean of ``e`` over ALL pixels of the image. The metric: the mean over
   the views. For four views this is exactly the official
   ``((c_src - c_tgt)**2).sum(channel).mean() * 4.0`` over the 4-view image grid.

Why this and not, say, a mean of ``|c_gt - c_rec|`` over the union of the masks: it
reproduces the numbers the paper's tables were computed with (the paper calls the metric
"L2"; the code averages the squared distance). Because the mean runs over the whole
image, the value depends on the framing (the fraction of the image the body covers;
fixed here by fitting the camera to the ground truth with a 10 % margin). A
framing-free companion, the mean of ``e`` over the union of the two masks, is reported
as :attr:`NormalMetrics.masked`; per view ``error = masked * union_pixels / all_pixels``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from icon.geometry.check import check_mesh
from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import RayCaster, RenderMaps

#: The evaluation views: camera yaw about the body's vertical axis, degrees.
METRIC_VIEWS_DEG: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)

#: The evaluation image size (pixels, square).
METRIC_IMAGE_SIZE = 512

#: The normal a background pixel counts as (see the module docstring, step 3).
BACKGROUND_NORMAL = -np.ones(3) / math.sqrt(3.0)

#: The rendered side: each view is its own camera, seen from the front.
_SIDE = "front"


@dataclasses.dataclass(frozen=True)
class NormalMetrics:
    """Normal-image errors of one reconstruction (dimensionless, in [0, 4]).

    Attributes:
        error: the paper's metric, mean of :attr:`per_view`.
        per_view: per view, mean over all pixels of ``|n_gt - n_rec|^2``.
        masked: mean of :attr:`masked_per_view`.
        masked_per_view: per view, the same mean over the union of the two masks only.
        views: the views' yaw, degrees, in the order of the per-view values.
    """

    error: float
    per_view: tuple[float, ...]
    masked: float
    masked_per_view: tuple[float, ...]
    views: tuple[float, ...]


def metric_cameras(gt_v: np.ndarray, views: tuple[float, ...] = METRIC_VIEWS_DEG,
                   size: int = METRIC_IMAGE_SIZE) -> list[OrthoCamera]:
    """One camera per view, fitted to the ground truth's vertices (V, 3) metres, body frame."""
    gt = np.asarray(gt_v, dtype=np.float64)
    return [OrthoCamera.fit(gt, rotation=yaw_view(math.radians(yaw)), image_size=size)
            for yaw in views]


def normals_with_background(maps: RenderMaps) -> np.ndarray:
    """(H, W, 3) float64 camera-frame unit normals, :data:`BACKGROUND_NORMAL` off the mask."""
    n = maps.normal.astype(np.float64)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return np.where(maps.mask[..., None], n, BACKGROUND_NORMAL)


def pixel_errors(gt: RenderMaps, rec: RenderMaps) -> np.ndarray:
    """(H, W) float64 per-pixel ``|n_gt - n_rec|^2`` of two maps of one camera."""
    if gt.mask.shape != rec.mask.shape:
        raise ValueError(f"maps differ in size: {gt.mask.shape} vs {rec.mask.shape}")
    diff = normals_with_background(gt) - normals_with_background(rec)
    return (diff**2).sum(-1)


def normal_metrics(gt_v: np.ndarray, gt_f: np.ndarray, rec_v: np.ndarray, rec_f: np.ndarray,
                   views: tuple[float, ...] = METRIC_VIEWS_DEG,
                   size: int = METRIC_IMAGE_SIZE) -> NormalMetrics:
    """The normal metric and its per-view values (protocol in the module docstring).

    Args:
        gt_v, rec_v: (V, 3) float vertices, metres, the ground truth's body frame (Z up).
        gt_f, rec_f: (F, 3) int faces, counter-clockwise = outward.
        views: camera yaws, degrees.
        size: image size, pixels.
    """
    gt_v, gt_f = check_mesh(gt_v, gt_f, name="gt", allow_empty=False)
    rec_v, rec_f = check_mesh(rec_v, rec_f, name="reconstruction", allow_empty=False)
    views = tuple(float(v) for v in views)
    if not views:
        raise ValueError("at least one view is needed")
    gt_caster = RayCaster(gt_v, gt_f, size=size)
    rec_caster = RayCaster(rec_v, rec_f, size=size)
    per_view, masked = [], []
    for camera in metric_cameras(gt_v, views, size):
        gt_maps = gt_caster.render(_SIDE, camera)
        rec_maps = rec_caster.render(_SIDE, camera)
        err = pixel_errors(gt_maps, rec_maps)
        union = gt_maps.mask | rec_maps.mask
        per_view.append(float(err.mean()))
        masked.append(float(err[union].mean()) if union.any() else 0.0)
    return NormalMetrics(error=float(np.mean(per_view)), per_view=tuple(per_view),
                         masked=float(np.mean(masked)), masked_per_view=tuple(masked),
                         views=views)


def normal_error(gt_v: np.ndarray, gt_f: np.ndarray, rec_v: np.ndarray, rec_f: np.ndarray,
                 views: tuple[float, ...] = METRIC_VIEWS_DEG,
                 size: int = METRIC_IMAGE_SIZE) -> float:
    """The paper's normal metric, :attr:`NormalMetrics.error` of :func:`normal_metrics`."""
    return normal_metrics(gt_v, gt_f, rec_v, rec_f, views, size).error
