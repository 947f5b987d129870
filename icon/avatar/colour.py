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

Texture
-------
:func:`canonical_texture` bakes a texture for a UV atlas of the canonical mesh
(:func:`icon.geometry.texture.uv_atlas`) from the frames' pixels themselves: each texel
centre is a point on a canonical triangle (:func:`~icon.geometry.texture.rasterise_uv`);
in each training frame that point sits where the avatar's forward skinning puts the
triangle (:func:`icon.avatar.animate.skin_vertices` of the canonical mesh, the frame's
body pose) and is seen at the pixel the frame's camera projects it to. A frame's weight
at a point is :func:`view_weights` of its posed canonical mesh (the same per-vertex
visibility, times how squarely the camera faced the surface, ``cos^facing_power``)
interpolated over the triangle, and zero where the point falls off the person's mask.
A texel counts as seen when its best frame's weight is at least ``min_weight`` (grazing
views leave speckles), and then takes the weighted mean (linear RGB) of the frames whose
weight is at least ``best_share`` of its best frame's (the frames that saw it best; a mean
over every frame would blur the detail frames place a little differently). Texels no
frame saw take the vertex colours (:func:`canonical_colours`, the fallback) interpolated
over their triangle, or without those their neighbours' colours in the atlas; the space
between charts is filled from the charts
(:func:`~icon.geometry.texture.fill_texture`), so bilinear sampling at a seam reads no
background.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial import cKDTree

from icon.avatar.animate import skin_vertices
from icon.avatar.canonical import body_weights_at, canonical_body, canonical_to_posed
from icon.body.model import BodyModel, BodyParams
from icon.geometry.mesh import vertex_normals_np
from icon.geometry.texture import UVAtlas, fill_texture, rasterise_uv
from icon.image import linear_to_srgb, masked_bilinear, srgb_to_linear
from icon.render.camera import OrthoCamera
from icon.render.raycast import vertex_visibility

#: neighbours averaged per vertex, and how far they may be (metres, canonical space)
DEFAULT_K = 8
DEFAULT_RADIUS_M = 0.03
#: a frame's weight at a surface point falls as cos(angle to the camera) ** this
FACING_POWER = 2.0
#: a texel is coloured by the frames weighing at least this share of its best frame
BEST_SHARE = 0.7
#: a sample needs at least this much person-mask weight to count as on the person
MIN_MASK_WEIGHT = 0.5
#: a texel counts as seen when its best frame's weight is at least this (cos^2 = 0.1: the
#: camera within ~72 degrees of the surface normal); grazing views leave speckles
MIN_WEIGHT = 0.1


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


@dataclasses.dataclass
class CanonicalTexture:
    """What :func:`canonical_texture` returns.

    Attributes:
        image: (T, T, 3) uint8 sRGB texture (row 0 = v 0, glTF's convention).
        seen: (T, T) bool, the texels coloured from frames (the rest are filled).
        seen_fraction: share of the texels covered by a chart that some frame saw.
        covered_fraction: share of the texture's texels covered by a chart.
    """

    image: np.ndarray
    seen: np.ndarray
    seen_fraction: float
    covered_fraction: float


def view_weights(vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera,
                 facing_power: float = FACING_POWER) -> np.ndarray:
    """(V,) float64 in [0, 1]: how well ``camera`` sees each vertex of a mesh.

    ``vertex_visibility * max(0, cos a) ** facing_power``, with ``a`` the angle between
    the vertex normal and the direction towards the camera (+z of its NDC frame).

    Args:
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int (counter-clockwise
            seen from outside).
        camera: body frame -> NDC; its ``image_size`` is the visibility render's size.
    """
    seen = vertex_visibility(vertices, faces, camera)
    facing = camera.rotate_normals(vertex_normals_np(vertices, faces))[:, 2]
    return seen * np.clip(facing, 0.0, None) ** facing_power


def canonical_texture(avatar, body: BodyModel, canonical_vertices: np.ndarray,
                      faces: np.ndarray, atlas: UVAtlas, frames,
                      fallback_colours: np.ndarray | None = None, *,
                      facing_power: float = FACING_POWER, best_share: float = BEST_SHARE,
                      min_weight: float = MIN_WEIGHT) -> CanonicalTexture:
    """Bake the canonical mesh's texture from the frames' pixels (see the module docstring).

    Args:
        avatar: the trained :class:`~icon.avatar.animate.Avatar`.
        canonical_vertices: (V, 3) canonical mesh vertices, metres; faces: (F, 3) int.
        atlas: the mesh's :class:`~icon.geometry.texture.UVAtlas` (``atlas.size`` is the
            texture's side).
        frames: sequence of ``(image (S, S, 3) uint8 sRGB, mask (S, S) bool person mask,
            camera OrthoCamera body frame -> NDC of the image, params BodyParams B = 1)``.
        fallback_colours: optional (V, 3) uint8 sRGB vertex colours (:func:`canonical_colours`)
            for the texels no frame saw, interpolated over their triangle; None: those
            texels are filled from their neighbours in the atlas like the space between
            charts.
        facing_power, best_share, min_weight: see :data:`FACING_POWER`,
            :data:`BEST_SHARE`, :data:`MIN_WEIGHT`.
    """
    v_c = np.asarray(canonical_vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int64)
    if not np.array_equal(atlas.vertex_map[atlas.faces], faces):
        raise ValueError("the atlas is not one of this mesh (its faces differ)")
    if not 0.0 < best_share <= 1.0:
        raise ValueError(f"best_share must be in (0, 1], got {best_share}")
    if fallback_colours is not None and np.shape(fallback_colours) != (len(v_c), 3):
        raise ValueError(f"fallback_colours must be (V, 3) = ({len(v_c)}, 3), got "
                         f"{np.shape(fallback_colours)}")
    if not frames:
        raise ValueError("no frames to bake the texture from")
    face_id, bary = rasterise_uv(atlas.uv, atlas.faces, atlas.size)
    covered = face_id >= 0
    corners = faces[face_id[covered]]  # (N, 3) mesh vertices of each covered texel
    b = bary[covered].astype(np.float64)  # (N, 3)

    # pass 1: every frame's weight per texel (and its texels' pixels, kept as float32)
    weights = np.zeros((len(frames), len(b)), dtype=np.float32)
    pixels = np.zeros((len(frames), len(b), 2), dtype=np.float32)
    for i, (image, mask, camera, params) in enumerate(frames):
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[0] != image.shape[1] or image.dtype != np.uint8:
            raise ValueError(f"frame {i}: images must be (S, S, 3) uint8, got {image.shape} "
                             f"{image.dtype}")
        if np.shape(mask) != image.shape[:2]:
            raise ValueError(f"frame {i}: the mask must be {image.shape[:2]}, got "
                             f"{np.shape(mask)}")
        cam = dataclasses.replace(camera, image_size=image.shape[0])
        posed = skin_vertices(avatar, v_c, avatar.transforms(body, params)).astype(np.float64)
        weight = np.einsum("nk,nk->n", b, view_weights(posed, faces, cam, facing_power)[corners])
        pixels[i] = cam.to_pixels(np.einsum("nk,nkc->nc", b, posed[corners]))
        mask = np.asarray(mask, dtype=bool)
        _, on_person = masked_bilinear(mask[..., None], mask, pixels[i].astype(np.float64))
        weights[i] = weight * (on_person >= MIN_MASK_WEIGHT)
    best = weights.max(0)
    seen = best >= min_weight
    # pass 2: the colours of the frames that saw each texel best
    total = np.zeros((len(b), 3))
    norm = np.zeros(len(b))
    for i, (image, mask, _, _) in enumerate(frames):
        use = seen & (weights[i] >= best_share * best) & (weights[i] >= min_weight)
        if use.any():
            values, _ = masked_bilinear(np.asarray(image)[..., :3], np.asarray(mask, dtype=bool),
                                        pixels[i, use].astype(np.float64))
            w = weights[i, use].astype(np.float64)
            total[use] += w[:, None] * srgb_to_linear(values / 255.0)
            norm[use] += w
    texel = np.zeros((len(b), 3))
    texel[seen] = total[seen] / norm[seen, None]
    known = seen.copy()
    if fallback_colours is not None:
        fallback = srgb_to_linear(np.asarray(fallback_colours)[:, :3] / 255.0)
        texel[~seen] = np.einsum("nk,nkc->nc", b[~seen], fallback[corners[~seen]])
        known[:] = True
    size = atlas.size
    linear = np.zeros((size, size, 3))
    known_map = np.zeros((size, size), dtype=bool)
    linear[covered] = texel
    known_map[covered] = known
    filled = fill_texture(linear, known_map)
    rgb = np.round(linear_to_srgb(filled) * 255.0).astype(np.uint8)
    seen_map = np.zeros((size, size), dtype=bool)
    seen_map[covered] = seen
    return CanonicalTexture(image=rgb, seen=seen_map,
                            seen_fraction=float(seen.mean()) if len(seen) else 0.0,
                            covered_fraction=float(covered.mean()))
