"""Normal integration: a depth map from a normal map, anchored to a prior depth.

A normal map says how the surface is inclined at each pixel, not how far it is; summed
over neighbouring pixels it gives the depth up to a constant per connected piece. The
body's own depth at the same pixels fixes that constant (and holds the depth where the
normals alone say nothing, at the silhouette, where the surface turns away from the
camera). This is the idea of bilateral normal integration with a body prior (ECON,
Xiu et al. 2023), in a compact form of our own:

Orthographic camera (the pipeline's, :mod:`icon.render.camera`): a surface ``z(x, y)`` in
NDC units (z towards the viewer) has the normal ``n ~ (-dz/dx, -dz/dy, 1)``, so between a
pixel and its right neighbour ``nz * (z_right - z) + nx * h = 0`` and between a pixel and
the one below it ``nz * (z_below - z) - ny * h = 0``, with ``h = 2 / size`` the pixel
pitch in NDC and ``n`` the two pixels' mean normal. Written without dividing by ``nz``,
an edge-on normal (the silhouette) imposes no slope. The same holds for a back map
(normals pointing away, ``nz < 0``). Least squares over every pair of neighbouring
pixels inside the mask, plus ``prior_weight * (z - z_prior)^2`` where the prior has a
depth. Depth discontinuities (an arm in front of the torso) break the slope equations
there; iteratively reweighted least squares (Cauchy weights on the slope residuals)
lets them go.

The prior's own occlusion edges (one leg before the other, an arm before the torso) are
where the clothed surface most likely steps too: ``prior_jump`` drops the slope equations
across them.

What the result does not know is how far the clothes stand off the body: the prior sets
the offset, the normals only the relief on it. (Integrating the front and back maps
together, with the two surfaces meeting at the silhouette as ECON's d-BiNI does, is what
would say it. A version of that tried here recovers a sphere, but on our people, with the
prior weak enough for the rims to set the thickness, the pieces that an occlusion
separates float, 6.5-22 cm from the truth: README, "The depth carve".)

The unknowns are one per mask pixel; each solve is one sparse symmetric system
(``scipy.sparse.linalg.spsolve``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: the prior's weight against one slope equation (both per pixel, NDC units squared)
PRIOR_WEIGHT = 1e-2
#: the weak pull towards the prior's mean depth for pixels far from any prior pixel
#: (a mask piece with no prior at all would otherwise float)
FLOAT_WEIGHT = 1e-6
#: iteratively reweighted solves (1: plain least squares)
ROBUST_ITERATIONS = 3
#: the Cauchy scale of a slope residual, in pixel pitches of depth step times |nz|
ROBUST_SCALE = 2.0


def _slopes(normal: np.ndarray, mask: np.ndarray, index: np.ndarray, n_unknown: int,
            prior_depth: np.ndarray | None = None,
            prior_jump: float | None = None) -> tuple[sp.csr_matrix, np.ndarray]:
    """The slope equations ``D z = b`` of one map between every two neighbouring mask
    pixels (right and lower neighbours): (M, n_unknown) D and (M,) b. With
    ``prior_jump``, pairs whose prior depths differ by more than it (NDC; both defined)
    get no equation: the prior's own occlusion edges (a leg before the other)."""
    pitch = 2.0 / mask.shape[0]
    if prior_jump is not None and prior_depth is not None:
        with np.errstate(invalid="ignore"):
            jumps = (np.abs(np.diff(prior_depth, axis=1)) > prior_jump,
                     np.abs(np.diff(prior_depth, axis=0)) > prior_jump)
    else:
        jumps = (np.zeros((mask.shape[0], mask.shape[1] - 1), bool),
                 np.zeros((mask.shape[0] - 1, mask.shape[1]), bool))
    rows_i, rows_j, slope_b, weight_n = [], [], [], []
    for axis, sign in ((1, 1.0), (0, -1.0)):  # right neighbour (+x), lower one (-y)
        cut_a = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1),)
        cut_b = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None),)
        both = mask[cut_a] & mask[cut_b] & ~jumps[0 if axis == 1 else 1]
        n = normal[cut_a][both] + normal[cut_b][both]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        # nz * (z_b - z_a) = -nx * h (right) or +ny * h (below)
        rows_i.append(index[cut_a][both])
        rows_j.append(index[cut_b][both])
        weight_n.append(n[:, 2])
        slope_b.append(-sign * n[:, 1 - axis] * pitch)
    ia, ib = np.concatenate(rows_i), np.concatenate(rows_j)
    nz, b = np.concatenate(weight_n), np.concatenate(slope_b)
    m = len(ia)
    d = sp.csr_matrix((np.concatenate([nz, -nz]),
                       (np.concatenate([np.arange(m), np.arange(m)]),
                        np.concatenate([ib, ia]))), shape=(m, n_unknown))
    return d, b


def _prior(prior_depth: np.ndarray, mask: np.ndarray,
           weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-unknown prior weights and targets: ``weight`` towards the prior where it has a
    depth, :data:`FLOAT_WEIGHT` towards the prior's mean elsewhere."""
    prior = prior_depth[mask].astype(np.float64)
    has_prior = np.isfinite(prior)
    anchor = float(np.nanmean(prior)) if has_prior.any() else 0.0
    return (np.where(has_prior, weight, FLOAT_WEIGHT), np.where(has_prior, prior, anchor))


def _solve(diff: sp.csr_matrix, b: np.ndarray, prior_weight: np.ndarray,
           prior_target: np.ndarray, iterations: int, robust_scale: float,
           pitch: float) -> np.ndarray:
    """Iteratively reweighted least squares: minimise ``sum w (D z - b)^2 + sum p (z -
    t)^2`` (prior weights ``p``, targets ``t``) with Cauchy weights ``w`` on the slope
    residuals, re-estimated after each of at least one solve."""
    weights = np.ones(diff.shape[0])
    prior = sp.diags(prior_weight)
    for _ in range(max(int(iterations), 1)):
        lhs = (diff.T @ sp.diags(weights) @ diff + prior).tocsc()
        z = spla.spsolve(lhs, diff.T @ (weights * b) + prior_weight * prior_target)
        residual = (diff @ z - b) / (robust_scale * pitch)
        weights = 1.0 / (1.0 + residual**2)
    return z


def integrate_normals(normal: np.ndarray, mask: np.ndarray, prior_depth: np.ndarray, *,
                      prior_weight: float = PRIOR_WEIGHT,
                      iterations: int = ROBUST_ITERATIONS,
                      robust_scale: float = ROBUST_SCALE,
                      prior_jump: float | None = None) -> np.ndarray:
    """Depth of the surface one normal map shows, anchored to a prior depth map.

    Args:
        normal: (H, W, 3) unit normals in the camera frame (a front or a back map).
        mask: (H, W) bool, the pixels to integrate over.
        prior_depth: (H, W) NDC z of the prior surface (the body's front or back map);
            NaN where it has none.
        prior_weight: the prior's weight against one slope equation.
        iterations: reweighted solves (1: plain least squares).
        robust_scale: the Cauchy scale of a slope residual (pixel pitches).
        prior_jump: drop the slope equations across the prior's depth steps larger than
            this (NDC; None: keep them all).

    Returns:
        (H, W) float64 NDC z; NaN outside ``mask``.
    """
    normal = np.asarray(normal, np.float64)
    mask = np.asarray(mask, bool)
    if normal.shape[:2] != mask.shape or prior_depth.shape != mask.shape:
        raise ValueError(f"the normal map {normal.shape}, the mask {mask.shape} and the "
                         f"prior {prior_depth.shape} must share (H, W)")
    out = np.full(mask.shape, np.nan)
    n = int(mask.sum())
    if n == 0:
        return out
    index = np.full(mask.shape, -1, dtype=np.int64)
    index[mask] = np.arange(n)
    diff, b = _slopes(normal, mask, index, n, prior_depth, prior_jump)
    weight, target = _prior(prior_depth, mask, prior_weight)
    out[mask] = _solve(diff, b, weight, target, iterations, robust_scale,
                       2.0 / mask.shape[0])
    return out
