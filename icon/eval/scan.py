"""A real clothed-human scan with PIFu-style renders: reading it into the project's frames.

The real-data benchmark (:mod:`icon.bench.real`) measures the pipeline on a scan folder
laid out as PIFu's renderer leaves it (``../shared/real/scans/<name>/``)::

    <name>_30k.obj        the scan: centimetres, Y up, the person faces +Z
    cameras.json          per yaw (degrees, "0", "45", ...): PIFu's orthographic camera
                          {ortho_ratio, scale, center (3,) cm, R (3, 3)}
    views/render_YYY.jpg  512 x 512 RGB renders (black background)
    views/mask_YYY.png    their person masks

Two conventions are named here once:

- **Scan frame -> body frame** (:data:`SCAN_TO_BODY`, :data:`M_PER_CM`,
  :func:`scan_to_body`): the scan's X (the subject's left, as ours), Y (up) and Z (the
  direction the person faces) become our X, Z and -Y, in metres: ``p_body = M_PER_CM *
  SCAN_TO_BODY @ p_scan``. The origin is kept (the scan's feet are near height 0).
- **PIFu's camera** (:func:`pifu_camera`): a scan point p (cm) is seen at
  ``q = R @ (p - center)``, pixel ``u = W/2 + q.x * scale / ortho_ratio``,
  ``v = W/2 - q.y * scale / ortho_ratio`` (u right, v down, the project's pixel
  convention), depth ``q.z`` towards the camera. With ``k = scale / (ortho_ratio * W/2)``
  NDC units per centimetre that is exactly :class:`~icon.render.camera.OrthoCamera`
  ``p_ndc = s R' p_body + t`` with ``R' = R @ SCAN_TO_BODY^T``, ``s = k / M_PER_CM`` and
  ``t = -k R @ center`` (x right, y up, z towards the viewer: NDC z is PIFu's depth
  times k). :func:`icon.segment.crop_camera` composes it with a person crop.

Nothing read here may be committed to the project or trained on: the scan is for
measuring only.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import trimesh

from icon.io import read_image
from icon.render.camera import OrthoCamera

#: scan axes (X left, Y up, Z forward) -> body axes (X left, Z up, -Y forward)
SCAN_TO_BODY = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: the scan's unit is the centimetre
M_PER_CM = 0.01
#: file names inside a scan folder
CAMERAS_JSON = "cameras.json"
VIEWS_DIR = "views"
RENDER_NAME, MASK_NAME = "render_{yaw:03d}.jpg", "mask_{yaw:03d}.png"


def scan_to_body(points_cm: np.ndarray) -> np.ndarray:
    """(..., 3) scan points (cm, Y up, facing +Z) -> (..., 3) float64 body frame, metres."""
    p = np.asarray(points_cm, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got {p.shape}")
    return M_PER_CM * p @ SCAN_TO_BODY.T


def pifu_camera(entry: dict, image_size: int = 512) -> OrthoCamera:
    """PIFu's orthographic camera of one view as an :class:`OrthoCamera` from the body
    frame (metres) to the NDC of the ``image_size`` render (see the module docstring).

    Args:
        entry: ``{"ortho_ratio", "scale", "center" (3,) cm, "R" (3, 3)}`` of cameras.json.
        image_size: the render's side, pixels.
    """
    r = np.asarray(entry["R"], dtype=np.float64)
    center = np.asarray(entry["center"], dtype=np.float64)
    if r.shape != (3, 3) or center.shape != (3,):
        raise ValueError(f"a PIFu camera has R (3, 3) and center (3,), got {r.shape}, "
                         f"{center.shape}")
    if abs(np.linalg.det(r) - 1.0) > 1e-6 or np.abs(r @ r.T - np.eye(3)).max() > 1e-6:
        raise ValueError("the PIFu camera's R is not a rotation")
    k = float(entry["scale"]) / (float(entry["ortho_ratio"]) * image_size / 2.0)  # NDC/cm
    return OrthoCamera(rotation=r @ SCAN_TO_BODY.T, scale=k / M_PER_CM,
                       translation=-k * (r @ center), image_size=int(image_size))


@dataclasses.dataclass
class ScanView:
    """One rendered view of the scan.

    Attributes:
        yaw_deg: the view's yaw, degrees (PIFu's R turns the scan by it about its Y).
        rgb: (S, S, 3) uint8 render; mask: (S, S) bool its person mask.
        camera: body frame (metres) -> NDC of the render (:func:`pifu_camera`).
    """

    yaw_deg: int
    rgb: np.ndarray
    mask: np.ndarray
    camera: OrthoCamera


@dataclasses.dataclass
class RealScan:
    """A scan in the body frame and its views.

    Attributes:
        name: the folder's name.
        vertices: (V, 3) float64, body frame, metres; faces: (F, 3) int64 (not watertight:
            use point samples and point-to-surface distances, never occupancy).
        views: by yaw (degrees), in increasing order.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    views: dict[int, ScanView]


def read_cameras(path: str | os.PathLike, image_size: int = 512) -> dict[int, OrthoCamera]:
    """cameras.json -> {yaw degrees: :func:`pifu_camera`}, in increasing yaw."""
    data = json.loads(Path(path).read_text())
    return {int(k): pifu_camera(v, image_size) for k, v in
            sorted(data.items(), key=lambda kv: int(kv[0]))}


def read_scan(folder: str | os.PathLike, yaws: list[int] | None = None) -> RealScan:
    """Read a scan folder (see the module docstring) into the body frame.

    Args:
        folder: the scan folder (holds exactly one ``*.obj``, ``cameras.json``, ``views/``).
        yaws: the views to read (default: every yaw of cameras.json).

    Raises:
        FileNotFoundError: a file is missing (names it).
    """
    folder = Path(folder)
    objs = sorted(folder.glob("*.obj"))
    if len(objs) != 1:
        raise FileNotFoundError(f"{folder}: expected one scan .obj, found {len(objs)}")
    mesh = trimesh.load(str(objs[0]), process=False, force="mesh")
    # the OBJ's texture seams split vertices; the surface is one piece across them
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    cameras = read_cameras(folder / CAMERAS_JSON)
    wanted = list(cameras) if yaws is None else [int(y) for y in yaws]
    views = {}
    for yaw in wanted:
        if yaw not in cameras:
            raise ValueError(f"{folder}: no camera for yaw {yaw} (have {list(cameras)})")
        rgb = read_image(folder / VIEWS_DIR / RENDER_NAME.format(yaw=yaw))
        mask = read_image(folder / VIEWS_DIR / MASK_NAME.format(yaw=yaw))
        mask = (mask if mask.ndim == 2 else mask[..., 0]) > 127
        if rgb.shape[:2] != mask.shape or rgb.shape[0] != cameras[yaw].image_size:
            raise ValueError(f"{folder}: view {yaw} has render {rgb.shape}, mask {mask.shape}, "
                             f"camera {cameras[yaw].image_size} px")
        views[yaw] = ScanView(yaw, np.ascontiguousarray(rgb[..., :3]), mask, cameras[yaw])
    return RealScan(name=folder.name, vertices=scan_to_body(mesh.vertices),
                    faces=np.asarray(mesh.faces, dtype=np.int64), views=views)


def yaw_rotation_deg(yaw_deg: float) -> np.ndarray:
    """PIFu's R of a yaw (degrees): the scan turned about its Y axis (for tests)."""
    a = math.radians(yaw_deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0],
                     [-math.sin(a), 0.0, math.cos(a)]])
