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
