"""One frame's refinement with the normal networks, on arrays: what the ``refine`` stage
and the ``frame`` benchmark share.

:func:`refine_with_networks` binds the person image and mask (resized to the loop's
resolution) into a predictor that feeds G_front / G_back the current body's
differentiable normal maps, runs :func:`icon.refine.loop.refine_body`, then ray-casts the
refined body's normal maps at the image's own resolution and predicts the FINAL clothed
normals there (what the implicit reconstruction reads).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
import torch

from icon.image import resize_square
from icon.normals.predict import load_normals, predict_from_body, predict_normals_torch
from icon.refine.loop import RefineResult, RefineSettings, refine_body

#: a resized mask pixel counts as person at or above this coverage
MASK_CUT = 0.5


def network_inputs(rgb: np.ndarray, mask: np.ndarray, size: int
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """(1, 3, size, size) float32 RGB in [0, 1] and (1, 1, size, size) float32 {0, 1} mask
    from (S, S, 3) uint8 RGB and an (S, S) bool mask."""
    small = resize_square(rgb, size).astype(np.float32) / 255.0
    m = resize_square(mask.astype(np.float32), size) >= MASK_CUT
    t_rgb = torch.from_numpy(np.ascontiguousarray(np.moveaxis(small, -1, 0)))[None]
    return t_rgb, torch.from_numpy(m.astype(np.float32))[None, None]


@functools.lru_cache(maxsize=2)
def _packaged(variant: str):
    """The packaged normal networks of ``variant``, loaded once per process."""
    return load_normals(variant=variant)


@dataclasses.dataclass
class FrameRefinement:
    """What :func:`refine_with_networks` returns.

    Attributes:
        result: the loop's :class:`~icon.refine.loop.RefineResult` (refined params, history).
        vertices: (V, 3) float64 refined body, body frame, metres.
        cloth_front, cloth_back: (S, S, 3) float32 final clothed normal maps (front camera
            frame, zeros off the mask) at the image's resolution.
        seconds: {"loop": ..., "final_normals": ...}.
    """

    result: RefineResult
    vertices: np.ndarray
    cloth_front: np.ndarray
    cloth_back: np.ndarray
    seconds: dict[str, float]


def refine_with_networks(body, params, camera, rgb: np.ndarray, mask: np.ndarray, net,
                         settings: RefineSettings, loop_net=None) -> FrameRefinement:
    """Refine ``params`` against the clothed normals that ``net`` (a
    :class:`icon.normals.model.NormalPair`) predicts from ``rgb`` (S, S, 3) uint8 and
    ``mask`` (S, S) bool; ``camera`` maps the body to the image (see the module docstring).
    ``settings.iterations`` counts loop steps; with ``optimize=()`` nothing moves (the
    no-loop variant: the normals are predicted once, from the given body).

    ``loop_net``: the pair whose predictions are the loop's targets; None: as
    ``settings.loop_normals`` says (``net`` for "prior", the packaged image-only pair for
    "noprior"). A pair without the body input (``use_body`` False) predicts once: its
    targets do not depend on the body, so they pull the body towards what the image shows
    instead of towards the body's own normals. ``net`` still predicts the final normals."""
    t0 = time.perf_counter()
    loop_rgb, loop_mask = network_inputs(rgb, mask, int(settings.size))
    if loop_net is None:
        loop_net = net if settings.loop_normals == "prior" else _packaged(settings.loop_normals)
    if loop_net.use_body:
        def predict(body_front: torch.Tensor, body_back: torch.Tensor):
            front, back = predict_normals_torch(loop_net, loop_rgb, loop_mask,
                                                body_front[None].float(),
                                                body_back[None].float(),
                                                mirror=settings.mirror_normals)
            return front[0], back[0]
    else:  # the targets do not depend on the body: predicted once
        front, back = predict_normals_torch(loop_net, loop_rgb, loop_mask, None, None,
                                            mirror=settings.mirror_normals)
        targets = (front[0], back[0])

        def predict(body_front: torch.Tensor, body_back: torch.Tensor):
            return targets

    result = refine_body(body, params, camera, mask, predict, settings)
    with torch.no_grad():
        vertices = body(result.params).vertices[0].cpu().numpy().astype(np.float64)
    t1 = time.perf_counter()
    cloth_front, cloth_back = predict_from_body(net, rgb, mask, vertices,
                                                body.faces.cpu().numpy(), camera,
                                                mirror=settings.mirror_normals)
    return FrameRefinement(result, vertices, cloth_front, cloth_back,
                           {"loop": t1 - t0, "final_normals": time.perf_counter() - t1})
