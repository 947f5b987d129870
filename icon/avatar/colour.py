"""Vertex colours of an avatar's canonical mesh, from the coloured per-frame meshes.

Every vertex of every frame's coloured mesh (:mod:`icon.post.colour`) is carried into the
canonical space with the avatar's learned inverse skinning (the canonicalisation the
avatar was trained with, :meth:`CanonicalSkinning.canonicalise`). A canonical vertex then
takes the mean colour of the ``k`` nearest canonicalised vertices within ``radius_m``
that their frame's camera SAW (the colour stage gives unseen vertices a guess — the front
pixel on their ray — which would paint the front onto the back). Where no seen vertex is
that close (a region no frame looked at), the nearest canonicalised vertex of any kind
gives the colour, so every vertex has one. The mean is taken in linear RGB.

Visibility is the same per-vertex visibility the avatar's loss weights use
(:func:`icon.render.raycast.vertex_visibility` of each frame's mesh from its camera).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial import cKDTree

from icon.avatar.canonical import body_weights_at, canonical_body, canonical_to_posed
from icon.body.model import BodyModel, BodyParams
from icon.image import linear_to_srgb, srgb_to_linear

#: neighbours averaged per vertex, and how far they may be (metres, canonical space)
DEFAULT_K = 8
DEFAULT_RADIUS_M = 0.03


@dataclasses.dataclass
class CanonicalColours:
    """What :func:`canonical_colours` returns.

    Attributes:
        colours: (V, 3) uint8 sRGB per canonical vertex.
        seen_fraction: share of the vertices coloured from seen frame vertices.
    """

    colours: np.ndarray
    seen_fraction: float


def canonicalise_vertices(avatar, body: BodyModel, vertices: np.ndarray,
                          params: BodyParams, canonical=None) -> np.ndarray:
    """(V, 3) posed vertices of one frame (body frame, metres) -> (V, 3) float32 canonical
    positions, with the avatar's refined inverse skinning. ``canonical``: the avatar's
    canonical body (:func:`~icon.avatar.canonical.canonical_body`; computed if None)."""
    shape = avatar.body_shape.to(body.device, body.dtype)
    p = dataclasses.replace(params.to(dtype=body.dtype, device=body.device), shape=shape)
    if canonical is None:
        canonical = canonical_body(body, shape)
    transforms, out = canonical_to_posed(body, p, canonical)
    prior = body_weights_at(np.asarray(vertices, np.float64), out.vertices[0].cpu().numpy(),
                            body.faces.cpu().numpy(), body.skinning_weights.cpu().float().numpy())
    x = torch.as_tensor(np.asarray(vertices), dtype=torch.float32, device=avatar.device)[None]
    with torch.no_grad():
        x_c, _ = avatar.skinning.canonicalise(
            x, torch.as_tensor(prior, dtype=torch.float32, device=avatar.device)[None],
            transforms.float().to(avatar.device), avatar.pose_codes(p))
    return x_c[0].cpu().numpy()


def canonical_colours(avatar, body: BodyModel, canonical_vertices: np.ndarray, frames,
                      k: int = DEFAULT_K, radius_m: float = DEFAULT_RADIUS_M
                      ) -> CanonicalColours:
    """Colour the canonical mesh's vertices from coloured frames (see the module docstring).

    Args:
        avatar: the trained :class:`~icon.avatar.animate.Avatar`.
        canonical_vertices: (V, 3) canonical mesh vertices, metres.
        frames: sequence of ``(vertices (N, 3), colours (N, 3) uint8, visible (N,) bool,
            params BodyParams B = 1)``, one per frame.
    """
    canonical = canonical_body(body, avatar.body_shape.to(body.device, body.dtype))
    points, colours, seen = [], [], []
    for i, (v, c, vis, params) in enumerate(frames):
        c = np.asarray(c)
        if c.shape != (len(v), 3) or np.asarray(vis).shape != (len(v),):
            raise ValueError(f"frame {i}: colours must be (N, 3) and visibility (N,) for "
                             f"N = {len(v)} vertices, got {c.shape} and {np.shape(vis)}")
        points.append(canonicalise_vertices(avatar, body, v, params, canonical))
        colours.append(srgb_to_linear(c[:, :3] / 255.0 if c.dtype == np.uint8 else c[:, :3]))
        seen.append(np.asarray(vis, dtype=bool))
    if not points:
        raise ValueError("no frames to colour the avatar from")
    points, colours, seen = np.concatenate(points), np.concatenate(colours), np.concatenate(seen)
    query = np.asarray(canonical_vertices, dtype=np.float64)
    out = np.empty((len(query), 3))
    from_seen = np.zeros(len(query), dtype=bool)
    if seen.any():
        tree = cKDTree(points[seen])
        kk = min(k, int(seen.sum()))
        dist, idx = tree.query(query, k=kk, distance_upper_bound=radius_m)
        dist, idx = dist.reshape(len(query), kk), idx.reshape(len(query), kk)
        valid = np.isfinite(dist)
        counts = valid.sum(1)
        from_seen = counts > 0
        pal = colours[seen]
        safe = np.where(valid, idx, 0)
        summed = (pal[safe] * valid[..., None]).sum(1)
        out[from_seen] = summed[from_seen] / counts[from_seen, None]
    if (~from_seen).any():
        _, nearest = cKDTree(points).query(query[~from_seen], k=1)
        out[~from_seen] = colours[nearest]
    rgb = np.round(linear_to_srgb(out) * 255.0).astype(np.uint8)
    return CanonicalColours(colours=rgb, seen_fraction=float(from_seen.mean()))
