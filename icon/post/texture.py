"""A texture map for a mesh reconstructed from one image: the image itself for what the
camera faces, a fill for what it does not.

A single view sees the front of a person at the image's resolution, finer than any
vertex colouring of a mesh with a vertex every few pixels. :func:`projective_texture`
keeps those pixels. The atlas has two charts, side by side in an (S, 2S) texture for an
(S, S) image:

- the **front chart** (left half): every triangle that faces the camera, at the place
  the camera projects it to; that half of the texture is the image (outside the person's
  mask, the nearest pixel of the person, so that bilinear sampling at the silhouette
  reads no background);
- the **back chart** (right half): every triangle that faces away, at the same
  projection; that half is the mesh's back as seen through the camera, each texel the
  vertex colours (:func:`icon.post.colour.vertex_colours`: the front pixel on its ray,
  the head's diffused) interpolated over the farthest back-facing triangle
  there (:func:`icon.render.raster.rasterize`), which is what a camera behind the person
  would see; texels no triangle covers are filled by pull-push
  (:func:`icon.geometry.texture.fill_texture`).

A triangle hidden behind another that faces the same way (an arm in front of the torso)
shares its texels with the one in front, and so takes the colour the vertex colours'
ray rule gives it. The atlas's vertices are the mesh's, split where the two charts meet
(:attr:`ProjectiveTexture.vertex_map`). UVs follow glTF's convention
(:mod:`icon.geometry.texture`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from icon.geometry.check import check_mesh
from icon.render.camera import OrthoCamera, ndc_to_pixel

#: the charts' order along the texture's width
FRONT, BACK = 0, 1


@dataclasses.dataclass(frozen=True)
class ProjectiveTexture:
    """The two-chart atlas and texture of :func:`projective_texture`.

    Attributes:
        vertex_map: (A,) int64, the mesh vertex of each atlas vertex.
        faces: (F, 3) int64 over the atlas vertices, the mesh's faces in order
            (``vertex_map[faces] == mesh_faces``).
        uv: (A, 2) float32 in [0, 1], glTF convention.
        texture: (S, 2S, 3) uint8 sRGB.
        chart: (F,) int8, FRONT or BACK per face.
    """

    vertex_map: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    texture: np.ndarray
    chart: np.ndarray


def facing_camera(pixels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the triangle faces the camera, for its vertices' (V, 2) pixel
    coordinates (counter-clockwise = outward; in pixel coordinates, whose v axis points
    down, its signed area is then negative)."""
    a, b, c = pixels[faces[:, 0]], pixels[faces[:, 1]], pixels[faces[:, 2]]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    return area < 0


def projective_texture(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray,
                       image_rgb: np.ndarray, mask: np.ndarray,
                       camera: OrthoCamera) -> ProjectiveTexture:
    """The two-chart texture of a mesh seen by ``camera`` (see the module docstring).

    Args:
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int, counter-clockwise
            = outward.
        colours: (V, 3) uint8 vertex colours (the back chart's).
        image_rgb: (S, S, 3) uint8, the view ``camera`` renders (any S: NDC does not
            depend on it); mask: (S, S) bool, the person.
        camera: body frame -> NDC of the image.
    """
    import torch  # lazy: the rasteriser takes torch tensors; import after the checks

    from icon.geometry.texture import fill_texture  # lazy: cv2, as the others here
    from icon.render.raster import rasterize  # lazy: warp

    v, f = check_mesh(vertices, faces, allow_empty=False)
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] < 3 or img.shape[0] != img.shape[1]:
        raise ValueError(f"image_rgb must be (S, S, 3), got {img.shape}")
    size = img.shape[0]
    mask = np.asarray(mask).astype(bool)
    if mask.shape != (size, size):
        raise ValueError(f"mask must be {(size, size)}, got {mask.shape}")
    colours = np.asarray(colours)
    if colours.shape != (len(v), 3):
        raise ValueError(f"colours must be ({len(v)}, 3), got {colours.shape}")
    cam = dataclasses.replace(camera, image_size=size)

    ndc = cam.to_ndc(v)
    pix = ndc_to_pixel(ndc[:, :2], size)
    chart = np.where(facing_camera(pix, f), FRONT, BACK).astype(np.int8)
    # atlas vertices: one per (mesh vertex, chart) that a face of that chart uses
    key = f.astype(np.int64) * 2 + chart[:, None]
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    vertex_map, vertex_chart = unique // 2, unique % 2
    px = pix[vertex_map]
    uv = np.stack([(px[:, 0] + vertex_chart * size) / (2 * size), px[:, 1] / size], axis=1)

    front = np.asarray(img[..., :3], dtype=np.float64)
    back = np.zeros_like(front)
    _, face_back = rasterize(torch.from_numpy(ndc), torch.from_numpy(f), size)
    face_back = face_back.numpy().reshape(size, size)
    covered = face_back >= 0
    rows, cols = np.nonzero(covered)
    tri = f[face_back[rows, cols]]
    p = np.stack([cols + 0.5, rows + 0.5], axis=1)
    bary = _barycentric(pix[tri[:, 0]], pix[tri[:, 1]], pix[tri[:, 2]], p)
    back[rows, cols] = np.einsum("nk,nkc->nc", bary, colours[tri].astype(np.float64))
    texture = np.concatenate([fill_texture(front, mask), fill_texture(back, covered)], axis=1)
    return ProjectiveTexture(
        vertex_map=vertex_map.astype(np.int64), faces=inverse.reshape(-1, 3).astype(np.int64),
        uv=np.clip(uv, 0.0, 1.0).astype(np.float32),
        texture=np.clip(np.rint(texture), 0, 255).astype(np.uint8), chart=chart)


def _barycentric(a: np.ndarray, b: np.ndarray, c: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 3) barycentric weights of points p (N, 2) in triangles (a, b, c), clipped to
    the triangle (a pixel centre that the rasteriser counts on an edge may lie a
    rounding error outside)."""
    def cross(o, s, t):
        return (s[:, 0] - o[:, 0]) * (t[:, 1] - o[:, 1]) - (s[:, 1] - o[:, 1]) * (t[:, 0] - o[:, 0])

    area = cross(a, b, c)
    area = np.where(np.abs(area) < 1e-12, 1e-12, area)
    w = np.stack([cross(b, c, p), cross(c, a, p), cross(a, b, p)], axis=1) / area[:, None]
    w = np.clip(w, 0.0, None)
    return w / np.maximum(w.sum(1, keepdims=True), 1e-12)
