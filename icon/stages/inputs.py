"""Discover the subjects in an input folder.

Layout of an input folder (entries whose name starts with ``.`` are ignored)::

    input/
      alice.mp4          -> subject "alice", kind "video"
      bob/0001.png ...   -> subject "bob", kind "images" (a folder of images)
      carol.jpg          -> subject "carol", kind "image" (one frame)

Subject names become Snakemake wildcards and path components, so they are restricted to
letters, digits, ``_``, ``-`` and ``.``; any other character is replaced by ``_``.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from icon.errors import UserError

log = logging.getLogger(__name__)

#: File extensions (lower case) read as videos; GIFs count as videos.
VIDEO_EXTENSIONS = frozenset({".mp4", ".mov", ".avi", ".mkv", ".webm", ".gif"})
#: File extensions (lower case) read as still images.
IMAGE_EXTENSIONS = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff"})
#: Regular expression a subject name matches (also the workflow's wildcard constraint).
SUBJECT_PATTERN = r"[A-Za-z0-9_.\-]+"

_UNSAFE_CHARS = re.compile(r"[^A-Za-z0-9_.\-]")

SubjectKind = Literal["video", "images", "image"]

_EXPECTED = (
    "expected one video file ({videos}), one sub-folder of images ({images}) "
    "or one image file per subject"
).format(videos=" ".join(sorted(VIDEO_EXTENSIONS)), images=" ".join(sorted(IMAGE_EXTENSIONS)))


class InputError(UserError):
    """The input folder is missing, empty, or holds clashing subjects."""


@dataclass(frozen=True)
class Subject:
    """One subject of the workflow.

    Attributes:
        name: wildcard-safe name (matches :data:`SUBJECT_PATTERN`).
        path: the video file, image folder or image file.
        kind: ``"video"``, ``"images"`` (folder) or ``"image"`` (single file).
    """

    name: str
    path: Path
    kind: SubjectKind


def is_video(path: str | os.PathLike) -> bool:
    """Whether ``path`` has a video extension (case-insensitive)."""
    return Path(path).suffix.lower() in VIDEO_EXTENSIONS


def is_image(path: str | os.PathLike) -> bool:
    """Whether ``path`` has an image extension (case-insensitive)."""
    return Path(path).suffix.lower() in IMAGE_EXTENSIONS


def _visible(path: Path) -> bool:
    return not path.name.startswith(".")


def list_images(folder: str | os.PathLike) -> list[Path]:
    """The image files directly inside ``folder``, sorted by name (hidden files skipped)."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_file() and _visible(p) and is_image(p))


def subject_kind(path: str | os.PathLike) -> SubjectKind | None:
    """What kind of subject ``path`` is, or None if it is not one."""
    path = Path(path)
    if path.is_dir():
        return "images" if list_images(path) else None
    if path.is_file():
        if is_video(path):
            return "video"
        if is_image(path):
            return "image"
    return None


def sanitize_name(name: str) -> str:
    """Replace every character outside ``[A-Za-z0-9_.-]`` by ``_``."""
    return _UNSAFE_CHARS.sub("_", name) or "_"


def discover_subjects(input_dir: str | os.PathLike) -> dict[str, Subject]:
    """Find the subjects in ``input_dir``.

    Returns:
        name -> :class:`Subject`, sorted by name.

    Raises:
        InputError: the folder does not exist, holds no subject, or two entries map to
            the same subject name (both paths are named).
    """
    input_dir = Path(input_dir)
    if not input_dir.is_dir():
        what = "is not a folder" if input_dir.exists() else "does not exist"
        raise InputError(f"input folder {input_dir} {what}: {_EXPECTED}")
    found: dict[str, Subject] = {}
    for entry in sorted(input_dir.iterdir()):
        if not _visible(entry):
            continue
        kind = subject_kind(entry)
        if kind is None:
            log.warning("ignoring %s: not a video, an image or a folder of images", entry)
            continue
        raw = entry.name if kind == "images" else entry.stem
        name = sanitize_name(raw)
        if name != raw:
            log.warning("subject %s is named %r (characters outside [A-Za-z0-9_.-] replaced)",
                        entry, name)
        if name in found:
            raise InputError(
                f"two inputs map to the subject name {name!r}: {found[name].path} and {entry}; "
                "rename one of them"
            )
        found[name] = Subject(name=name, path=entry, kind=kind)
    if not found:
        raise InputError(f"input folder {input_dir} holds no subjects: {_EXPECTED}")
    return dict(sorted(found.items()))
