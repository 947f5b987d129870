"""job_log: a job's output goes to its log; bad input is told in one line, bugs in full."""

from __future__ import annotations

import errno
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from icon.errors import UserError, user_message

SCRIPT = """
import logging, sys
from icon.stages.joblog import job_log
from icon.stages.frames import FrameError

with job_log(sys.argv[1]):
    logging.getLogger("stage").info("working")
    kind = sys.argv[2]
    if kind == "input":
        raise FrameError("/data/clip.mp4: the file is empty (0 bytes); re-encode it")
    if kind == "disk":
        raise OSError(28, "No space left on device", "results/a/frames/.tmp")
    if kind == "bug":
        raise KeyError("oops")
"""


def run_job(tmp_path: Path, kind: str) -> tuple[subprocess.CompletedProcess, str]:
    script = tmp_path / "job.py"
    script.write_text(textwrap.dedent(SCRIPT))
    log = tmp_path / "logs" / "job.log"
    done = subprocess.run([sys.executable, str(script), str(log), kind], capture_output=True,
                          text=True, timeout=120, check=False)
    return done, log.read_text()


def test_bad_input_is_one_line_in_the_log_and_on_the_console(tmp_path: Path) -> None:
    done, log = run_job(tmp_path, "input")
    assert done.returncode == 1
    message = "/data/clip.mp4: the file is empty (0 bytes); re-encode it"
    assert f"job failed: {message}" in log and "working" in log
    assert done.stderr.strip() == f"error: {message} (log: {tmp_path / 'logs' / 'job.log'})"
    assert "Traceback" not in log + done.stderr


def test_a_full_disk_names_the_file_and_the_fix(tmp_path: Path) -> None:
    done, log = run_job(tmp_path, "disk")
    assert done.returncode == 1 and "Traceback" not in log + done.stderr
    assert ("results/a/frames/.tmp: No space left on device; the disk is full: free space"
            in done.stderr)


def test_a_bug_keeps_its_traceback(tmp_path: Path) -> None:
    done, log = run_job(tmp_path, "bug")
    assert done.returncode == 1
    assert "Traceback" in log and "KeyError: 'oops'" in log
    assert "Traceback" in done.stderr  # re-raised: Python prints it after the log closes


def test_success_leaves_the_console_alone(tmp_path: Path) -> None:
    done, log = run_job(tmp_path, "none")
    assert done.returncode == 0 and done.stderr == "" and "working" in log


@pytest.mark.parametrize(("exc", "expected"), [
    (UserError("a.mp4: bad; fix it"), "a.mp4: bad; fix it"),
    (OSError(errno.EROFS, "Read-only file system", "results/x"),
     "results/x: Read-only file system; the file system is read-only: run from a writable "
     "folder"),
    (OSError(errno.ENOENT, "No such file or directory", "x"), None),
    (RuntimeError("a bug"), None),
])
def test_user_message(exc: BaseException, expected: str | None) -> None:
    assert user_message(exc) == expected
