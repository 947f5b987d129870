"""Pictures of a reconstructed mesh for a person to judge it: overlay, turntable, sheet.

- :func:`overlay_image` / :func:`overlay_png`: the mesh, grey and shaded, blended over
  the frame it was reconstructed from, to check the alignment;
- :func:`turntable_image` / :func:`turntable_png`: the mesh seen from ``views`` yaw
  angles (0, 90, 180, 270 degrees by default; 0 = the front), side by side, shaded, with
  its vertex colours, all views at one scale;
- :func:`contact_sheet`: any images (arrays or files) in a labelled grid.

All renders use :class:`~icon.render.raycast.RayCaster` and
:func:`~icon.render.raycast.shade`; files are written atomically
(:func:`icon.io.write_image`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from icon.io import read_image, write_image
from icon.render.camera import OrthoCamera, yaw_view

#: albedo of a mesh drawn without colours (light grey, RGB in [0, 1])
MESH_GREY = (0.8, 0.8, 0.8)
#: weight of the shaded mesh over the frame in the overlay
OVERLAY_ALPHA = 0.6
#: key light, camera frame (towards the light): from the upper left, in front
LIGHT_DIR = (-0.3, 0.5, 1.0)
#: turntable background (RGB in [0, 1]) and NDC margin around the person
TURNTABLE_BACKGROUND = (1.0, 1.0, 1.0)
TURNTABLE_MARGIN = 0.05
#: contact-sheet background and label colours (RGB uint8)
SHEET_BACKGROUND = (40, 40, 40)
LABEL_COLOUR, LABEL_OUTLINE = (255, 255, 255), (0, 0, 0)


def _check_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must be (F, 3), got {f.shape}")
    return v, f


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
    from icon.render.raycast import RayCaster, albedo_from_vertex_colors, shade

    v, f = _check_mesh(vertices, faces)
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
    from icon.render.raycast import RayCaster, albedo_from_vertex_colors, shade

    v, f = _check_mesh(vertices, faces)
    if colours is not None and len(colours) != len(v):
        raise ValueError(f"colours must have one row per vertex ({len(v)}), got {len(colours)}")
    caster = RayCaster(v, f, size=size)
    tiles = []
    for cam in turntable_cameras(v, views, size):
        maps = caster.render("front", cam)
        albedo = albedo_from_vertex_colors(maps, f, colours, MESH_GREY)
        tiles.append(shade(maps, albedo, light_dir=LIGHT_DIR,
                           background=TURNTABLE_BACKGROUND))
    return np.concatenate(tiles, axis=1)


def turntable_png(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray | None,
                  path: str | os.PathLike, views: int = 4, *, size: int = 512) -> Path:
    """Write :func:`turntable_image` to ``path`` (PNG, atomically)."""
    write_image(path, turntable_image(vertices, faces, colours, views=views, size=size))
    return Path(path)


def _label(tile: np.ndarray, text: str) -> None:
    import cv2

    scale = max(tile.shape[0] / 400.0, 0.3)
    x, y = 6, int(24 * scale) + 4
    thickness = max(1, round(scale))
    # the outline is the text itself drawn around the spot: a thicker stroke would not
    # do, as OpenCV widens the glyph advance with the thickness and the copies drift apart
    for dx, dy in ((-2, 0), (2, 0), (0, -2), (0, 2), (-1, -1), (1, 1), (-1, 1), (1, -1)):
        cv2.putText(tile, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    LABEL_OUTLINE, thickness, cv2.LINE_AA)
    cv2.putText(tile, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, LABEL_COLOUR,
                thickness, cv2.LINE_AA)


def contact_sheet(images: Sequence[np.ndarray | str | os.PathLike], path: str | os.PathLike,
                  *, columns: int | None = None, tile_height: int | None = None,
                  labels: Sequence[str] | None = None) -> Path:
    """Images (arrays or image files) in a grid, row by row, written as one PNG.

    Every cell is ``tile_height`` pixels high (default: the first image's height) with
    the first image's aspect ratio; each image is scaled to fit its cell without
    distortion and centred (the rest of the cell, and empty cells, are
    :data:`SHEET_BACKGROUND`).

    Args:
        images: (H, W, 3|4) or (H, W) uint8 arrays, or paths of image files (read as RGB;
            alpha is dropped).
        path: the PNG to write.
        columns: tiles per row (default: about square, ``ceil(sqrt(n))``).
        labels: one text per image, drawn in its top-left corner.

    Returns:
        ``path``.
    """
    import cv2

    if len(images) == 0:
        raise ValueError("contact_sheet needs at least one image")
    if labels is not None and len(labels) != len(images):
        raise ValueError(f"{len(labels)} labels for {len(images)} images")
    arrays = []
    for im in images:
        a = read_image(im) if isinstance(im, (str, os.PathLike)) else np.asarray(im)
        if a.dtype != np.uint8:
            raise ValueError(f"images must be uint8, got {a.dtype}")
        if a.ndim == 2:
            a = np.repeat(a[..., None], 3, axis=2)
        arrays.append(a[..., :3])
    columns = columns or math.ceil(math.sqrt(len(arrays)))
    rows = -(-len(arrays) // columns)
    h0, w0 = arrays[0].shape[:2]
    th = int(tile_height or h0)
    tw = max(1, round(w0 * th / h0))
    sheet = np.empty((rows * th, min(columns, len(arrays)) * tw, 3), dtype=np.uint8)
    sheet[:] = SHEET_BACKGROUND
    for i, a in enumerate(arrays):
        r, c = divmod(i, columns)
        h, w = a.shape[:2]
        k = min(th / h, tw / w)
        nh, nw = max(1, min(th, round(h * k))), max(1, min(tw, round(w * k)))
        if (nh, nw) != (h, w):
            a = cv2.resize(a, (nw, nh), interpolation=cv2.INTER_AREA if k < 1
                           else cv2.INTER_LINEAR)
        tile = np.empty((th, tw, 3), dtype=np.uint8)
        tile[:] = SHEET_BACKGROUND
        y0, x0 = (th - nh) // 2, (tw - nw) // 2
        tile[y0:y0 + nh, x0:x0 + nw] = a
        if labels is not None:
            _label(tile, str(labels[i]))
        sheet[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = tile
    write_image(path, sheet)
    return Path(path)
