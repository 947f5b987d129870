"""Stage ``segment``: find the person in each frame and cut a square RGBA crop around it.

The frame-level work (finding the person, the crop and its pixel convention, the crop's
camera) is :mod:`icon.segment`'s; this module runs it over a subject's frames.

Output folder (written atomically)::

    out_dir/
      000012.png ...   (size, size, 4) uint8 RGBA per kept frame: RGB of the source
                       everywhere (black outside the frame), alpha 255 on the person
                       (largest connected component of the mask), 0 elsewhere
      index.json       see :func:`segment_frames`
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

from icon.errors import UserError
from icon.io import atomic_directory, read_image, read_json, write_image, write_json
from icon.segment import CROP_MARGIN, PIXEL_CONVENTION, create_segmenter, segment_image
from icon.stages.frames import FRAME_EXT, read_frames_index

log = logging.getLogger(__name__)

#: Name of the per-subject index inside the output folder.
SEGMENT_INDEX = "index.json"


class SegmentError(UserError):
    """The frames folder given to the segment stage is missing or inconsistent."""


def read_segment_index(segment_dir: str | os.PathLike) -> dict[str, Any]:
    """Read ``index.json`` of a segment folder written by :func:`segment_frames`."""
    path = Path(segment_dir) / SEGMENT_INDEX
    if not path.is_file():
        raise SegmentError(f"{path} not found: {segment_dir} is not an output of the "
                           "segment stage")
    return read_json(path)


def segment_frames(
    frames_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    size: int = 512,
    margin: float = CROP_MARGIN,
    threshold: float = 0.5,
    min_area: float = 0.005,
) -> dict[str, Any]:
    """Segment the person in every frame of ``frames_dir`` and write square RGBA crops.

    One MediaPipe Pose (``static_image_mode``, complexity 1, segmentation on) serves all
    frames. Per frame (:func:`icon.segment.segment_image`): threshold the segmentation
    probability (``>= threshold``), keep the largest connected component, take its bbox
    and the :func:`icon.segment.square_crop` around it, and write the crop resampled to
    ``size x size`` as RGBA (alpha = person). A frame without pose landmarks, or whose
    component covers less than ``min_area`` of the frame, is skipped with its reason; a
    subject with every frame skipped is not an error (``index.json`` has
    ``all_skipped: true``).

    Args:
        frames_dir: output of :func:`icon.stages.frames.extract_frames`.
        out_dir: folder to create (replaced if it exists; written atomically).
        size: side of the crops, pixels.
        margin: bbox margin on each side, fraction of the longer bbox side.
        threshold: segmentation probability threshold, in (0, 1).
        min_area: minimum mask area, fraction of the frame area, in [0, 1].

    Returns:
        The index written to ``index.json``: ``size``, ``margin``, ``threshold``,
        ``min_area``, ``pixel_convention``, ``frames`` (per frame: ``frame``, ``kept``,
        ``reason`` (None if kept), ``bbox`` ``[x0, y0, x1, y1]`` and ``crop``
        ``{x0, y0, side}`` in source-frame pixels, ``scale`` (crop pixels per source
        pixel), ``mask_area`` (fraction of the frame; None without landmarks),
        ``landmarks`` (33 x ``[x, y, visibility]``, source-frame pixels; None if
        skipped)), ``kept`` (ids of kept frames), ``n_frames``, ``n_kept``,
        ``all_skipped``.

    Raises:
        SegmentError / FrameError: ``frames_dir`` is not a frames-stage output.
        ValueError: an argument is out of range.
    """
    _check_args(size=size, margin=margin, threshold=threshold, min_area=min_area)
    frames_dir = Path(frames_dir)
    frames = read_frames_index(frames_dir)["frames"]
    records: list[dict[str, Any]] = []
    started = time.perf_counter()
    with atomic_directory(out_dir) as tmp, create_segmenter() as pose:
        for entry in frames:
            path = frames_dir / entry.get("file", f"{entry['frame']}{FRAME_EXT}")
            try:
                rgb = read_image(path)
            except (FileNotFoundError, ValueError) as exc:
                raise SegmentError(f"{path}: {exc}; rerun the frames stage") from exc
            record, rgba = segment_image(pose, rgb, size=size, margin=margin,
                                         threshold=threshold, min_area=min_area)
            record = {"frame": entry["frame"], **record}
            if rgba is not None:
                write_image(tmp / f"{entry['frame']}.png", rgba)
            else:
                log.info("frame %s skipped: %s", entry["frame"], record["reason"])
            records.append(record)
        kept = [r["frame"] for r in records if r["kept"]]
        index = {
            "size": size,
            "margin": margin,
            "threshold": threshold,
            "min_area": min_area,
            "pixel_convention": PIXEL_CONVENTION,
            "n_frames": len(records),
            "n_kept": len(kept),
            "all_skipped": not kept,
            "frames": records,
            "kept": kept,
        }
        write_json(tmp / SEGMENT_INDEX, index)
    elapsed = time.perf_counter() - started
    log.info("%s: kept %d of %d frames (%.3f s per frame)", frames_dir, len(kept),
             len(records), elapsed / max(len(records), 1))
    if not kept:
        log.warning("%s: no frame shows a person; downstream stages have nothing to do",
                    frames_dir)
    return index


def _check_args(*, size: int, margin: float, threshold: float, min_area: float) -> None:
    if int(size) != size or size < 1:
        raise ValueError(f"size must be an integer >= 1, got {size!r}")
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin!r}")
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must be in (0, 1), got {threshold!r}")
    if not 0 <= min_area <= 1:
        raise ValueError(f"min_area must be in [0, 1], got {min_area!r}")
