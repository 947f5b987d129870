"""Kill a training stage of the workflow with SIGKILL and run it again: does it resume, and
does it end where an uninterrupted run ends?

:func:`kill_and_resume` builds a tiny working directory for one stage (``train_implicit``,
``train_normals`` or ``avatar``), runs the stage there with Snakemake in its own process
group, sends SIGKILL to the whole group as soon as the job's log says a checkpoint was
written, runs the same command again (the killed run's lock is removed by the workflow,
:mod:`icon.stages.runlock`), and compares the trained weights
(:func:`icon.training.state_dict_digest`) with those of an uninterrupted run of the same
stage in a copy of the directory. The figures: the step the second run resumed from
(from its log), whether the weights are bit-identical, which declared outputs are
byte-identical (files that record timings are not), and the seconds it all took.

The stages before a training (synthetic shards, or the frames-to-coloured-meshes pipeline
of the avatar) are built once, before the kill, and shared by both arms.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
import yaml

from icon.stages.demo import make_demo_video
from icon.synth.generate import SynthSettings, generate_shard
from icon.training import state_dict_digest

#: the checkout's workflow (the package sits beside it)
SNAKEFILE = Path(__file__).resolve().parents[2] / "Snakefile"
SUBJECT = "demo"
#: a training that runs long enough to be killed in the middle, on one core
TINY_TRAININGS = {
    "train_implicit": {"steps": 150, "batch_size": 512, "val_every": 75,
                       "checkpoint_every": 25, "domain_samples": 256},
    "train_normals": {"steps": 40, "batch_size": 2, "crop": 32, "val_every": 20,
                      "checkpoint_every": 4, "val_samples": 1, "precision": "fp32"},
}
TINY_AVATAR = {"resolution": 48, "texture_size": 64, "motion": {"keys": 2, "frames_per_key": 2},
               "train": {"points_per_frame": 256, "skin_steps": 30, "shape_steps": 30,
                         "pose_dim": 4, "log_every": 5, "checkpoint_every": 5}}
#: the upstream stages of the avatar, as small as they run
TINY_PIPELINE = {"frames": {"max_frames": 3}, "segment": {"size": 64},
                 "hps": {"iterations": 10, "silhouette_size": 32},
                 "refine": {"iterations": 4, "size": 64, "snapshot_every": 2},
                 "reconstruct": {"resolution": 64}}


@dataclasses.dataclass(frozen=True)
class _Stage:
    target: str
    log: str  # the job's log, relative to the working directory
    weights: dict[str, Callable[[dict], dict]]  # output -> its state_dict
    outputs: tuple[str, ...]  # declared outputs compared byte for byte

    def resumed_step(self, text: str, config: dict) -> int | None:
        if self.target == "train_implicit" or self.target == "train_normals":
            m = re.findall(r"resumed from \S+ at step (\d+)", text)
            return int(m[-1]) if m else None
        m = re.findall(r"resumed \S+ at stage (\w+) step (\d+)", text)
        if not m:
            return None
        stage, step = m[-1][0], int(m[-1][1])
        train = config["avatar"]["train"]
        return step + {"skinning": 0, "shape": train["skin_steps"],
                       "done": train["skin_steps"]}.get(stage, 0)


_AVATAR_DIR = f"results/{SUBJECT}/avatar"
STAGES = {
    "train_implicit": _Stage("train_implicit", "logs/train_implicit/train.log",
                             {"results/train/implicit/implicit.pt": lambda c: c["model"]},
                             ("results/train/implicit/loss.png",)),
    "train_normals": _Stage("train_normals", "logs/train_normals/train.log",
                            {"results/train/normals/normals.pt": lambda c: c["model"],
                             "results/train/normals/normals_noprior.pt": lambda c: c["model"]},
                            ("results/train/normals/val_grid.png",)),
    "avatar": _Stage(f"{_AVATAR_DIR}/avatar.glb", f"logs/avatar/{SUBJECT}.log",
                     {f"{_AVATAR_DIR}/avatar.pt": lambda c: c["state"]},
                     tuple(f"{_AVATAR_DIR}/{n}" for n in (
                         "avatar.glb", "canonical.ply", "motion.gif", "canonical_turntable.png",
                         "motion_turntable.png"))),
}


def _snakemake(workdir: Path, config: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "snakemake", *args, "--snakefile", str(SNAKEFILE),
            "--workflow-profile", str(SNAKEFILE.parent / "profiles" / "default"),
            "--cores", "1", "--directory", str(workdir), "--configfile", str(config)]


def _run(command: list[str], timeout: float) -> None:
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stdout[-3000:]}"
                           f"{done.stderr[-3000:]}")


def _prepare(stage: str, root: Path, timeout: float) -> tuple[Path, Path, dict]:
    """The working directory with everything before the stage built, and its config."""
    base = root / "base"
    base.mkdir(parents=True)
    config_path = root / "config.yaml"
    cfg: dict = {"input_dir": str(root / "input")}
    (root / "input").mkdir()
    if stage in TINY_TRAININGS:
        cfg["synth"] = {"shards": {"train": 1, "val": 1, "test-fp": 0, "test-nfp": 0},
                        "subjects_per_shard": 1, "views": 2, "size": 64, "resolution": 64}
        cfg[stage] = dict(TINY_TRAININGS[stage])
        tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=1000, occ_uniform=300)
        for split in ("train", "val"):  # shards as rule synth_shard would write them
            generate_shard(base / f"results/synth/{split}/shard_0000.zip", split=split,
                           shard=0, subjects_per_shard=1, seed=2, settings=tiny)
        config_path.write_text(yaml.safe_dump(cfg))
    else:
        cfg.update(TINY_PIPELINE, avatar=TINY_AVATAR)
        make_demo_video(root / "input" / f"{SUBJECT}.mp4", n_frames=3, size=256, resolution=128)
        config_path.write_text(yaml.safe_dump(cfg))
        # the coloured meshes and refined bodies of every fitted frame: the avatar's inputs
        _run(_snakemake(base, config_path, f"results/{SUBJECT}/mesh_sheet.png"), timeout)
    return base, config_path, cfg


def _wait_for_checkpoint(proc: subprocess.Popen, log: Path, timeout: float) -> bool:
    """True once ``log`` says a checkpoint was written (False: the run ended first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and "checkpoint at" in log.read_text(errors="replace"):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def _digests(stage: _Stage, workdir: Path) -> dict[str, str]:
    return {name: state_dict_digest(get(torch.load(workdir / name, map_location="cpu",
                                                   weights_only=False)))
            for name, get in stage.weights.items()}


def kill_and_resume(stage: str, workdir: Path, *, timeout: float = 600.0) -> dict:
    """Run the tiny kill-and-resume experiment of ``stage`` in ``workdir`` (created; must
    not exist or be empty).

    Returns:
        ``{"stage", "resumed_from_step" (None: the rerun started from scratch or the kill
        came too late), "killed_at_checkpoint" (the kill came after a checkpoint and
        before the job ended), "identical" (the trained weights of the killed-and-rerun
        arm equal the uninterrupted arm's, bit for bit), "files_identical" (declared
        outputs byte for byte), "seconds"}``.
    """
    if stage not in STAGES:
        raise ValueError(f"kill_and_resume: stage must be one of {sorted(STAGES)}, not {stage!r}")
    t0 = time.perf_counter()
    spec = STAGES[stage]
    root = Path(workdir)
    root.mkdir(parents=True, exist_ok=True)
    if any(root.iterdir()):
        raise ValueError(f"{root}: not empty")
    base, config, cfg = _prepare(stage, root, timeout)
    killed, reference = root / "killed", root / "reference"
    shutil.copytree(base, killed, symlinks=True)
    shutil.copytree(base, reference, symlinks=True)

    # the killed arm: SIGKILL to the whole process group once a checkpoint is on disk
    command = _snakemake(killed, config, spec.target)
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    log_path = killed / spec.log
    in_time = _wait_for_checkpoint(proc, log_path, timeout)
    with_kill = proc.poll() is None
    if with_kill:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at_checkpoint = in_time and with_kill
    # the same command again: the killed run's lock is removed (icon.stages.runlock), the
    # killed job reruns (rerun-incomplete) and its training resumes
    _run(command, timeout)  # (Snakemake starts the rerun job's log afresh)
    resumed = spec.resumed_step(log_path.read_text(errors="replace"), cfg)

    # the uninterrupted arm
    _run(_snakemake(reference, config, spec.target), timeout)
    a, b = _digests(spec, killed), _digests(spec, reference)
    files = {name: (killed / name).read_bytes() == (reference / name).read_bytes()
             for name in spec.outputs}
    return {"stage": stage, "resumed_from_step": resumed,
            "killed_at_checkpoint": killed_at_checkpoint, "identical": a == b,
            "files_identical": files, "seconds": round(time.perf_counter() - t0, 1)}


def add_arguments(parser) -> None:
    parser.add_argument("--stage", choices=sorted(STAGES), default="train_implicit")
    parser.add_argument("--workdir", type=Path, required=True,
                        help="an empty folder for the experiment")


def run(stage: str = "train_implicit", workdir: Path | None = None) -> dict:
    """``python -m icon.bench resume --stage S --workdir DIR``."""
    return kill_and_resume(stage, workdir)
