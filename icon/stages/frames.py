"""Stage ``frames``: decode a subject's video or images into numbered RGB frames.

Output folder (written atomically: built in a hidden sibling folder, then renamed)::

    out_dir/
      000000.png, 000003.png, ...   RGB uint8 frames, named by their SOURCE index
      frames.json                   one record per written frame (see :func:`extract_frames`)

Frame ids are the zero-padded source index (:func:`frame_id`): the position of the
frame in the video, or of the image in its folder sorted by file name. Sizes are
``width`` x ``height`` in pixels; ``scale`` is written pixels per source pixel.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from icon.errors import UserError
from icon.io import atomic_directory, read_image, read_json, write_image, write_json
from icon.stages.inputs import IMAGE_EXTENSIONS, VIDEO_EXTENSIONS, list_images, subject_kind

log = logging.getLogger(__name__)

#: Digits of a frame id (``000012``).
FRAME_ID_DIGITS = 6
#: Regular expression a frame id matches (also the workflow's wildcard constraint).
FRAME_PATTERN = rf"\d{{{FRAME_ID_DIGITS}}}"
#: Name of the per-subject frame table inside the output folder.
FRAMES_JSON = "frames.json"
#: Extension of the written frames.
FRAME_EXT = ".png"
#: Tolerance (in frame-rate buckets) when deciding which frames an ``fps`` rate keeps.
_FPS_BUCKET_EPS = 1e-6
_MS_PER_S = 1000.0
#: bytes read from the start of an unreadable file to tell what it is
_SNIFF_BYTES = 4096
#: a video claiming more frames per second than this has a lying header (frames/s)
MAX_PLAUSIBLE_FPS = 1000.0
#: frames a container's frame count may overstate without a note (headers round)
_FRAME_COUNT_SLACK = 1

_HOW_TO_FIX_VIDEO = ("re-encode it (for example with ffmpeg to H.264 .mp4) or remove it from "
                     "the input folder")


class FrameError(UserError):
    """A subject's video or images cannot be read."""


@dataclass(frozen=True)
class _SourceFrame:
    """One decoded source frame: RGB uint8 (H, W, 3), timestamp in seconds or None."""

    index: int
    timestamp: float | None
    file: Path
    rgb: np.ndarray


def frame_id(index: int) -> str:
    """The id of the frame with source index ``index``: zero-padded, e.g. ``000012``."""
    return f"{index:0{FRAME_ID_DIGITS}d}"


def extract_frames(
    subject_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    stride: int = 1,
    fps: float | None = None,
    max_frames: int | None = None,
    max_side: int | None = None,
) -> list[dict[str, Any]]:
    """Decode a video, an image folder or an image into ``out_dir``.

    Args:
        subject_path: a video (OpenCV; GIFs through Pillow if OpenCV cannot read them),
            a folder of images (sorted by name, index = position) or one image.
        out_dir: the folder to create (replaced if it exists; written atomically).
        stride: keep every ``stride``-th source frame (source indices 0, stride, ...).
        fps: for videos, keep about this many frames per second (frames/s) instead of
            using ``stride``: the first frame of each 1/fps-second slot is kept. Image
            folders have no timestamps and use ``stride``.
        max_frames: stop after this many kept frames (None: no limit).
        max_side: downscale (INTER_AREA) frames whose longer side exceeds this many
            pixels (None: never).

    Returns:
        One record per written frame, as in ``frames.json``: ``frame`` (id),
        ``file`` (PNG name), ``source`` (video or image path), ``source_index``,
        ``timestamp`` (seconds from the start of the video; None for images),
        ``original_width``/``original_height`` and ``width``/``height`` (pixels),
        ``scale`` (written pixels per source pixel, <= 1). ``frames.json`` also holds
        ``skipped`` (images of a folder that cannot be read: ``file``,
        ``source_index``, ``reason``; the others go on) and ``notes`` (e.g. a video that
        decodes to fewer frames than its header claims).

    Raises:
        FrameError: the source is missing, unreadable, corrupt or yields no frame (a
            lone image or a video that cannot be read, a folder none of whose images
            can); the message names the file, says what is wrong and what to do.
        ValueError: an argument is out of range.
    """
    _check_args(stride=stride, fps=fps, max_frames=max_frames, max_side=max_side)
    subject_path = Path(subject_path)
    kind = subject_kind(subject_path)
    if kind is None:
        raise FrameError(_not_a_subject(subject_path))
    source_fps: float | None = None
    skipped: list[dict[str, Any]] = []
    notes: list[str] = []
    if kind == "video":
        source_fps, frames = _open_video(subject_path, notes)
    else:
        frames = _iter_images(subject_path, kind, skipped)
    keep = _FrameSelector(stride=stride, fps=fps if kind == "video" else None)
    if fps is not None and kind != "video":
        log.info("%s: fps=%s ignored for images (no timestamps); using stride=%d",
                 subject_path, fps, stride)

    records: list[dict[str, Any]] = []
    with atomic_directory(out_dir) as tmp, contextlib.closing(frames):
        for src in frames:
            if not keep(src.index, src.timestamp):
                continue
            rgb, scale = fit_max_side(src.rgb, max_side)
            fid = frame_id(src.index)
            write_image(tmp / f"{fid}{FRAME_EXT}", rgb)
            records.append({
                "frame": fid,
                "file": f"{fid}{FRAME_EXT}",
                "source": str(src.file),
                "source_index": src.index,
                "timestamp": src.timestamp,
                "original_width": int(src.rgb.shape[1]),
                "original_height": int(src.rgb.shape[0]),
                "width": int(rgb.shape[1]),
                "height": int(rgb.shape[0]),
                "scale": scale,
            })
            if max_frames is not None and len(records) >= max_frames:
                break
        if not records:
            if skipped:
                raise FrameError(f"{subject_path}: none of its {len(skipped)} images can be "
                                 f"read (first: {skipped[0]['file']}: {skipped[0]['reason']});"
                                 " replace them or remove the folder")
            raise FrameError(f"{subject_path}: no frame could be decoded (empty, corrupt or "
                             f"unsupported file); {_HOW_TO_FIX_VIDEO}")
        write_json(tmp / FRAMES_JSON, {
            "source": str(subject_path),
            "kind": kind,
            "source_fps": source_fps,
            "stride": stride,
            "fps": fps,
            "max_frames": max_frames,
            "max_side": max_side,
            "frames": records,
            "skipped": skipped,
            "notes": notes,
        })
    log.info("%s: wrote %d frames to %s", subject_path, len(records), out_dir)
    return records


def read_frames_index(frames_dir: str | os.PathLike) -> dict[str, Any]:
    """Read ``frames.json`` of a frames folder written by :func:`extract_frames`.

    Raises:
        FrameError: the folder or its ``frames.json`` is missing.
    """
    path = Path(frames_dir) / FRAMES_JSON
    if not path.is_file():
        raise FrameError(f"{path} not found: {frames_dir} is not an output of the frames "
                         "stage (run `icon frames` or the workflow's frames rule first)")
    return read_json(path)


def fit_max_side(image: np.ndarray, max_side: int | None) -> tuple[np.ndarray, float]:
    """Downscale ``image`` (H, W, C) so that its longer side is at most ``max_side``.

    Uses area interpolation. Returns the image (unchanged if small enough) and the scale
    (new pixels per old pixel; 1.0 if unchanged). The new size is
    ``round(W * scale) x round(H * scale)``, at least 1 pixel.
    """
    import cv2  # lazy: the Snakefile's parse imports this module (FRAME_PATTERN), without cv2

    height, width = image.shape[:2]
    longer = max(height, width)
    if max_side is None or longer <= max_side:
        return image, 1.0
    scale = max_side / longer
    new_size = (max(1, round(width * scale)), max(1, round(height * scale)))
    return cv2.resize(image, new_size, interpolation=cv2.INTER_AREA), scale


class _FrameSelector:
    """Decides which source frames to keep: by ``stride``, or by ``fps`` slots."""

    def __init__(self, *, stride: int, fps: float | None) -> None:
        self.stride = stride
        self.fps = fps
        self._last_slot = -1
        self._warned = False

    def __call__(self, index: int, timestamp: float | None) -> bool:
        if self.fps is None:
            return index % self.stride == 0
        if timestamp is None:
            if not self._warned:
                log.warning("no timestamps in this video: fps ignored, using stride=%d",
                            self.stride)
                self._warned = True
            return index % self.stride == 0
        slot = math.floor(timestamp * self.fps + _FPS_BUCKET_EPS)
        if slot > self._last_slot:
            self._last_slot = slot
            return True
        return False


def _check_args(*, stride: int, fps: float | None, max_frames: int | None,
                max_side: int | None) -> None:
    if int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    if fps is not None and not fps > 0:
        raise ValueError(f"fps must be > 0 or None, got {fps!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1 or None, got {max_frames!r}")
    if max_side is not None and max_side < 1:
        raise ValueError(f"max_side must be >= 1 or None, got {max_side!r}")


def _not_a_subject(path: Path) -> str:
    if not path.exists():
        return f"{path}: no such file or folder"
    if path.is_dir():
        return (f"{path}: folder holds no images "
                f"({' '.join(sorted(IMAGE_EXTENSIONS))}); add images or remove the folder")
    return (f"{path}: not a video ({' '.join(sorted(VIDEO_EXTENSIONS))}) or an image "
            f"({' '.join(sorted(IMAGE_EXTENSIONS))}); convert or remove it")


def why_unreadable(path: str | os.PathLike, what: str) -> str:
    """Why a file OpenCV cannot decode is unreadable, in words: empty, a text file, or
    (otherwise) corrupt, truncated or of an unsupported format. ``what``: "video" or
    "image"."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(_SNIFF_BYTES)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if size == 0:
        return "the file is empty (0 bytes)"
    if b"\0" not in head:
        try:
            head.decode("utf-8")
        except UnicodeDecodeError:
            pass
        else:
            return f"it is a text file, not a{'n' if what[0] in 'aeiou' else ''} {what}"
    return f"not a readable {what} (corrupt, truncated or unsupported format)"


def _iter_images(path: Path, kind: str, skipped: list[dict[str, Any]]
                 ) -> Generator[_SourceFrame]:
    """Decode the images of a subject; in a folder, an unreadable image is left out and
    recorded in ``skipped`` (``file``, ``source_index``, ``reason``), a lone image that
    cannot be read is a :class:`FrameError`."""
    files = list_images(path) if kind == "images" else [path]
    for index, file in enumerate(files):
        try:
            rgb = read_image(file)
        except (ValueError, OSError) as exc:
            reason = why_unreadable(file, "image")
            if kind == "image":
                raise FrameError(f"{file}: {reason}; replace it or remove it from the "
                                 "input") from exc
            log.warning("%s: %s; frame %s left out (replace or remove the file)", file,
                        reason, frame_id(index))
            skipped.append({"file": str(file), "source_index": index, "reason": reason})
            continue
        yield _SourceFrame(index=index, timestamp=None, file=file, rgb=rgb)


def _open_video(path: Path, notes: list[str]) -> tuple[float | None, Generator[_SourceFrame]]:
    """Open a video; return its nominal frame rate (frames/s or None) and a frame iterator.

    The iterator decodes lazily. Timestamps are the container's presentation times
    (OpenCV ``CAP_PROP_POS_MSEC``) when they increase, else ``index / fps``. The frame
    count the container claims is never relied on: the video is decoded to its end, and
    a shortfall (truncated file, or a header that lies) is appended to ``notes``.
    """
    import cv2  # lazy: not at Snakefile parse time (see fit_max_side)

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        if path.suffix.lower() == ".gif":
            return _open_gif_pillow(path)
        raise FrameError(f"{path}: OpenCV cannot open this video: "
                         f"{why_unreadable(path, 'video')}; {_HOW_TO_FIX_VIDEO}")
    nominal = cap.get(cv2.CAP_PROP_FPS)
    fps = float(nominal) if math.isfinite(nominal) and 0 < nominal <= MAX_PLAUSIBLE_FPS else None
    if fps is None and math.isfinite(nominal) and nominal > MAX_PLAUSIBLE_FPS:
        log.warning("%s: the file claims %.1f frames/s, not plausible; timestamps from the "
                    "container only", path, nominal)
    return fps, _iter_capture(cap, fps, path, notes)


def _iter_capture(cap: Any, fps: float | None, path: Path, notes: list[str]
                  ) -> Generator[_SourceFrame]:
    import cv2  # lazy: not at Snakefile parse time (see fit_max_side)

    index = 0
    last_ts = -math.inf
    claimed = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    try:
        while cap.grab():
            ms = cap.get(cv2.CAP_PROP_POS_MSEC)
            ts: float | None = ms / _MS_PER_S if math.isfinite(ms) and ms >= 0 else None
            if ts is None or ts <= last_ts:
                ts = index / fps if fps else None
            if ts is not None:
                last_ts = ts
            ok, bgr = cap.retrieve()
            if not ok or bgr is None:
                break
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            yield _SourceFrame(index=index, timestamp=ts, file=path, rgb=rgb)
            index += 1
        if math.isfinite(claimed) and index + _FRAME_COUNT_SLACK < claimed:
            note = (f"decoded {index} of the {int(claimed)} frames the file claims "
                    "(truncated, or its header is wrong)")
            log.warning("%s: %s", path, note)
            notes.append(note)
    finally:
        cap.release()


def _open_gif_pillow(path: Path) -> tuple[float | None, Generator[_SourceFrame]]:
    """Decode a GIF with Pillow (used only when OpenCV cannot open it)."""
    from PIL import Image, ImageSequence  # lazy: only for GIFs that OpenCV cannot open

    try:
        image = Image.open(path)
        image.seek(0)
    except (OSError, ValueError) as exc:
        raise FrameError(f"{path}: neither OpenCV nor Pillow can read this GIF; "
                         f"{_HOW_TO_FIX_VIDEO}") from exc

    def frames() -> Generator[_SourceFrame]:
        elapsed_ms: float | None = 0.0
        with image:
            for index, frame in enumerate(ImageSequence.Iterator(image)):
                rgb = np.asarray(frame.convert("RGB"))
                ts = None if elapsed_ms is None else elapsed_ms / _MS_PER_S
                yield _SourceFrame(index=index, timestamp=ts, file=path, rgb=rgb)
                duration = frame.info.get("duration")
                # Without per-frame durations there are no timestamps at all.
                elapsed_ms = None if not duration or elapsed_ms is None else elapsed_ms + duration

    return None, frames()
