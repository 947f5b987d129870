"""Contact sheets: one picture per subject that shows what a stage produced (tiled and
labelled by :mod:`icon.tiles`)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from icon.image import resize_square
from icon.io import read_image, write_image
from icon.stages.hps import OVERLAY_SUFFIX, SOURCE_USER, read_fit_index
from icon.stages.per_frame import MESH_OVERLAY, TURNTABLE
from icon.stages.segment import read_segment_index
from icon.synth.shards import Shard
from icon.tiles import as_rgb, contact_sheet, fit_tile, tile_grid

#: RGB of the checkerboard behind transparent pixels, and of skipped-frame tiles
CHECKER = ((205, 205, 205), (170, 170, 170))
SKIPPED_TILE = (60, 30, 30)
CHECKER_CELL = 16
#: tiles per sample row of the shard sheet (RGB, mask, four normal maps)
SHARD_COLUMNS = 6


def _checker(size: int) -> np.ndarray:
    yy, xx = np.mgrid[:size, :size] // CHECKER_CELL
    board = np.where(((yy + xx) % 2 == 0)[..., None], CHECKER[0], CHECKER[1])
    return board.astype(np.uint8)


def _skipped(size: int) -> np.ndarray:
    """A (size, size, 3) tile of :data:`SKIPPED_TILE`, for a frame without a picture."""
    tile = np.empty((size, size, 3), dtype=np.uint8)
    tile[:] = SKIPPED_TILE
    return tile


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
    segment_dir = Path(segment_dir)
    index = read_segment_index(segment_dir)
    records = index["frames"]
    if not records:
        raise ValueError(f"{segment_dir}: the segment index lists no frames")
    board = _checker(tile)
    tiles, labels = [], []
    for rec in records:
        if rec["kept"]:
            rgba = read_image(segment_dir / f"{rec['frame']}.png", keep_alpha=True)
            rgba = cv2.resize(rgba, (tile, tile), interpolation=cv2.INTER_AREA)
            alpha = rgba[..., 3:4].astype(np.float32) / 255.0
            tiles.append((rgba[..., :3] * alpha + board * (1.0 - alpha)).astype(np.uint8))
            labels.append(rec["frame"])
        else:
            tiles.append(_skipped(tile))
            labels.append(f"{rec['frame']} skipped")
    write_image(out_path, tile_grid(tiles, columns=columns, labels=labels))
    return Path(out_path)


def shard_contact_sheet(shard_path: str | os.PathLike, out_path: str | os.PathLike, *,
                        max_rows: int = 12, tile: int = 160) -> Path:
    """One row per sample (up to ``max_rows``, spread over the shard): RGB, mask, clothed
    normals front and back, body normals front and back; the RGB tile labelled with the
    pose family and the view's yaw. Written atomically as PNG."""
    shard = Shard(shard_path)
    n = len(shard)
    if n == 0:
        raise ValueError(f"{shard_path}: the shard holds no samples")
    picks = np.unique(np.linspace(0, n - 1, min(n, max_rows)).astype(int))
    tiles, labels = [], []
    for i in picks:
        s = shard.sample(int(i))
        mask = s["mask"].astype(np.uint8) * 255
        row = [s["rgb"], mask, s["normal_front"], s["normal_back"], s["body_normal_front"],
               s["body_normal_back"]]
        tiles += [fit_tile(as_rgb(t), tile, tile) for t in row]
        meta = shard.manifest["subjects"][s["meta"]["subject"]]
        labels += [f"{meta['pose_family']} {math.degrees(s['meta']['yaw']):.0f}deg"]
        labels += [""] * (len(row) - 1)
    shard.close()
    write_image(out_path, tile_grid(tiles, columns=SHARD_COLUMNS, labels=labels))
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
    fit_dir = Path(fit_dir)
    index = read_fit_index(fit_dir)
    records = index["frames"]
    if not records and index.get("error"):  # icon.stages.hps.write_failed_fit
        write_image(out_path, tile_grid([_skipped(tile)], labels=["no frame fitted"]))
        return Path(out_path)
    if not records:
        raise ValueError(f"{fit_dir}: the fit index lists no frames")
    tiles, labels = [], []
    for rec in records:
        if rec["ok"]:
            img = read_image(fit_dir / f"{rec['frame']}{OVERLAY_SUFFIX}")
            tiles.append(fit_tile(img, tile, tile))
            user = rec.get("source") == SOURCE_USER
            labels.append(f"{rec['frame']} user" if user else rec["frame"])
        else:
            tiles.append(_skipped(tile))
            labels.append(f"{rec['frame']} not fitted")
    write_image(out_path, tile_grid(tiles, columns=columns, labels=labels))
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
