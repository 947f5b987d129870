"""SIGKILL in the middle of a training job, then the same snakemake command again: the job
resumes from its last checkpoint and ends with the weights of an uninterrupted run."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from icon.bench.resume import kill_and_resume

pytestmark = pytest.mark.workflow


def test_train_implicit_resumes_after_sigkill(tmp_path: Path) -> None:
    result = kill_and_resume("train_implicit", tmp_path / "exp", timeout=300)
    assert result["killed_at_checkpoint"], result  # killed mid-training, after a checkpoint
    assert result["resumed_from_step"] is not None and result["resumed_from_step"] > 0, result
    assert result["identical"], result  # the same weights, bit for bit
    assert all(result["files_identical"].values()), result
    killed = tmp_path / "exp" / "killed"
    assert (killed / "results/train/implicit_train/checkpoint.pt").is_file()  # kept
    final = torch.load(killed / "results/train/implicit/implicit.pt", weights_only=False)
    assert final["step"] == final["settings"]["steps"]
    log = (killed / "logs/train_implicit/train.log").read_text()
    assert f"resumed from results/train/implicit_train/checkpoint.pt at step " \
           f"{result['resumed_from_step']}" in log
