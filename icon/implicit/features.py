"""ICON's local features of a query point, for millions of points at once.

For a query point P (body frame, metres) and one view (camera, clothed normal maps), the
feature is F_P = [F_s, F_n^b, F_n^c] (7 numbers):

- F_s: the signed distance from P to the closest body point P^b (metres times
  :data:`SDF_SCALE`, negative inside the body);
- F_n^b: the body's normal at P^b (barycentric interpolation of the vertex normals),
  in the camera frame;
- F_n^c: the clothed normal sampled (bilinearly) at P's projection from the FRONT
  normal map if P^b is visible from the camera, else from the BACK map, camera frame.

None of them depends on the body's global pose, which is why the implicit function
generalises to unseen poses. Visibility of P^b is a depth test against the body's own
front depth map (P^b is visible when it is no more than :data:`VISIBILITY_EPS_NDC` behind
the front-most body surface at its pixel): continuous in P and independent of the
renderer's pixel-sized faces.

The ablation "w/o F_n^b" of the paper zeroes the three body-normal channels.

Optional silhouette channels (``silhouette=True``, 9 numbers; not in the paper): the
signed image-plane distance from P's projection to the boundary of the clothed
silhouette (the normal map's foreground) and to the boundary of the body's own
silhouette (metres times :data:`SDF_SCALE`, positive inside, clipped at
:data:`SILHOUETTE_CLIP_M`). Like the others they are local and pose-independent; they say
how far the clothes reach beyond the body around P's pixel, which the 7-d feature cannot
(a skirt seen from the side looks like trousers to it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from icon.geometry.mesh import vertex_normals_np
from icon.geometry.query import MeshQuery
from icon.image import bilinear
from icon.render.camera import OrthoCamera, decode_normals
from icon.render.raycast import RayCaster

#: F_s is the signed distance in metres times this (about unit scale near the surface)
SDF_SCALE = 10.0
#: P^b counts as visible when at most this far (NDC z) behind the front depth map
VISIBILITY_EPS_NDC = 0.01
#: depth of background pixels (NDC z far behind any body)
_NO_DEPTH = -10.0
FEATURE_NAMES = ("sdf", "nb_x", "nb_y", "nb_z", "nc_x", "nc_y", "nc_z")
NUM_FEATURES = len(FEATURE_NAMES)
#: the optional silhouette channels (see the module docstring)
SILHOUETTE_NAMES = ("mask_dist", "body_mask_dist")
#: silhouette distances are clipped to +- this (metres)
SILHOUETTE_CLIP_M = 0.3


def feature_names(silhouette: bool = False) -> tuple[str, ...]:
    """Names of the feature channels, in order."""
    return FEATURE_NAMES + (SILHOUETTE_NAMES if silhouette else ())


def signed_mask_distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) float32 signed distance (pixels) of every pixel centre to the boundary of the
    (H, W) bool ``mask``: positive inside, negative outside (0 on neither side of an
    empty or full mask)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any() or mask.all():
        return np.zeros(mask.shape, dtype=np.float32)
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    return np.where(mask, inside - 0.5, 0.5 - outside).astype(np.float32)


@dataclasses.dataclass
class View:
    """One image of a person: its camera and clothed normal maps (camera frame).

    Attributes:
        camera: body frame -> NDC.
        normal_front: (H, W, 3) float32 unit normals (0 on background), front map.
        normal_back: (H, W, 3) float32 back map, pixel-aligned with the front.
    """

    camera: OrthoCamera
    normal_front: np.ndarray
    normal_back: np.ndarray
    _foreground: np.ndarray | None = dataclasses.field(default=None, init=False, repr=False)
    _mask_distance: np.ndarray | None = dataclasses.field(default=None, init=False, repr=False)

    def foreground(self) -> np.ndarray:
        """(H, W) bool: the person's pixels (where the front normal map is not background;
        cached)."""
        if self._foreground is None:
            self._foreground = np.abs(self.normal_front).sum(-1) > 0
        return self._foreground

    def mask_distance(self) -> np.ndarray:
        """(H, W) signed pixel distance to the clothed silhouette's boundary (cached)."""
        if self._mask_distance is None:
            self._mask_distance = signed_mask_distance(self.foreground())
        return self._mask_distance

    @classmethod
    def from_encoded(cls, camera: OrthoCamera, front_rgb: np.ndarray,
                     back_rgb: np.ndarray) -> View:
        """From 8-bit encoded normal maps (see :func:`icon.render.camera.encode_normals`)."""
        return cls(camera, decode_normals(front_rgb)[0], decode_normals(back_rgb)[0])


class BodyFeatures:
    """Feature extractor for one posed body (reused for every view and batch of points).

    Args:
        vertices: (V, 3) posed body, body frame, metres.
        faces: (F, 3) int.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.query = MeshQuery(self.vertices, self.faces)
        self.normals = vertex_normals_np(self.vertices, self.faces).astype(np.float32)
        self._depth: np.ndarray | None = None
        self._mask_distance: np.ndarray | None = None
        self._depth_key: tuple | None = None

    def _front_depth(self, camera: OrthoCamera) -> np.ndarray:
        """(H, W) body front depth for ``camera`` (the last camera's map is kept)."""
        key = (camera.rotation.tobytes(), float(camera.scale), camera.translation.tobytes(),
               int(camera.image_size))
        if self._depth_key != key:
            maps = RayCaster(self.vertices, self.faces, size=camera.image_size).render(
                "front", camera)
            self._depth = np.where(maps.mask, maps.depth, _NO_DEPTH).astype(np.float32)
            self._mask_distance = None
            self._depth_key = key
        return self._depth

    def _body_mask_distance(self, camera: OrthoCamera) -> np.ndarray:
        """(H, W) signed pixel distance to the body silhouette's boundary for ``camera``."""
        depth = self._front_depth(camera)
        if self._mask_distance is None:
            self._mask_distance = signed_mask_distance(depth > _NO_DEPTH)
        return self._mask_distance

    def __call__(self, points: np.ndarray, view: View, use_body_normal: bool = True,
                 return_visibility: bool = False, silhouette: bool = False):
        """(N, 7) float32 features of (N, 3) body-frame points in ``view`` ((N, 9) with
        the silhouette channels)."""
        points = np.asarray(points, dtype=np.float32)
        return self.from_closest(points, self.query.closest(points, sign=True), view,
                                 use_body_normal, return_visibility, silhouette)

    def from_closest(self, points: np.ndarray, cp, view: View, use_body_normal: bool = True,
                     return_visibility: bool = False, silhouette: bool = False):
        """Features from precomputed closest points (they do not depend on the view)."""
        sdf = cp.signed_distance * SDF_SCALE
        camera = view.camera
        nb = camera.rotate_normals(cp.interpolate(self.normals))
        nb /= np.maximum(np.linalg.norm(nb, axis=1, keepdims=True), 1e-9)
        pb_ndc = camera.to_ndc(cp.points.astype(np.float64))
        pb_uv = camera.to_pixels(cp.points.astype(np.float64))
        front_z = bilinear(self._front_depth(camera)[..., None], pb_uv)[:, 0]
        visible = pb_ndc[:, 2] >= front_z - VISIBILITY_EPS_NDC
        uv = camera.to_pixels(points.astype(np.float64))
        nc = np.where(visible[:, None], bilinear(view.normal_front, uv),
                      bilinear(view.normal_back, uv))
        if not use_body_normal:
            nb = np.zeros_like(nb)
        columns = [sdf[:, None], nb, nc]
        if silhouette:
            to_scaled = 2.0 / (camera.image_size * camera.scale) * SDF_SCALE  # px -> F_s units
            clip = SILHOUETTE_CLIP_M * SDF_SCALE
            for dist in (view.mask_distance(), self._body_mask_distance(camera)):
                columns.append(np.clip(bilinear(dist[..., None], uv) * to_scaled, -clip, clip))
        feats = np.concatenate(columns, axis=1).astype(np.float32)
        return (feats, visible) if return_visibility else feats
