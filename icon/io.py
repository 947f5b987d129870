"""Atomic file output and small image helpers.

Every stage writes through these helpers: a file is written to a temporary name in the
same folder and then renamed over the target, so that an interrupted job never leaves a
half-written output that a later run would mistake for a finished one.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from icon.errors import UserError


class CheckpointError(UserError):
    """A checkpoint file is missing, truncated or not a checkpoint."""


def _umask() -> int:
    """The process's file-creation mask (read without changing it for long)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: the random part of tempfile's names (8 characters), as a glob pattern
_RANDOM = "?" * 8


def _remove_leftovers(folder: Path, *patterns: str) -> None:
    """Remove what an interrupted write of the same output left (a SIGKILL or a power cut
    runs no clean-up): hidden temporaries named after it, in ``folder``. The workflow's
    lock keeps two runs from writing one output at once, so none of them is in use."""
    for pattern in patterns:
        for leftover in folder.glob(pattern):
            if leftover.is_dir() and not leftover.is_symlink():
                shutil.rmtree(leftover, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    leftover.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file keeps the target's extension (or ``suffix``) so that libraries
    that choose a format from the extension (OpenCV, numpy, trimesh) still do so.
    On an exception the temporary file is removed and ``path`` is left untouched; one
    left by a killed process is removed by the next write of the same ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ext = suffix if suffix is not None else "".join(path.suffixes[-1:])
    _remove_leftovers(path.parent, f".{path.stem}.{_RANDOM}.tmp{ext}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{ext}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():  # mkstemp makes 0600 files: give the usual permissions
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty temporary folder beside ``path``; move it onto ``path`` on success.

    The temporary folder is a hidden sibling (``.{name}.tmp-XXXX``) on the same file
    system, so the final rename is atomic. An existing ``path`` is replaced only once the
    new folder is complete. On an exception the temporary folder is deleted and ``path``
    is left as it was, so a failed job never leaves a half-written folder behind; one left
    by a killed process is removed by the next write of the same ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(path.parent, f".{path.name}.tmp-{_RANDOM}", f".{path.name}.old-{_RANDOM}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700 folders
    try:
        yield tmp
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
            os.replace(path, old / path.name)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically (numpy arrays and paths allowed)."""
    write_text(path, json.dumps(obj, indent=2, default=_json_default) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file, naming the file in the error if it is not valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc}); delete it and rerun the stage") from exc


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an image atomically; format from the extension.

    Args:
        image: (H, W) gray, (H, W, 3) RGB or (H, W, 4) RGBA, uint8 or uint16, RGB order
            (converted to OpenCV's BGR order here, the one place that knows about it).
    """
    import cv2  # lazy: the Snakefile imports icon.io when parsed; cv2 would add 50 ms to it

    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_RGBA2BGRA)
    path = Path(path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            if shutil.disk_usage(path.parent).free < image.nbytes:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            raise OSError(f"{path}: OpenCV could not encode an image of shape {image.shape}")


def encode_png(image: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB image -> PNG bytes (to embed in another file, e.g. a GLB)."""
    import cv2  # lazy: not at Snakefile parse time (see write_image)

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"OpenCV could not encode an image of shape {image.shape} as PNG")
    return png.tobytes()


def decode_image(data: bytes) -> np.ndarray:
    """Encoded image bytes (PNG, JPEG) -> (H, W, 3) uint8 RGB (inverse of :func:`encode_png`)."""
    import cv2  # lazy: not at Snakefile parse time (see write_image)

    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if decoded is None:
        raise ValueError("the bytes are not an image OpenCV can decode")
    return cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)


def read_image(path: str | os.PathLike, *, keep_alpha: bool = False) -> np.ndarray:
    """Read an image as RGB (or RGBA with ``keep_alpha``) uint8.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file exists but is not a readable image.
    """
    import cv2  # lazy: not at Snakefile parse time (see write_image)

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such image file")
    flag = cv2.IMREAD_UNCHANGED if keep_alpha else cv2.IMREAD_COLOR
    image = cv2.imread(str(path), flag)
    if image is None:
        raise ValueError(f"{path}: not a readable image (corrupt or unsupported format)")
    if image.dtype == np.uint16:
        image = (image / 257.0 + 0.5).astype(np.uint8)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2RGBA if keep_alpha else cv2.COLOR_GRAY2RGB)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA if keep_alpha else cv2.COLOR_BGRA2RGB)
    else:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGBA if keep_alpha else cv2.COLOR_BGR2RGB)
    return image


def check_checkpoint(path: str | os.PathLike, what: str) -> Path:
    """Check that ``path`` is a whole checkpoint (``torch.save``'s zip archive, every
    member's CRC verified) without importing torch, so that the workflow can refuse a
    missing, truncated or foreign file before any job runs.

    Args:
        path: the file.
        what: what it is, for the message (e.g. "config key 'normals.checkpoint'").

    Returns:
        ``path`` as a Path.

    Raises:
        CheckpointError: naming the file, what is wrong and what to do.
    """
    path = Path(path)
    fix = ("point it at a checkpoint written by the project's training (or null for the "
           "packaged one), or rebuild it with its training command")
    if not path.is_file():
        raise CheckpointError(f"{what}: {path} does not exist; {fix}")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{what}: {path} is empty (0 bytes); {fix}")
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError) as exc:
        raise CheckpointError(f"{what}: {path} is not a whole checkpoint (truncated or not "
                              f"a torch.save file: {exc}); {fix}") from None
    if bad is not None:
        raise CheckpointError(f"{what}: {path} is corrupt (member {bad} fails its "
                              f"checksum); {fix}")
    return path


def check_writable(folder: str | os.PathLike, what: str) -> None:
    """Check that files can be created in ``folder`` (or, if it does not exist yet, in
    the nearest folder above it) by creating and removing one, so that a read-only or
    unwritable results folder is reported before any job runs.

    Raises:
        UserError: naming the folder, the reason and what to do.
    """
    folder = Path(folder).absolute()
    probe_in = folder
    while not probe_in.exists() and probe_in != probe_in.parent:
        probe_in = probe_in.parent
    try:
        fd, name = tempfile.mkstemp(prefix=".icon-write-test-", dir=probe_in)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise UserError(f"{what} {folder} is not writable ({exc.strerror or exc}): run from "
                        "a folder this user may write to, or make it writable") from None
