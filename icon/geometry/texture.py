"""Texture atlases of triangle meshes: a UV parametrisation, texel rasterisation, filling.

UV convention (glTF's, named once here): ``uv`` in [0, 1]^2 with ``u`` to the right and
``v`` DOWN the image, (0, 0) the top-left corner of the texture. Texel (row ``i``, column
``j``) of an (S, S) texture covers ``[j, j + 1) / S x [i, i + 1) / S``, its centre at
``((j + 0.5) / S, (i + 0.5) / S)``, like the pixels of :mod:`icon.image`. OBJ files (and
:func:`icon.render.raycast.sample_texture`) put (0, 0) at the bottom-left:
:func:`uv_to_obj` converts.

- :func:`uv_atlas`: charts and packing by xatlas (``xatlas.Atlas``). Vertices are split
  where charts meet (seams), so the atlas has its own vertices; :attr:`UVAtlas.vertex_map`
  says which mesh vertex each one is.
- :func:`rasterise_uv`: which triangle, at which barycentric coordinates, covers each
  texel centre (vectorised over triangles' bounding boxes).
- :func:`fill_texture`: values for the texels nothing wrote, by pull-push (a pyramid of
  weighted means, then each empty texel takes the coarsest level's smooth value that
  reaches it), so unseen parts of a chart take their neighbours' colours and the empty
  space between charts continues the charts (bilinear sampling at a seam then reads no
  background).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from icon.geometry.check import check_mesh

#: texels kept free around each chart when packing
DEFAULT_PADDING = 2


@dataclasses.dataclass(frozen=True)
class UVAtlas:
    """A mesh's texture atlas.

    Attributes:
        vertex_map: (A,) int64, the mesh vertex of each atlas vertex.
        faces: (F, 3) int64 triangles over the atlas vertices, the mesh's faces in order:
            ``vertex_map[faces] == mesh_faces``.
        uv: (A, 2) float32 in [0, 1], glTF convention (see the module docstring).
        size: the texture side (texels) the charts were packed for.
    """

    vertex_map: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    size: int

    def face_uvs(self) -> np.ndarray:
        """(F, 3, 2) float32 uv of each triangle's corners."""
        return self.uv[self.faces]


def uv_to_obj(uv: np.ndarray) -> np.ndarray:
    """(..., 2) uv, glTF convention (v down) -> OBJ convention (v up): ``(u, 1 - v)``."""
    uv = np.asarray(uv)
    return np.stack([uv[..., 0], 1.0 - uv[..., 1]], axis=-1)


def uv_atlas(vertices: np.ndarray, faces: np.ndarray, size: int = 1024,
             padding: int = DEFAULT_PADDING) -> UVAtlas:
    """Cut a mesh into charts, flatten and pack them into one (size, size) atlas (xatlas).

    Args:
        vertices: (V, 3) float, metres (any frame); faces: (F, 3) int.
        size: the texture side in texels the charts are packed for.
        padding: free texels around each chart.
    """
    import xatlas  # only the texture export needs it

    v, f = check_mesh(vertices, faces, allow_empty=False)
    atlas = xatlas.Atlas()
    atlas.add_mesh(v.astype(np.float32), f.astype(np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution, pack.padding, pack.bilinear = int(size), int(padding), True
    atlas.generate(xatlas.ChartOptions(), pack)
    if atlas.atlas_count != 1:
        raise RuntimeError(f"xatlas packed the charts into {atlas.atlas_count} atlases, not 1")
    vmap, indices, uv = atlas[0]
    vmap = np.asarray(vmap, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if not np.array_equal(vmap[indices], f):
        raise RuntimeError("xatlas changed the mesh's faces")
    return UVAtlas(vertex_map=vmap, faces=indices,
                   uv=np.clip(np.asarray(uv, dtype=np.float32), 0.0, 1.0), size=int(size))


def rasterise_uv(uv: np.ndarray, faces: np.ndarray, size: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The triangle covering each texel centre of a (size, size) texture, and where.

    Args:
        uv: (A, 2) float in [0, 1], glTF convention; faces: (F, 3) int into ``uv``.
        size: texture side, texels.

    Returns:
        face_id: (size, size) int64 triangle of each texel, -1 where none covers it (a
            texel covered by two triangles, which a valid atlas does not have, takes the
            later one).
        bary: (size, size, 3) float32 barycentric weights of the triangle's corners at
            the texel centre (0 where uncovered).
    """
    uv = np.asarray(uv, dtype=np.float64) * size - 0.5  # texel-centre coordinates
    faces = np.asarray(faces, dtype=np.int64)
    tri = uv[faces]  # (F, 3, 2) in (x = column, y = row)
    lo = np.clip(np.ceil(tri.min(1)), 0, size - 1).astype(np.int64)
    hi = np.clip(np.floor(tri.max(1)), 0, size - 1).astype(np.int64)
    extent = np.maximum(hi - lo + 1, 0)
    count = extent[:, 0] * extent[:, 1]
    face = np.repeat(np.arange(len(faces)), count)
    # the k-th candidate texel of each triangle's box, row-major within the box
    k = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
    width = extent[face, 0]
    x = lo[face, 0] + k % np.maximum(width, 1)
    y = lo[face, 1] + k // np.maximum(width, 1)
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    e1, e2 = b - a, c - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    px, py = x - a[:, 0], y - a[:, 1]
    safe = np.where(np.abs(det) > 1e-12, det, 1.0)
    w1 = (px * e2[:, 1] - py * e2[:, 0]) / safe
    w2 = (e1[:, 0] * py - e1[:, 1] * px) / safe
    w0 = 1.0 - w1 - w2
    eps = 1e-9
    inside = (np.abs(det) > 1e-12) & (w0 >= -eps) & (w1 >= -eps) & (w2 >= -eps)
    face_id = np.full((size, size), -1, dtype=np.int64)
    bary = np.zeros((size, size, 3), dtype=np.float32)
    x, y = x[inside], y[inside]
    face_id[y, x] = face[inside]
    w = np.clip(np.stack([w0, w1, w2], axis=1)[inside], 0.0, 1.0)
    bary[y, x] = w / w.sum(1, keepdims=True)
    return face_id, bary


def fill_texture(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown texels of a texture from the known ones by pull-push.

    Pull: halve the texture repeatedly, each coarse texel the mean of its known fine
    texels (a 2 x 2 box, weighted by known-ness), until one texel is left. Push: from the
    coarsest level down, each level's unknown texels take the bilinear upsampling of the
    level below. Known texels keep their values exactly.

    Args:
        values: (S, S, C) float; values at unknown texels are ignored.
        known: (S, S) bool.

    Returns:
        (S, S, C) float64; all zeros when no texel is known.
    """
    x = np.asarray(values, dtype=np.float64)
    known = np.asarray(known, dtype=bool)
    if x.ndim != 3 or known.shape != x.shape[:2]:
        raise ValueError(f"values must be (H, W, C) and known (H, W), got {x.shape} and "
                         f"{known.shape}")
    h, w, _ = x.shape
    side = 1 << int(np.ceil(np.log2(max(h, w, 1))))
    weight = np.zeros((side, side))
    weight[:h, :w] = known
    level = np.zeros((side, side, x.shape[2]))
    level[:h, :w] = np.where(known[..., None], x, 0.0)
    pyramid = []  # (weighted sum, weight) per level, finest first
    while True:
        pyramid.append((level, weight))
        if level.shape[0] == 1:
            break
        n = level.shape[0] // 2
        level = level.reshape(n, 2, n, 2, -1).sum((1, 3))
        weight = weight.reshape(n, 2, n, 2).sum((1, 3))
    total, weight = pyramid[-1]
    filled = total / np.maximum(weight, 1e-12)[..., None]
    for total, weight in reversed(pyramid[:-1]):
        n = total.shape[0]
        up = cv2.resize(filled.astype(np.float32), (n, n), interpolation=cv2.INTER_LINEAR)
        up = up.reshape(n, n, -1).astype(np.float64)
        mean = total / np.maximum(weight, 1e-12)[..., None]
        filled = np.where((weight > 0)[..., None], mean, up)
    out = filled[:h, :w]
    return np.where(known[..., None], x, out)
