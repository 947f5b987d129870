"""Stage results kept across reruns of a job that runs several stages.

The workflow runs a subject's stages in two jobs (``observe``: frames, segment,
landmarks, fit; ``meshes``: refine, reconstruct, clean, colour of every frame), so that a
photo costs two process start-ups instead of eleven. Snakemake removes a job's declared
outputs before it runs the job again, so without help a changed ``clean`` setting would
redo every stage before it. A :class:`Memo` keeps each finished stage's outputs, as hard
links (no copy, no extra space), under a key of everything that determines them:

- the stage's name and settings (JSON),
- the bytes of its input files and folders (SHA-256),
- the code of the ``icon`` package (:func:`code_fingerprint`: any edit invalidates).

A stage whose key matches is restored by linking its files back (and checked against
the digests recorded when it was stored: a file changed in place since is not trusted);
any other stage runs and replaces its entry. The stages are deterministic
(:mod:`icon.determinism`), so a restored output is the output a rerun would write; a
killed job that is run again also restarts at the first stage it had not finished.

Layout: ``root/<stage>/<item>/entry.json`` (key and output digests) and
``root/<stage>/<item>/out<i>`` (the i-th output, a file or a folder tree of links).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

from icon.io import write_json

log = logging.getLogger(__name__)

#: bumped when the entry format changes (older entries are then not trusted)
FORMAT = 1
_ENTRY = "entry.json"
_CHUNK = 1 << 20


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        while block := f.read(_CHUNK):
            h.update(block)
    return h.hexdigest()


def _files(path: Path) -> list[Path]:
    """The regular files of a file or folder ``path`` (sorted, relative to it; ``.`` for
    a file)."""
    if path.is_file():
        return [Path(".")]
    return sorted(p.relative_to(path) for p in path.rglob("*") if p.is_file())


def tree_digest(path: str | os.PathLike) -> dict[str, str]:
    """relative path -> SHA-256 of every file of a file or folder (``{".": digest}`` for a
    file). Raises FileNotFoundError if ``path`` does not exist."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    return {str(rel): _file_digest(path / rel) for rel in _files(path)}


@cache
def _digest_cached(path: str, size: int, mtime_ns: int) -> str:
    return _file_digest(Path(path))


def input_digest(path: str | os.PathLike) -> str:
    """One SHA-256 of a file's or folder's contents (names and bytes). Large files that
    several stages read (checkpoints) are hashed once per process (keyed by size and
    modification time)."""
    path = Path(path)
    if path.is_file():
        st = path.stat()
        return _digest_cached(str(path.resolve()), st.st_size, st.st_mtime_ns)
    h = hashlib.sha256()
    for rel, digest in tree_digest(path).items():
        h.update(f"{rel}\0{digest}\n".encode())
    return h.hexdigest()


@cache
def code_fingerprint() -> str:
    """SHA-256 of the ``icon`` package's Python sources (names and bytes), once per
    process: results of other code are not reused."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(f"{path.relative_to(root)}\0".encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def stage_key(stage: str, settings: Any, inputs: Sequence[str | os.PathLike | None]) -> str:
    """The key of one stage run: its name, settings (JSON, sorted keys), the digests of its
    inputs (None: an absent optional input) and :func:`code_fingerprint`."""
    parts = {
        "format": FORMAT,
        "stage": stage,
        "settings": settings,
        "inputs": [None if p is None else input_digest(p) for p in inputs],
        "code": code_fingerprint(),
    }
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _link_tree(src: Path, dst: Path) -> None:
    """Make ``dst`` (absent) a copy of file or folder ``src`` by hard links (copies where
    the file system refuses links)."""
    if src.is_file():
        dst.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(src, dst)
        except OSError as e:
            if e.errno not in (errno.EXDEV, errno.EPERM, errno.EMLINK, errno.ENOTSUP):
                raise
            shutil.copy2(src, dst)
        return
    dst.mkdir(parents=True)
    for rel in _files(src):
        _link_tree(src / rel, dst / rel)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _place(src: Path, dst: Path) -> None:
    """Link ``src`` to ``dst`` atomically (built beside it, then renamed over it)."""
    tmp = dst.parent / f".{dst.name}.memo.tmp"
    _remove(tmp)
    _link_tree(src, tmp)
    if dst.is_dir() and not dst.is_symlink():
        shutil.rmtree(dst)
    os.replace(tmp, dst)


class Memo:
    """Finished stages of one subject, kept across reruns (see the module docstring).

    Args:
        root: the memo's folder (created when needed), e.g. ``results/<subject>/.memo``.
        enabled: False runs every stage and keeps nothing.
    """

    def __init__(self, root: str | os.PathLike, *, enabled: bool = True) -> None:
        self.root = Path(root)
        self.enabled = enabled
        #: (stage, item, reused, seconds) of every :meth:`run`, in order
        self.runs: list[tuple[str, str, bool, float]] = []

    def run(self, stage: str, item: str, *, settings: Any,
            inputs: Sequence[str | os.PathLike | None],
            outputs: Sequence[str | os.PathLike],
            compute: Callable[[], Any]) -> bool:
        """Restore the outputs of ``stage`` for ``item`` if its key matches an entry, else
        call ``compute()`` (which writes ``outputs``) and store them.

        Args:
            stage: the stage's name (a folder name).
            item: what it ran on, e.g. a frame id or the subject (a folder name).
            settings: everything besides the inputs that changes the outputs (JSON-able).
            inputs: the files and folders the stage reads (None: an absent optional one).
            outputs: the files and folders ``compute`` writes, all of them.
            compute: runs the stage.

        Returns:
            True if the outputs were restored, False if the stage ran.
        """
        started = time.perf_counter()
        outputs = [Path(p) for p in outputs]
        entry = self.root / stage / item
        key = stage_key(stage, settings, inputs) if self.enabled else None
        reused = key is not None and self._restore(entry, key, outputs)
        if reused:
            log.info("%s %s: unchanged since it last ran, outputs restored", stage, item)
        else:
            log.info("%s %s: running", stage, item)
            compute()
            if key is not None:
                self._store(entry, key, outputs)
        self.runs.append((stage, item, reused, round(time.perf_counter() - started, 3)))
        return reused

    def _restore(self, entry: Path, key: str, outputs: list[Path]) -> bool:
        record_path = entry / _ENTRY
        try:
            record = json.loads(record_path.read_text())
        except (OSError, ValueError):
            return False
        if record.get("key") != key or len(record.get("outputs", [])) != len(outputs):
            return False
        stored = [entry / f"out{i}" for i in range(len(outputs))]
        try:
            if [tree_digest(p) for p in stored] != record["outputs"]:
                log.warning("%s: a kept output changed since it was stored; running the "
                            "stage again", entry)
                return False
        except FileNotFoundError:
            return False
        for src, dst in zip(stored, outputs, strict=True):
            _place(src, dst)
        return True

    def _store(self, entry: Path, key: str, outputs: list[Path]) -> None:
        """Replace ``entry`` with links to ``outputs`` (built beside it, then renamed)."""
        tmp = entry.parent / f".{entry.name}.tmp"
        _remove(tmp)
        tmp.mkdir(parents=True)
        digests = []
        for i, out in enumerate(outputs):
            if not out.exists():
                raise FileNotFoundError(f"{out}: the stage did not write this output")
            _link_tree(out, tmp / f"out{i}")
            digests.append(tree_digest(out))
        write_json(tmp / _ENTRY, {"key": key, "outputs": digests,
                                  "paths": [str(p) for p in outputs]})
        old = entry.parent / f".{entry.name}.old"
        _remove(old)
        if entry.exists():
            os.replace(entry, old)
        os.replace(tmp, entry)
        _remove(old)

    def summary(self) -> dict[str, Any]:
        """Per stage: runs, how many were restored, summed seconds."""
        out: dict[str, dict[str, Any]] = {}
        for stage, _item, reused, seconds in self.runs:
            s = out.setdefault(stage, {"runs": 0, "restored": 0, "seconds": 0.0})
            s["runs"] += 1
            s["restored"] += int(reused)
            s["seconds"] = round(s["seconds"] + seconds, 3)
        return out
