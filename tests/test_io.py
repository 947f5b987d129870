"""Atomic outputs: nothing half-written, usual permissions."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from icon.io import atomic_directory, atomic_path, write_json


def test_atomic_outputs_have_the_usual_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        with atomic_directory(tmp_path / "d") as d:
            (d / "f.txt").write_text("hi")
    finally:
        os.umask(mask)
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o755


def test_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_check_checkpoint_refuses_missing_empty_truncated_and_corrupt(tmp_path: Path) -> None:
    import torch

    from icon.io import CheckpointError, check_checkpoint

    good = tmp_path / "good.pt"
    torch.save({"weights": torch.arange(1000.0)}, good)
    assert check_checkpoint(good, "key") == good
    data = good.read_bytes()
    cases = {"missing.pt": None, "empty.pt": b"", "truncated.pt": data[: len(data) // 2],
             "text.pt": b"hello\n"}
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0xFF  # inside the tensor's bytes: the CRC check catches it
    cases["corrupt.pt"] = bytes(flipped)
    expected = {"missing.pt": "does not exist", "empty.pt": "is empty (0 bytes)",
                "truncated.pt": "is not a whole checkpoint", "text.pt": "is not a whole checkpoint",
                "corrupt.pt": "is corrupt"}
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(CheckpointError,
                           match=re.escape(f"config key 'x': {path} {expected[name]}")):
            check_checkpoint(path, "config key 'x'")


def test_leftovers_of_a_killed_write_are_removed_by_the_next(tmp_path: Path) -> None:
    import tempfile

    from icon.io import atomic_directory, write_text

    # what a SIGKILL leaves: a temporary of the same output, and of another one
    stale = Path(tempfile.mkstemp(prefix=".frames.", suffix=".tmp.json", dir=tmp_path)[1])
    other = Path(tempfile.mkstemp(prefix=".frames.x.", suffix=".tmp.json", dir=tmp_path)[1])
    stale_dir = Path(tempfile.mkdtemp(prefix=".segment.tmp-", dir=tmp_path))
    (stale_dir / "000000.png").write_bytes(b"half")
    write_text(tmp_path / "frames.json", "{}\n")
    assert not stale.exists() and other.exists()  # only the same output's
    with atomic_directory(tmp_path / "segment") as tmp:
        (tmp / "index.json").write_text("{}\n")
    assert not stale_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["frames.json", "segment", other.name])
