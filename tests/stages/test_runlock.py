"""Stale locks of a killed run are removed; live, foreign and unknown locks are not."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

from icon.stages.runlock import LOCK_DIR, OWNER_PREFIX, clear_stale_locks, lock_files, record_owner


def locks(workdir: Path, *names: str) -> None:
    folder = workdir / LOCK_DIR
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        (folder / name).write_text("results/a\n")


def dead_pid() -> int:
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(done.stdout)


def owner(workdir: Path, pid: int, names: list[str], host: str | None = None) -> None:
    host = host or socket.gethostname()
    path = workdir / LOCK_DIR / f"{OWNER_PREFIX}{host}_{pid}.json"
    path.write_text(json.dumps({"host": host, "pid": pid, "locks": names}))


def test_record_owner_claims_only_the_new_locks(tmp_path: Path) -> None:
    locks(tmp_path, "0.input.lock", "0.output.lock")
    before = lock_files(tmp_path)
    locks(tmp_path, "1.input.lock", "1.output.lock")
    record = record_owner(before, tmp_path)
    assert record is not None
    assert json.loads(record.read_text()) == {"host": socket.gethostname(), "pid": os.getpid(),
                                              "locks": ["1.input.lock", "1.output.lock"]}
    assert record_owner(lock_files(tmp_path), tmp_path) is None  # nothing new: no record


def test_the_locks_of_a_dead_run_are_removed(tmp_path: Path) -> None:
    locks(tmp_path, "0.input.lock", "0.output.lock", "1.input.lock")
    owner(tmp_path, dead_pid(), ["0.input.lock", "0.output.lock"])
    messages = clear_stale_locks(tmp_path)
    assert len(messages) == 1 and "0.input.lock, 0.output.lock" in messages[0]
    assert lock_files(tmp_path) == {"1.input.lock"}  # not recorded: left alone
    assert not list((tmp_path / LOCK_DIR).glob(f"{OWNER_PREFIX}*"))


def test_live_and_foreign_runs_keep_their_locks(tmp_path: Path) -> None:
    locks(tmp_path, "0.input.lock", "1.input.lock", "2.input.lock")
    sleep = "import time; time.sleep(30)"
    running = subprocess.Popen([sys.executable, "-c", sleep, "snakemake"])  # a live run
    other = subprocess.Popen([sys.executable, "-c", sleep])  # its pid reused by another program
    try:
        owner(tmp_path, running.pid, ["0.input.lock"])
        owner(tmp_path, dead_pid(), ["1.input.lock"], host="another-node")  # cannot tell
        owner(tmp_path, other.pid, ["2.input.lock"])
        messages = clear_stale_locks(tmp_path)
        assert len(messages) == 1 and "2.input.lock" in messages[0]
        assert lock_files(tmp_path) == {"0.input.lock", "1.input.lock"}
    finally:
        for process in (running, other):
            process.kill()
            process.wait()
