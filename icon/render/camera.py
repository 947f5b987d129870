"""The camera and every image-space convention of the project, named once.

Frames
------
- **Body frame**: metres, Z up, the body faces -Y, the subject's left is +X
  (see :mod:`icon.body.model`).
- **Camera frame (NDC)**: the paper's weak-perspective / orthographic camera. x to the
  image right, y to the image top, z towards the viewer (right-handed). The person is
  normalised into the [-1, 1] cube: ``p_ndc = scale * R @ p_body + t``. For the default
  front view, ``R = FRONT_VIEW`` maps body (X, Y, Z) to camera (X, Z, -Y): the camera
  stands in front of the person (at -Y) looking at them, so their left (+X) is on the
  image's right. Depth is ``z_ndc``: larger is closer to the viewer.
- **Pixels**: (u, v) with u the column (right) and v the row (down); pixel (i, j) covers
  [i, i+1) x [j, j+1) and its centre is (i + 0.5, j + 0.5). NDC x = -1 is the left
  edge of the image and y = +1 its top edge: ``u = (x + 1) * W / 2``,
  ``v = (1 - y) * H / 2``.

Normal maps
-----------
Normals are unit vectors in the camera frame. Stored as 8-bit RGB with
``rgb = round((n + 1) / 2 * 255)``; background pixels are (0, 0, 0), which no unit
normal encodes to (it would need n = (-1, -1, -1)). A normal facing the viewer is
(128, 128, 255), light blue.

The BACK map is what a camera behind the person would see, but stored pixel-aligned
with the front map: pixel (i, j) of both maps lies on the same viewing ray, so a 3D point
projects to the same pixel in both, and one projection serves both maps. Its normals are
expressed in the FRONT camera frame too (so they mostly have z < 0). It is not mirrored.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

#: body (X, Y, Z) -> camera (X, Z, -Y): looking at the body's front.
FRONT_VIEW = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

#: (3, 3) float64 rotation, body frame (metres, Z up, faces -Y, left +X) -> glTF frame
#: (metres, Y up, faces +Z, left +X): -90 degrees about X, ``(x, y, z) -> (x, z, -y)``,
#: ``p_gltf = GLTF_FROM_BODY @ p_body``. The same rotation as :data:`FRONT_VIEW` (a glTF
#: viewer's default camera looks down -Z at the front), used by every ``.glb`` writer.
GLTF_FROM_BODY = FRONT_VIEW.copy()

#: The paper's image size.
DEFAULT_IMAGE_SIZE = 512

#: Value of background pixels in an encoded normal map.
NORMAL_BACKGROUND = 0


def yaw_view(yaw: float) -> np.ndarray:
    """Body->camera rotation for a camera that has orbited ``yaw`` radians around the body.

    ``yaw = 0`` is :data:`FRONT_VIEW`; ``yaw = pi/2`` looks at the subject's left side
    (the camera has moved to +X). Equivalently, the body is turned by ``-yaw`` about Z.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    turn_body = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # Rz(-yaw)
    return FRONT_VIEW @ turn_body


@dataclasses.dataclass
class OrthoCamera:
    """Weak-perspective camera: ``p_ndc = scale * rotation @ p_body + translation``.

    Attributes:
        rotation: (3, 3) body -> camera rotation.
        scale: NDC units per metre.
        translation: (3,) NDC offset.
        image_size: output images are ``image_size`` x ``image_size`` pixels.
    """

    rotation: np.ndarray = dataclasses.field(default_factory=lambda: FRONT_VIEW.copy())
    scale: float = 1.0
    translation: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    image_size: int = DEFAULT_IMAGE_SIZE

    @classmethod
    def fit(cls, vertices_body: np.ndarray, *, rotation: np.ndarray = FRONT_VIEW,
            image_size: int = DEFAULT_IMAGE_SIZE, margin: float = 0.1,
            center: np.ndarray | None = None, extent: float | None = None) -> OrthoCamera:
        """A camera that centres a body's bounding box and fits it into [-1+margin, 1-margin].

        Args:
            vertices_body: (V, 3) body-frame points, metres.
            margin: NDC margin left on the limiting side.
            center: (3,) body-frame point to map to the image centre (default: bbox centre).
            extent: metres that span ``2 * (1 - margin)`` NDC (default: the bbox's largest
                side in the image plane). Fix it to keep the scale constant over a video.
        """
        pts = np.asarray(vertices_body, dtype=np.float64) @ np.asarray(rotation).T
        lo, hi = pts.min(0), pts.max(0)
        if center is None:
            c_cam = (lo + hi) / 2
        else:
            c_cam = np.asarray(rotation) @ np.asarray(center, dtype=np.float64)
        if extent is None:
            extent = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        scale = 2.0 * (1.0 - margin) / extent
        return cls(rotation=np.array(rotation, dtype=np.float64), scale=scale,
                   translation=-scale * c_cam, image_size=image_size)

    def to_ndc(self, points):
        """Body frame -> NDC camera frame. points: (..., 3) numpy or torch (keeps type)."""
        if isinstance(points, torch.Tensor):
            r = torch.as_tensor(self.rotation, dtype=points.dtype, device=points.device)
            t = torch.as_tensor(self.translation, dtype=points.dtype, device=points.device)
            return self.scale * points @ r.T + t
        return self.scale * np.asarray(points) @ self.rotation.T + self.translation

    def from_ndc(self, points):
        """NDC camera frame -> body frame (inverse of :meth:`to_ndc`)."""
        if isinstance(points, torch.Tensor):
            r = torch.as_tensor(self.rotation, dtype=points.dtype, device=points.device)
            t = torch.as_tensor(self.translation, dtype=points.dtype, device=points.device)
            return (points - t) @ r / self.scale
        return (np.asarray(points) - self.translation) @ self.rotation / self.scale

    def rotate_normals(self, normals):
        """Body-frame directions -> camera-frame directions (rotation only)."""
        if isinstance(normals, torch.Tensor):
            return normals @ torch.as_tensor(self.rotation, dtype=normals.dtype,
                                             device=normals.device).T
        return np.asarray(normals) @ self.rotation.T

    def to_pixels(self, points):
        """Body frame -> (..., 2) continuous pixel coordinates (u right, v down)."""
        ndc = self.to_ndc(points)
        return ndc_to_pixel(ndc[..., :2], self.image_size)

    def as_dict(self) -> dict:
        return {"rotation": self.rotation.tolist(), "scale": float(self.scale),
                "translation": self.translation.tolist(), "image_size": int(self.image_size)}

    @classmethod
    def from_dict(cls, d: dict) -> OrthoCamera:
        return cls(rotation=np.asarray(d["rotation"], dtype=np.float64), scale=float(d["scale"]),
                   translation=np.asarray(d["translation"], dtype=np.float64),
                   image_size=int(d["image_size"]))


def ndc_to_pixel(xy, size: int):
    """(..., 2) NDC x, y -> continuous pixel (u, v); numpy or torch."""
    u = (xy[..., 0] + 1.0) * (size / 2.0)
    v = (1.0 - xy[..., 1]) * (size / 2.0)
    if isinstance(xy, torch.Tensor):
        return torch.stack([u, v], dim=-1)
    return np.stack([u, v], axis=-1)


def pixel_to_ndc(uv, size: int):
    """(..., 2) continuous pixel (u, v) -> NDC x, y; numpy or torch."""
    x = uv[..., 0] * (2.0 / size) - 1.0
    y = 1.0 - uv[..., 1] * (2.0 / size)
    if isinstance(uv, torch.Tensor):
        return torch.stack([x, y], dim=-1)
    return np.stack([x, y], axis=-1)


def pixel_centers_ndc(size: int) -> np.ndarray:
    """(size, size, 2) float64 NDC (x, y) of every pixel centre, indexed [row, column]."""
    c = np.arange(size) + 0.5
    u, v = np.meshgrid(c, c)  # u varies along columns, v along rows
    return pixel_to_ndc(np.stack([u, v], axis=-1), size)


def encode_normals(normals: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) unit normals (camera frame) -> (H, W, 3) uint8 RGB; background 0.

    Args:
        normals: float, camera frame; need not be exactly unit length.
        mask: (H, W) bool foreground; default: pixels whose normal is non-zero.
    """
    normals = np.asarray(normals, dtype=np.float64)
    if mask is None:
        mask = np.linalg.norm(normals, axis=-1) > 0
    rgb = np.clip(np.rint((normals + 1.0) * 127.5), 0, 255).astype(np.uint8)
    rgb[~mask] = NORMAL_BACKGROUND
    return rgb


def decode_normals(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 normal map -> ((H, W, 3) float32 unit normals, (H, W) bool mask)."""
    rgb = np.asarray(rgb)
    mask = np.any(rgb[..., :3] != NORMAL_BACKGROUND, axis=-1)
    n = rgb[..., :3].astype(np.float32) / 127.5 - 1.0
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(mask[..., None], n / np.maximum(norm, 1e-6), 0.0).astype(np.float32)
    return n, mask
