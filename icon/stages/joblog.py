"""Send a workflow job's output to its log file.

Snakemake gives each job a ``log:`` file; the rule scripts wrap their one library call
in :func:`job_log`, so that the file receives the library's ``logging`` records, the
native stderr/stdout of OpenCV, FFmpeg and MediaPipe (written by C++ code, which Python
cannot intercept otherwise), and the error that made the job fail.

An error in the user's input (:func:`icon.errors.user_message`: a
:class:`icon.errors.UserError`, a full disk, a read-only folder) is written as one line,
to the log and to the console, and the job exits with status 1 without a traceback; any
other exception is a bug and keeps its traceback in both.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from icon.errors import user_message

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_STDOUT_FD = 1
_STDERR_FD = 2


@contextlib.contextmanager
def job_log(path: str | os.PathLike | None, level: int = logging.INFO) -> Iterator[None]:
    """Within the block, append logging and the process's stdout/stderr to ``path``.

    An exception escaping the block fails the job and its log says why: an error in the
    user's input as one line (also printed to the console, then ``SystemExit(1)``), any
    other exception with its traceback (re-raised). ``path`` None leaves output where it
    is (logging to stderr).
    """
    if path is None:
        logging.basicConfig(level=level, format=LOG_FORMAT)
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    log_fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    saved = {fd: os.dup(fd) for fd in (_STDOUT_FD, _STDERR_FD)}
    for fd in saved:
        os.dup2(log_fd, fd)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    root = logging.getLogger()
    root.addHandler(handler)
    old_level = root.level
    root.setLevel(level)
    message = None
    try:
        yield
    except Exception as exc:
        message = user_message(exc)
        if message is None:
            logging.getLogger(__name__).error("job failed: %s", exc, exc_info=True)
            raise
        logging.getLogger(__name__).error("job failed: %s", message)
    except BaseException as exc:
        logging.getLogger(__name__).error("job failed: %r", exc, exc_info=True)
        raise
    finally:
        handler.flush()
        root.removeHandler(handler)
        root.setLevel(old_level)
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(log_fd)
    if message is not None:
        print(f"error: {message} (log: {path})", file=sys.stderr)
        raise SystemExit(1)
