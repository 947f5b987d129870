"""Contact sheets: one picture per subject that shows what a stage produced."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from icon.io import read_image, write_image
from icon.stages.per_frame import MESH_OVERLAY, TURNTABLE
from icon.stages.segment import read_segment_index

#: RGB of the checkerboard behind transparent pixels, and of skipped-frame tiles
CHECKER = ((205, 205, 205), (170, 170, 170))
SKIPPED_TILE = (60, 30, 30)
LABEL_COLOR = (255, 255, 255)
CHECKER_CELL = 16


def _checker(size: int) -> np.ndarray:
    yy, xx = np.mgrid[:size, :size] // CHECKER_CELL
    board = np.where(((yy + xx) % 2 == 0)[..., None], CHECKER[0], CHECKER[1])
    return board.astype(np.uint8)


def _label(tile: np.ndarray, text: str) -> None:
    import cv2

    scale = tile.shape[0] / 400.0
    org = (6, int(30 * scale) + 4)
    for color, thickness in (((0, 0, 0), 4), (LABEL_COLOR, 1)):
        cv2.putText(tile, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, thickness,
                    cv2.LINE_AA)


def segment_contact_sheet(segment_dir: str | os.PathLike, out_path: str | os.PathLike, *,
                          columns: int = 6, tile: int = 192) -> Path:
    """Grid of a subject's person crops (over a checkerboard where transparent).

    Kept frames show their crop with the frame id; skipped frames a dark tile with the
    reason. Written atomically as PNG.

    Args:
        segment_dir: output folder of the segment stage (with ``index.json``).
        out_path: the PNG to write.
        columns: tiles per row.
        tile: tile side in pixels.
    """
    import cv2

    segment_dir = Path(segment_dir)
    index = read_segment_index(segment_dir)
    records = index["frames"]
    if not records:
        raise ValueError(f"{segment_dir}: the segment index lists no frames")
    rows = -(-len(records) // columns)
    sheet = np.zeros((rows * tile, min(columns, len(records)) * tile, 3), dtype=np.uint8)
    board = _checker(tile)
    for i, rec in enumerate(records):
        r, c = divmod(i, columns)
        if rec["kept"]:
            rgba = read_image(segment_dir / f"{rec['frame']}.png", keep_alpha=True)
            rgba = cv2.resize(rgba, (tile, tile), interpolation=cv2.INTER_AREA)
            alpha = rgba[..., 3:4].astype(np.float32) / 255.0
            img = (rgba[..., :3] * alpha + board * (1.0 - alpha)).astype(np.uint8)
            _label(img, rec["frame"])
        else:
            img = np.empty((tile, tile, 3), dtype=np.uint8)
            img[:] = SKIPPED_TILE
            _label(img, f"{rec['frame']} skipped")
        sheet[r * tile:(r + 1) * tile, c * tile:(c + 1) * tile] = img
    write_image(out_path, sheet)
    return Path(out_path)


def shard_contact_sheet(shard_path: str | os.PathLike, out_path: str | os.PathLike, *,
                        max_rows: int = 12, tile: int = 160) -> Path:
    """One row per sample (up to ``max_rows``, spread over the shard): RGB, mask, clothed
    normals front and back, body normals front and back. Written atomically as PNG."""
    import cv2

    from icon.synth.shards import Shard

    shard = Shard(shard_path)
    n = len(shard)
    if n == 0:
        raise ValueError(f"{shard_path}: the shard holds no samples")
    picks = np.unique(np.linspace(0, n - 1, min(n, max_rows)).astype(int))
    rows = []
    for i in picks:
        s = shard.sample(int(i))
        mask = np.repeat((s["mask"].astype(np.uint8) * 255)[..., None], 3, axis=2)
        tiles = [s["rgb"], mask, s["normal_front"], s["normal_back"], s["body_normal_front"],
                 s["body_normal_back"]]
        tiles = [cv2.resize(t, (tile, tile), interpolation=cv2.INTER_AREA) for t in tiles]
        meta = shard.manifest["subjects"][s["meta"]["subject"]]
        _label(tiles[0], f"{meta['pose_family']} {s['meta']['yaw'] * 57.2958:.0f}deg")
        rows.append(np.concatenate(tiles, axis=1))
    shard.close()
    write_image(out_path, np.concatenate(rows, axis=0))
    return Path(out_path)


def fit_contact_sheet(fit_dir: str | os.PathLike, out_path: str | os.PathLike, *,
                      columns: int = 6, tile: int = 192) -> Path:
    """Grid of a subject's body-fit overlays (fitted body's normals over the crop, detected
    landmarks as dots, fitted keypoints as crosses), labelled with the frame id.

    Frames that were not fitted get a dark tile with the frame id and "not fitted" (the
    reason is in the fit folder's ``index.json``); a subject with none fitted
    (:func:`icon.stages.hps.write_failed_fit`) one tile "no frame fitted". Written
    atomically as PNG.

    Args:
        fit_dir: output folder of the fit_body stage (with ``index.json``).
        out_path: the PNG to write.
        columns: tiles per row.
        tile: tile side in pixels.
    """
    import cv2

    from icon.stages.hps import OVERLAY_SUFFIX, SOURCE_USER, read_fit_index

    fit_dir = Path(fit_dir)
    index = read_fit_index(fit_dir)
    records = index["frames"]
    if not records and index.get("error"):  # icon.stages.hps.write_failed_fit
        img = np.empty((tile, tile, 3), dtype=np.uint8)
        img[:] = SKIPPED_TILE
        _label(img, "no frame fitted")
        write_image(out_path, img)
        return Path(out_path)
    if not records:
        raise ValueError(f"{fit_dir}: the fit index lists no frames")
    rows = -(-len(records) // columns)
    sheet = np.zeros((rows * tile, min(columns, len(records)) * tile, 3), dtype=np.uint8)
    for i, rec in enumerate(records):
        r, c = divmod(i, columns)
        if rec["ok"]:
            img = read_image(fit_dir / f"{rec['frame']}{OVERLAY_SUFFIX}")
            img = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_AREA)
            user = rec.get("source") == SOURCE_USER
            _label(img, f"{rec['frame']} user" if user else rec["frame"])
        else:
            img = np.empty((tile, tile, 3), dtype=np.uint8)
            img[:] = SKIPPED_TILE
            _label(img, f"{rec['frame']} not fitted")
        sheet[r * tile:(r + 1) * tile, c * tile:(c + 1) * tile] = img
    write_image(out_path, sheet)
    return Path(out_path)


def mesh_sheet(coloured_dirs: Sequence[str | os.PathLike], out_path: str | os.PathLike, *,
               labels: Sequence[str] | None = None, tile_height: int = 192) -> Path:
    """One picture of a subject's meshes: per frame, the mesh over its crop next to its
    turntable, in a roughly square grid.

    Args:
        coloured_dirs: output folders of :func:`~icon.stages.colour.colour_frame`, in frame
            order.
        out_path: the PNG to write (atomically).
        labels: one text per frame (default: the folders' names, i.e. the frame ids).
        tile_height: pixels of each frame's row.
    """
    from icon.post.views import contact_sheet
    from icon.refine.infer import resize_square

    dirs = [Path(d) for d in coloured_dirs]
    if not dirs:
        raise ValueError("mesh_sheet: no frames")
    tiles = []
    for d in dirs:
        turntable = read_image(d / TURNTABLE)
        overlay = resize_square(read_image(d / MESH_OVERLAY), turntable.shape[0])
        tiles.append(np.concatenate([overlay, turntable], axis=1))
    aspect = tiles[0].shape[1] / tiles[0].shape[0]
    columns = max(1, round(math.sqrt(len(tiles) / aspect)))
    return contact_sheet(tiles, out_path, columns=columns, tile_height=tile_height,
                         labels=list(labels) if labels is not None else [d.name for d in dirs])
