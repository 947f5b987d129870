"""Cloth that spans, hangs and folds: a garment layer's thickness over the POSED body.

An offset layer (``body + constant thickness``) keeps the body's anatomy: pectorals,
abdominals, the small of the back and the buttocks show through it, and in its normal
maps. Real fabric does not follow them. Three effects, each a function of the posed body
mesh and a layer's coverage, turn the rest-pose thickness table of a layer into the
thickness of a draped garment at every body vertex (metres, along the vertex normal):

1. **Tension** (:func:`drape_thickness`): the layer is a membrane stretched over the body.
   Its height field ``h`` over the posed mesh is relaxed by constrained Jacobi steps: each
   covered vertex moves to the mean of its covered neighbours' garment points
   ``x_j = v_j + h_j n_j``, projected back onto its own normal line, and never below the
   base thickness (the body is an obstacle). Over convex parts the mean lies under the
   tangent plane and the membrane rests on the body; over concavities it lies above and
   the membrane bridges them. ``span_m`` sets how far it bridges (the relaxation length
   is about ``edge * sqrt(iterations)``), ``max_gap_m`` caps the height it may reach.
2. **Gravity**: each step also pulls the mean point down (body frame -Z) by a small amount,
   so loose fabric hangs off downward-facing surfaces (under the chest and belly, under a
   raised arm or knee) and rests on upward-facing ones (the shoulders).
3. **Compression folds** (:func:`compression_folds`): where the posed surface is shorter
   than at rest (inside a bent elbow or knee, the front of a bent hip), inextensible fabric
   buckles. The principal compression (direction in the rest frame and magnitude) comes
   from the rest and posed edge lengths; the folds are sharp ridges across that direction,
   of wavelength ``wavelength_m`` and an amplitude growing with the square root of the
   compression (an inextensible strip shortened by ``c`` of its length buckles to an
   amplitude of about ``wavelength * sqrt(c) / pi``), times the garment's ease.

All three are vectorised over the mesh (a sparse adjacency product per step): about 0.1 s
per layer on anny's 13,718 vertices. Coordinates: body frame (metres, Z up).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from icon.geometry.mesh import mesh_edges, smooth_vertex_values

#: body-frame direction of gravity
DOWN = np.array([0.0, 0.0, -1.0])
#: relaxation steps never exceed this
MAX_ITERATIONS = 400
#: a fold may rise this much above the garment's ease (the fabric's own give), metres
FOLD_SLACK_M = 0.004


def drape_thickness(vertices: np.ndarray, normals: np.ndarray, base: np.ndarray,
                    covered: np.ndarray, adjacency, *, span_m: float, sag_m: float = 0.0,
                    max_gap_m: float = 0.06, edge_m: float | None = None) -> np.ndarray:
    """Height of a stretched (and hanging) membrane over the posed body.

    Args:
        vertices: (V, 3) posed body vertices, metres.
        normals: (V, 3) unit vertex normals of the posed body.
        base: (V,) the layer's thickness where it rests on the body, metres (>= 0).
        covered: (V,) bool, vertices the layer covers; the others keep ``base``.
        adjacency: (V, V) sparse vertex adjacency (:func:`vertex_adjacency`).
        span_m: how far the membrane bridges concavities, metres (0: an offset layer).
        sag_m: gravity's pull per relaxation length, metres (0: none).
        max_gap_m: the membrane is never more than this above ``base``.
        edge_m: the mesh's mean edge length (computed when omitted).

    Returns:
        (V,) float64 thickness, >= ``base`` on covered vertices, == ``base`` elsewhere.
    """
    base = np.asarray(base, dtype=np.float64)
    covered = np.asarray(covered, dtype=bool)
    h = base.copy()
    if span_m <= 0 or not covered.any():
        return h
    if edge_m is None:
        rows, cols = adjacency.nonzero()
        keep = covered[rows] & covered[cols]
        edge_m = float(np.median(np.linalg.norm(vertices[rows[keep]] - vertices[cols[keep]],
                                                axis=1))) if keep.any() else 0.01
    iterations = int(min(MAX_ITERATIONS, max(4, 2.0 * (span_m / edge_m) ** 2)))
    # membrane among covered vertices only: a hem is a free edge, not pinned to the skin
    mask = covered.astype(np.float64)
    a = adjacency.multiply(mask[None, :]).tocsr()
    degree = np.asarray(a.sum(axis=1)).reshape(-1)
    active = covered & (degree > 0)
    inv = 1.0 / np.maximum(degree, 1.0)
    pull = (sag_m / iterations) * 4.0 * DOWN
    lo, hi = base[active], base[active] + max_gap_m
    v, n = vertices[active], normals[active]
    for _ in range(iterations):
        x = vertices + h[:, None] * normals
        mean = (a @ x)[active] * inv[active, None] + pull
        target = ((mean - v) * n).sum(axis=1)
        h[active] = np.clip(0.5 * (h[active] + target), lo, hi)
    return h


def hull_gap(points: np.ndarray, origin: np.ndarray, axis: np.ndarray, *,
             slice_m: float = 0.015, slope: float | None = None,
             rise: float | None = None) -> np.ndarray:
    """(N,) how far each point lies inside the convex hull of its cross-section (metres).

    The points (a body part at rest: the torso, a limb) are cut into slices ``slice_m``
    thick across ``axis``; fabric in tension around the part follows the convex hull of
    each slice's points, so a point's gap is its distance to that hull's boundary (0 on
    the hull; the depth of the concavity it sits in otherwise).

    With ``slope`` the fabric also hangs: slices are visited from the ``origin`` end along
    ``axis`` (put the origin at the support: the neck for a top, the waist for trousers)
    and each slice's hull also contains the previous slice's hull shrunk towards the new
    slice's centre by ``slope * slice_m``: cloth falls from a wide part (a chest, a belly,
    the buttocks) no more steeply than ``slope`` (rise over run: 0 hangs plumb; None:
    no hanging, each slice on its own).

    With ``rise`` the same runs the other way too (from the far end back towards the
    origin): fabric stretched along the part bridges a crease across it (a belly's roll,
    the small of the back) from below as well; the gap is the larger of the two passes.

    Args:
        points: (N, 3) rest-pose points, metres.
        origin: (3,) a point on the axis; axis: (3,) its direction (normalised here).
    """
    gap = _hull_gap_pass(points, origin, axis, slice_m, slope)
    if rise is not None:
        gap = np.maximum(gap, _hull_gap_pass(points, origin, -np.asarray(axis, float),
                                             slice_m, rise))
    return gap


def _hull_gap_pass(points, origin, axis, slice_m, slope) -> np.ndarray:
    """One pass of :func:`hull_gap`, slices visited in increasing ``(p - origin) . axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    d = np.asarray(points, dtype=np.float64) - origin
    t = d @ axis
    q = np.stack([d @ e1, d @ e2], 1)
    gap = np.zeros(len(points))
    order = np.floor((t - t.min()) / slice_m + 0.5).astype(np.int64)  # rings on a grid: robust
    previous = None
    for k in np.unique(order):
        sel = np.flatnonzero(order == k)
        pts = q[sel]
        centre = pts.mean(0)
        if previous is not None and slope is not None:
            shrink = slope * slice_m
            v = previous - centre
            r = np.linalg.norm(v, axis=1, keepdims=True)
            pts_all = np.concatenate([pts, centre + v * np.clip((r - shrink) / np.maximum(r, 1e-9),
                                                               0.0, None)])
        else:
            pts_all = pts
        try:
            hull = ConvexHull(pts_all)
        except (QhullError, ValueError):
            previous = None
            continue
        poly = pts_all[hull.vertices]
        a, b = poly, np.roll(poly, -1, axis=0)
        ab = b - a
        w = np.clip(((pts[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum(
            (ab * ab).sum(-1)[None], 1e-12), 0.0, 1.0)
        closest = a[None] + w[..., None] * ab[None]
        gap[sel] = np.linalg.norm(pts[:, None] - closest, axis=-1).min(axis=1)
        previous = poly
    return gap


def principal_compression(rest: np.ndarray, posed: np.ndarray, faces: np.ndarray,
                          smoothing: int = 4, adjacency=None) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex, how much and along which rest-frame direction the surface is shortened.

    Each edge contributes ``max(0, 1 - l_posed / l_rest) * d d^T`` (``d`` its unit rest
    direction) to its two vertices; the per-vertex tensors are averaged, smoothed over the
    mesh, and their largest eigenpair is the principal compression.

    Returns:
        amount: (V,) float64 in [0, 1) (0: not compressed).
        direction: (V, 3) float64 unit rest-frame directions, the sign fixed (towards +Z
            where the direction is steep, else towards +X) so that neighbours agree.
    """
    edges, _ = mesh_edges(faces)
    d_rest = rest[edges[:, 1]] - rest[edges[:, 0]]
    l_rest = np.linalg.norm(d_rest, axis=1)
    l_posed = np.linalg.norm(posed[edges[:, 1]] - posed[edges[:, 0]], axis=1)
    c = np.clip(1.0 - l_posed / np.maximum(l_rest, 1e-9), 0.0, None)
    d = d_rest / np.maximum(l_rest, 1e-9)[:, None]
    outer = (c[:, None, None] * d[:, :, None] * d[:, None, :]).reshape(-1, 9)
    nv = len(rest)
    tensor = np.zeros((nv, 9))
    count = np.zeros(nv)
    for k in (0, 1):
        np.add.at(tensor, edges[:, k], outer)
        np.add.at(count, edges[:, k], 1.0)
    tensor /= np.maximum(count, 1.0)[:, None]
    if smoothing:
        tensor = smooth_vertex_values(tensor, faces, smoothing, adjacency)
    # edges of one vertex span the tangent plane in ~3 directions: scale so that a uniform
    # compression c along one tangent direction gives back about c
    w, vecs = np.linalg.eigh(tensor.reshape(nv, 3, 3))
    amount = np.clip(w[:, -1] * 2.0, 0.0, 0.9)
    direction = vecs[:, :, -1]
    flip = np.where(np.abs(direction[:, 2]) > 0.3, direction[:, 2] < 0, direction[:, 0] < 0)
    direction[flip] *= -1.0
    return amount, direction


def fold_profile(phase: np.ndarray) -> np.ndarray:
    """Sharp ridges on a flat ground: 1 at ``phase = 0 mod 2 pi``, 0 half-way, C1."""
    return ((1.0 + np.cos(phase)) / 2.0) ** 3


def compression_folds(rest: np.ndarray, amount: np.ndarray, direction: np.ndarray, *,
                      wavelength_m: float, ease_m: float, seed: int,
                      max_amplitude_m: float = 0.02) -> np.ndarray:
    """(V,) fold height (metres, >= 0) of a layer at every vertex.

    Ridges run across the principal compression direction; their phase is the rest
    position along that direction plus smooth noise (so the folds wander and branch as
    real ones do); amplitude ``wavelength * sqrt(amount) / pi`` limited by the garment's
    ease (tight fabric cannot fold outwards more than its slack allows) and
    ``max_amplitude_m``.
    """
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(6, 3))
    k *= (2.0 * math.pi / 0.25) / np.linalg.norm(k, axis=1, keepdims=True)
    noise = np.sin(rest @ k.T + rng.uniform(0, 2 * math.pi, 6)).sum(axis=1) * 0.6
    phase = 2.0 * math.pi * (rest * direction).sum(axis=1) / wavelength_m + noise
    limit = min(max_amplitude_m, max(ease_m, 0.0) + FOLD_SLACK_M)
    amplitude = np.minimum(wavelength_m * np.sqrt(amount) / math.pi, limit)
    return amplitude * fold_profile(phase)


__all__ = ["DOWN", "compression_folds", "drape_thickness", "fold_profile", "hull_gap",
           "principal_compression"]
