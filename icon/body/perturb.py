"""Random perturbation of body parameters: the paper's noisy initial bodies, for anny.

ICON trains and evaluates its normal-guided refinement on bodies whose parameters were
disturbed by uniform noise: ``theta += 0.15 * mu`` (SMPL pose, axis-angle radians) and
``beta += 0.5 * mu`` (SMPL shape), ``mu ~ U[-1, 1]`` independently per entry. This module
is the anny counterpart; see :func:`perturb_params` for how the magnitudes translate.

A fit to a photo errs in one more way that noise does not imitate: it matches the
*clothed* silhouette, so its body fills loose clothes. :func:`clothes_gap` measures the
room inside a synthetic subject's clothes and :func:`fill_clothes` fattens a body into it.
"""

from __future__ import annotations

import numpy as np
import torch

from icon.body.model import BodyModel, BodyParams
from icon.geometry.mesh import smooth_vertex_values, vertex_normals_np
from icon.geometry.query import MeshQuery

#: the paper's pose noise amplitude (radians per axis-angle entry)
POSE_SCALE = 0.15
#: shape noise amplitude in anny phenotype units; see :func:`perturb_params`
SHAPE_SCALE = 0.125


def perturb_params(body: BodyModel, params: BodyParams, rng: np.random.Generator,
                   pose_scale: float = POSE_SCALE, shape_scale: float = SHAPE_SCALE,
                   scale: float = 1.0) -> BodyParams:
    """Add the paper's uniform noise to a body's pose and shape, then project into bounds.

    With ``mu ~ U[-1, 1]`` drawn independently for every entry:

    - ``global_orient`` and ``body_pose`` (axis-angle, radians): ``+= pose_scale * scale * mu``,
      the paper's ``theta += 0.15 * mu`` unchanged (both are axis-angle radians);
    - ``shape``: ``+= shape_scale * scale * mu``. The paper's ``beta += 0.5 * mu`` is half a
      standard deviation, because SMPL betas are PCA coefficients with unit variance.
      anny's 6 phenotypes instead live in [0, 1]. Reading that range as covering the
      population's +-2 standard deviations (SD = 0.25), half an SD is 0.125, the default;
    - ``transl`` unchanged (the refinement loop starts from a fitted camera).

    The result is projected into :meth:`BodyModel.bounds` (``body.clamp``), so a value
    near a bound moves less than the amplitude (the joint limits and the phenotype box).

    Args:
        body: the model, for its bounds.
        params: (B, ...) parameters to perturb (not modified).
        rng: the only source of randomness: the same generator state gives the same result.
            Draws, in order, shape (B, S), global_orient (B, 3), body_pose (B, J, 3).
        pose_scale: amplitude for pose and orientation entries, radians.
        shape_scale: amplitude for shape entries, phenotype units.
        scale: a common factor on both amplitudes (0 returns the parameters unchanged).

    Returns:
        New :class:`BodyParams`, same dtype and device as ``params``, detached.
    """
    p = params.detach()

    def noise(like: torch.Tensor, amplitude: float) -> torch.Tensor:
        mu = rng.uniform(-1.0, 1.0, size=tuple(like.shape))
        return torch.as_tensor(amplitude * mu, dtype=like.dtype, device=like.device)

    noisy = BodyParams(
        shape=p.shape + noise(p.shape, shape_scale * scale),
        global_orient=p.global_orient + noise(p.global_orient, pose_scale * scale),
        body_pose=p.body_pose + noise(p.body_pose, pose_scale * scale),
        transl=p.transl.clone(),
    )
    return body.clamp(noisy)


#: cap of the clothes gap a fitted body takes up (m): a fit can fatten a body, not grow a skirt
FILL_MAX_GAP_M = 0.06
#: smoothing iterations of the gap over the body mesh (~sqrt(n) edges: a few cm on anny)
FILL_SMOOTH_ITERATIONS = 60


def clothes_gap(body_vertices: np.ndarray, faces: np.ndarray, cloth_vertices: np.ndarray,
                cloth_faces: np.ndarray, max_gap: float = FILL_MAX_GAP_M,
                smooth_iterations: int = FILL_SMOOTH_ITERATIONS) -> np.ndarray:
    """How far each body vertex is inside the clothes: the room a silhouette fit fills.

    A body fitted to a photo (the HPS fit, then the refinement loop's silhouette term) is
    pulled out to the *clothed* silhouette, so it is fatter than the body under the clothes
    wherever the clothes stand off it. :func:`fill_clothes` imitates that for training
    inputs; this function measures the room.

    Args:
        body_vertices: (V, 3) the posed body, metres.
        faces: (F, 3) the body's triangles.
        cloth_vertices: (C, 3) the clothed mesh in the same frame (closed, outward faces).
        cloth_faces: (G, 3).
        max_gap: the cap, metres (:data:`FILL_MAX_GAP_M`).
        smooth_iterations: :func:`icon.geometry.mesh.smooth_vertex_values` steps, so that
            the offset is a change of the body's build, not a copy of the garment's folds.

    Returns:
        (V,) float32 metres in [0, max_gap]: the distance from each body vertex to the
        clothed surface where the vertex is inside the clothes, 0 where it is outside
        (bare skin: the clothed mesh is the body there), capped and smoothed.
    """
    found = MeshQuery(cloth_vertices, cloth_faces).closest(body_vertices, sign=True)
    gap = np.where(found.inside, np.minimum(found.distance, max_gap), 0.0)
    return smooth_vertex_values(gap, faces, smooth_iterations).astype(np.float32)


def fill_clothes(vertices: np.ndarray, faces: np.ndarray, gap: np.ndarray,
                 fraction: float) -> np.ndarray:
    """Move a body's vertices out along their normals by ``fraction`` of :func:`clothes_gap`.

    Args:
        vertices: (V, 3) posed body vertices, metres (e.g. of a perturbed body).
        faces: (F, 3).
        gap: (V,) metres, :func:`clothes_gap` of the same subject (per vertex, so it
            follows the body through a perturbation of its pose).
        fraction: 0 keeps the body, 1 fills the (capped, smoothed) room entirely.

    Returns:
        (V, 3) float32 vertices.
    """
    normals = vertex_normals_np(vertices, faces)
    return (vertices + float(fraction) * gap[:, None] * normals).astype(np.float32)
