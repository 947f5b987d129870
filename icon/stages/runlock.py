"""The locks a killed workflow leaves behind, recognised and removed.

Snakemake locks a working directory while it runs (files in ``.snakemake/locks``) and
removes the lock when it ends. Killed (SIGKILL, a power cut, an out-of-memory kill) it
cannot, and the next run stops with "Directory cannot be locked" until the user runs
``snakemake --unlock``. The lock files do not say who wrote them, so the workflow keeps
its own record: when a run starts (Snakemake's ``onstart``, after it has locked the
directory) :func:`record_owner` writes ``.snakemake/locks/icon_owner_<host>_<pid>.json``
naming the run's process, machine and lock files. At the next start, before Snakemake
checks its locks, :func:`clear_stale_locks` removes the lock files of every recorded run
that was on this machine and whose process is gone (or is no longer Snakemake).

A lock whose owner is unknown (written by a Snakemake run outside this workflow) or on
another machine (a cluster's shared disk) is left alone: Snakemake then stops as
before, and ``--unlock`` is the user's to run.
"""

from __future__ import annotations

import json
import logging
import os
import socket
from pathlib import Path

log = logging.getLogger(__name__)

#: Snakemake's lock folder, relative to the working directory
LOCK_DIR = Path(".snakemake") / "locks"
OWNER_PREFIX = "icon_owner_"


def lock_files(workdir: str | os.PathLike = ".") -> set[str]:
    """Names of Snakemake's lock files in ``workdir`` now."""
    folder = Path(workdir) / LOCK_DIR
    if not folder.is_dir():
        return set()
    return {p.name for p in folder.iterdir() if p.name.endswith(".lock")}


def record_owner(before: set[str], workdir: str | os.PathLike = ".") -> Path | None:
    """Record this process as the owner of the lock files that appeared since ``before``
    (the names :func:`lock_files` gave when the run started); returns the record's path
    (None when there is no new lock, e.g. a run with ``--nolock``)."""
    mine = sorted(lock_files(workdir) - set(before))
    if not mine:
        return None
    host, pid = socket.gethostname(), os.getpid()
    path = Path(workdir) / LOCK_DIR / f"{OWNER_PREFIX}{host}_{pid}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"host": host, "pid": pid, "locks": mine}))
    os.replace(tmp, path)
    return path


def _alive_snakemake(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive; be safe
        return True
    cmdline = Path(f"/proc/{pid}/cmdline")
    if cmdline.is_file():
        return b"snakemake" in cmdline.read_bytes()
    return True  # no /proc: cannot tell, assume it is the run


def clear_stale_locks(workdir: str | os.PathLike = ".") -> list[str]:
    """Remove the lock files of recorded runs on this machine whose process is gone.

    Returns:
        One message per stale lock removed (also logged as a warning).
    """
    folder = Path(workdir) / LOCK_DIR
    if not folder.is_dir():
        return []
    host = socket.gethostname()
    messages = []
    for record in sorted(folder.glob(f"{OWNER_PREFIX}*.json")):
        try:
            owner = json.loads(record.read_text())
            pid, locks = int(owner["pid"]), list(owner["locks"])
        except (OSError, ValueError, KeyError, TypeError):
            continue  # half-written or foreign: leave it
        if owner.get("host") != host or _alive_snakemake(pid):
            continue
        removed = [name for name in locks if (folder / name).is_file()]
        for name in removed:
            (folder / name).unlink(missing_ok=True)
        record.unlink(missing_ok=True)
        if removed:
            message = (f"removed the lock of an earlier run that was killed (process {pid} "
                       f"on {host} is gone): {', '.join(removed)}")
            log.warning("%s", message)
            messages.append(message)
    return messages
