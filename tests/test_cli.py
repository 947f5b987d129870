"""The ``icon`` command line: sub-commands and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from icon import cli
from icon.io import read_json, write_image


def test_subjects_lists_name_kind_path(tmp_path: Path, capsys) -> None:
    write_image(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8))
    assert cli.main(["subjects", str(tmp_path)]) == 0
    assert capsys.readouterr().out == f"a\timage\t{tmp_path / 'a.png'}\n"


def test_frames_then_segment(tmp_path: Path, capsys) -> None:
    write_image(tmp_path / "in" / "0.png", np.zeros((32, 48, 3), np.uint8))
    assert cli.main(["frames", str(tmp_path / "in"), str(tmp_path / "f"), "--max-side",
                     "24"]) == 0
    assert read_json(tmp_path / "f" / "frames.json")["frames"][0]["width"] == 24
    assert cli.main(["segment", str(tmp_path / "f"), str(tmp_path / "s"), "--size", "32"]) == 0
    assert "kept 0 of 1 frames" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["subjects", "/nonexistent/input"], "icon subjects: error: input folder"),
    (["frames", "/nonexistent/v.mp4", "out"], "icon frames: error: /nonexistent/v.mp4"),
    (["check-config", "/nonexistent/c.yaml"], "icon check-config: error: config file"),
])
def test_user_errors_are_one_line_and_exit_2(argv, message, capsys) -> None:
    assert cli.main(argv) == cli.EXIT_USER_ERROR
    err = capsys.readouterr().err
    assert err.startswith(message) and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_check_config_prints_filled_config(tmp_path: Path, capsys) -> None:
    config = tmp_path / "c.yaml"
    config.write_text("frames:\n  stride: 3\n")
    assert cli.main(["check-config", str(config)]) == 0
    assert "stride: 3" in capsys.readouterr().out


def test_run_passes_every_argument_to_snakemake(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert cli.main(["run", "-n", "--cores", "1", "results/a/segment"]) == 0
    command = calls[0]
    assert command[1:3] == ["-m", "snakemake"]
    assert command[-4:] == ["-n", "--cores", "1", "results/a/segment"]
    assert "--workflow-profile" in command


def test_animate_writes_the_video_and_glb_beside_the_avatar(body, tmp_path: Path,
                                                             capsys) -> None:
    """`icon animate` on a tiny avatar and a 4-frame subject, into results/A/animated/B."""
    from avatar_helpers import write_filmed_subject, write_tiny_avatar

    avatar = write_tiny_avatar(body, tmp_path / "results" / "alice" / "avatar", resolution=32)
    motion = write_filmed_subject(body, tmp_path / "results" / "bob")
    assert cli.main(["animate", "--avatar", str(avatar), "--motion", str(motion), "--fps", "10",
                     "--resolution", "32", "--size", "64", "--smooth", "0"]) == 0
    out = tmp_path / "results" / "alice" / "animated" / "bob"
    assert capsys.readouterr().out.strip() == \
        f"4 frames at 10 fps: {out / 'motion.mp4'}, {out / 'motion.glb'}"
    record = read_json(out / "motion.json")
    assert record["fps"] == 10.0 and record["settings"]["smooth_sigma"] == 0.0
    assert (out / "motion.mp4").stat().st_size > 0


@pytest.mark.parametrize("make, message", [
    (lambda root: None, "icon animate: error: {root}/a: no such folder; --avatar must be"),
    (lambda root: (root / "a").mkdir(), "icon animate: error: {root}/a/avatar.pt: no such file"),
])
def test_animate_bad_input_is_one_line(tmp_path: Path, capsys, make, message) -> None:
    make(tmp_path)
    assert cli.main(["animate", "--avatar", str(tmp_path / "a"), "--motion",
                     str(tmp_path / "b")]) == cli.EXIT_USER_ERROR
    err = capsys.readouterr().err
    assert err.startswith(message.format(root=tmp_path)) and len(err.strip().splitlines()) == 1
