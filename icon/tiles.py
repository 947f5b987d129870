"""Contact sheets: pictures in a grid, row by row, each with an optional label.

Every sheet of the project is made here: the segment, fit and shard sheets
(:mod:`icon.stages.preview`), the mesh sheet (:func:`icon.stages.reconstruct.mesh_sheet`)
and the evaluation's comparison picture (:func:`icon.eval.evaluate.comparison_png`).

- :func:`tile_grid`: equally sized RGB tiles -> one grid (:func:`skimage.util.montage`),
  labels drawn on the tiles, empty cells :data:`SHEET_BACKGROUND`;
- :func:`fit_tile`: an image scaled to fit a cell without distortion, centred;
- :func:`label_tile`: a text in a tile's top-left corner, white with a black outline, so
  that it reads on any picture;
- :func:`contact_sheet`: images of any sizes (arrays or files) fitted into equal cells,
  tiled and written atomically as PNG.

Images are (H, W, 3) uint8 RGB arrays.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from skimage.util import montage

from icon.io import read_image, write_image

#: background (RGB) of empty cells and of the margins around fitted images
SHEET_BACKGROUND = (40, 40, 40)
#: label text and outline colours (RGB)
LABEL_COLOUR, LABEL_OUTLINE = (255, 255, 255), (0, 0, 0)
#: the label's font scale per pixel of tile height, and its smallest scale
LABEL_SCALE_PER_PX, LABEL_MIN_SCALE = 1.0 / 400.0, 0.3


def label_tile(tile: np.ndarray, text: str) -> None:
    """Draw ``text`` in the top-left corner of ``tile`` ((H, W, 3) uint8), in place.

    The font scales with the tile's height (:data:`LABEL_SCALE_PER_PX`, at least
    :data:`LABEL_MIN_SCALE`); an empty text draws nothing.
    """
    if not text:
        return
    scale = max(tile.shape[0] * LABEL_SCALE_PER_PX, LABEL_MIN_SCALE)
    x, y = 6, int(24 * scale) + 4
    thickness = max(1, round(scale))
    # the outline is the text itself drawn around the spot: a thicker stroke would not
    # do, as OpenCV widens the glyph advance with the thickness and the copies drift apart
    for dx, dy in ((-2, 0), (2, 0), (0, -2), (0, 2), (-1, -1), (1, 1), (-1, 1), (1, -1)):
        cv2.putText(tile, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    LABEL_OUTLINE, thickness, cv2.LINE_AA)
    cv2.putText(tile, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, LABEL_COLOUR,
                thickness, cv2.LINE_AA)


def as_rgb(image: np.ndarray | str | os.PathLike) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an (H, W, 3|4) or (H, W) uint8 array or of an image file
    (alpha is dropped)."""
    a = read_image(image) if isinstance(image, (str, os.PathLike)) else np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"images must be uint8, got {a.dtype}")
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"images must be (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    return a[..., :3]


def fit_tile(image: np.ndarray, height: int, width: int,
             background: tuple[int, int, int] = SHEET_BACKGROUND) -> np.ndarray:
    """``image`` ((h, w, 3) uint8) scaled to fit a (height, width) cell without distortion
    (area-averaged when shrinking, bilinear when growing), centred on ``background``.

    Returns:
        (height, width, 3) uint8, a new array.
    """
    h, w = image.shape[:2]
    k = min(height / h, width / w)
    nh, nw = max(1, min(height, round(h * k))), max(1, min(width, round(w * k)))
    if (nh, nw) != (h, w):
        image = cv2.resize(image, (nw, nh),
                           interpolation=cv2.INTER_AREA if k < 1 else cv2.INTER_LINEAR)
    tile = np.empty((height, width, 3), dtype=np.uint8)
    tile[:] = background
    y0, x0 = (height - nh) // 2, (width - nw) // 2
    tile[y0:y0 + nh, x0:x0 + nw] = image
    return tile


def tile_grid(tiles: Sequence[np.ndarray], *, columns: int | None = None,
              labels: Sequence[str] | None = None,
              background: tuple[int, int, int] = SHEET_BACKGROUND) -> np.ndarray:
    """Equally sized tiles in a grid, row by row (:func:`skimage.util.montage`).

    Args:
        tiles: K (H, W, 3) uint8 RGB arrays, all of one size (not modified).
        columns: tiles per row (default: about square, ``ceil(sqrt(K))``).
        labels: one text per tile (:func:`label_tile`; "" for none).
        background: RGB of the cells after the last tile.

    Returns:
        (rows * H, min(columns, K) * W, 3) uint8, ``rows = ceil(K / columns)``.
    """
    if len(tiles) == 0:
        raise ValueError("a sheet needs at least one tile")
    if labels is not None and len(labels) != len(tiles):
        raise ValueError(f"{len(labels)} labels for {len(tiles)} tiles")
    shapes = {np.shape(t) for t in tiles}
    if len(shapes) != 1:
        raise ValueError(f"tiles must all have one shape, got {sorted(shapes)}")
    (shape,) = shapes
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"tiles must be (H, W, 3), got {shape}")
    stack = np.stack([np.asarray(t, dtype=np.uint8) for t in tiles])  # a copy: labels go on it
    for tile, text in zip(stack, labels or [""] * len(stack), strict=True):
        label_tile(tile, str(text))
    columns = columns or math.ceil(math.sqrt(len(stack)))
    grid = (-(-len(stack) // columns), min(columns, len(stack)))
    return montage(stack, fill=background, grid_shape=grid, channel_axis=-1)


def contact_sheet(images: Sequence[np.ndarray | str | os.PathLike], path: str | os.PathLike,
                  *, columns: int | None = None, tile_height: int | None = None,
                  labels: Sequence[str] | None = None) -> Path:
    """Images (arrays or image files) in a grid, row by row, written as one PNG.

    Every cell is ``tile_height`` pixels high (default: the first image's height) with
    the first image's aspect ratio; each image is scaled to fit its cell without
    distortion and centred (:func:`fit_tile`; the rest of the cell, and empty cells, are
    :data:`SHEET_BACKGROUND`).

    Args:
        images: (H, W, 3|4) or (H, W) uint8 arrays, or paths of image files (read as RGB;
            alpha is dropped).
        path: the PNG to write (atomically).
        columns: tiles per row (default: about square, ``ceil(sqrt(n))``).
        tile_height: pixels of each cell's height.
        labels: one text per image, drawn in its top-left corner.

    Returns:
        ``path``.
    """
    if len(images) == 0:
        raise ValueError("contact_sheet needs at least one image")
    if labels is not None and len(labels) != len(images):
        raise ValueError(f"{len(labels)} labels for {len(images)} images")
    arrays = [as_rgb(im) for im in images]
    h0, w0 = arrays[0].shape[:2]
    th = int(tile_height or h0)
    tw = max(1, round(w0 * th / h0))
    write_image(path, tile_grid([fit_tile(a, th, tw) for a in arrays], columns=columns,
                                labels=labels))
    return Path(path)
