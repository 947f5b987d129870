"""Pictures of a reconstructed mesh for a person to judge it: overlay and turntable.

- :func:`overlay_image` / :func:`overlay_png`: the mesh, grey and shaded, blended over
  the frame it was reconstructed from, to check the alignment;
- :func:`turntable_image` / :func:`turntable_png`: the mesh seen from ``views`` yaw
  angles (0, 90, 180, 270 degrees by default; 0 = the front), side by side, shaded, with
  its vertex colours, all views at one scale.

All renders use :class:`~icon.render.raycast.RayCaster` and
:func:`~icon.render.raycast.shade`; files are written atomically
(:func:`icon.io.write_image`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from icon.geometry.check import check_mesh
from icon.io import write_image
from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import RayCaster, albedo_from_vertex_colors, shade
from icon.tiles import tile_grid

#: albedo of a mesh drawn without colours (light grey, RGB in [0, 1])
MESH_GREY = (0.8, 0.8, 0.8)
#: weight of the shaded mesh over the frame in the overlay
OVERLAY_ALPHA = 0.6
#: key light, camera frame (towards the light): from the upper left, in front
LIGHT_DIR = (-0.3, 0.5, 1.0)
#: turntable background (RGB in [0, 1]) and NDC margin around the person
TURNTABLE_BACKGROUND = (1.0, 1.0, 1.0)
TURNTABLE_MARGIN = 0.05


def overlay_image(image_rgb: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                  camera: OrthoCamera, *, alpha: float = OVERLAY_ALPHA) -> np.ndarray:
    """The mesh, grey and shaded, blended over the frame (weight ``alpha``).

    Args:
        image_rgb: (S, S, 3) uint8 frame that ``camera`` sees (any S).
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int.
        camera: body frame -> NDC of the frame.

    Returns:
        (S, S, 3) uint8 RGB.
    """
    v, f = check_mesh(vertices, faces)
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[0] != img.shape[1] or img.shape[2] < 3:
        raise ValueError(f"image_rgb must be (S, S, 3), got {img.shape}")
    size = img.shape[0]
    cam = dataclasses.replace(camera, image_size=size)
    maps = RayCaster(v, f, size=size).render("front", cam)
    mesh = shade(maps, albedo_from_vertex_colors(maps, f, None, MESH_GREY),
                 light_dir=LIGHT_DIR).astype(np.float32)
    out = img[..., :3].astype(np.float32)
    out = np.where(maps.mask[..., None], alpha * mesh + (1.0 - alpha) * out, out)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def overlay_png(image_rgb: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                camera: OrthoCamera, path: str | os.PathLike, *,
                alpha: float = OVERLAY_ALPHA) -> Path:
    """Write :func:`overlay_image` to ``path`` (PNG, atomically)."""
    write_image(path, overlay_image(image_rgb, vertices, faces, camera, alpha=alpha))
    return Path(path)


def turntable_cameras(vertices: np.ndarray, views: int = 4, size: int = 512,
                      margin: float = TURNTABLE_MARGIN) -> list[OrthoCamera]:
    """Cameras orbiting the mesh at yaw ``360 * k / views`` degrees (k = 0: the front).

    They share one centre (the bounding box's) and one scale, the largest that fits the
    mesh into every view.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if views < 1:
        raise ValueError(f"views must be >= 1, got {views}")
    centre = (v.min(0) + v.max(0)) / 2
    rotations = [yaw_view(2.0 * math.pi * k / views) for k in range(views)]
    extent = 0.0
    for r in rotations:
        p = (v - centre) @ r.T
        extent = max(extent, 2.0 * float(np.abs(p[:, :2]).max()))
    extent = max(extent, 1e-9)
    return [OrthoCamera.fit(v, rotation=r, image_size=size, margin=margin, center=centre,
                            extent=extent) for r in rotations]


def turntable_image(vertices: np.ndarray, faces: np.ndarray,
                    colours: np.ndarray | None = None, *, views: int = 4,
                    size: int = 512) -> np.ndarray:
    """The mesh from ``views`` yaw angles side by side, shaded, with its vertex colours.

    Args:
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int.
        colours: (V, 3|4) uint8 (or float in [0, 1]) vertex colours; None = grey.
        views: number of views, evenly spaced in yaw, the first from the front.
        size: pixels of each (square) view.

    Returns:
        (size, views * size, 3) uint8 RGB on a white background.
    """
    v, f = check_mesh(vertices, faces)
    if colours is not None and len(colours) != len(v):
        raise ValueError(f"colours must have one row per vertex ({len(v)}), got {len(colours)}")
    caster = RayCaster(v, f, size=size)
    tiles = []
    for cam in turntable_cameras(v, views, size):
        maps = caster.render("front", cam)
        albedo = albedo_from_vertex_colors(maps, f, colours, MESH_GREY)
        tiles.append(shade(maps, albedo, light_dir=LIGHT_DIR,
                           background=TURNTABLE_BACKGROUND))
    return tile_grid(tiles, columns=len(tiles))


def turntable_png(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray | None,
                  path: str | os.PathLike, views: int = 4, *, size: int = 512) -> Path:
    """Write :func:`turntable_image` to ``path`` (PNG, atomically)."""
    write_image(path, turntable_image(vertices, faces, colours, views=views, size=size))
    return Path(path)
