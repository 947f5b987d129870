"""Folder throughput of the workflow: many single photos, and videos.

``python -m icon.bench throughput`` generates two input folders (nothing downloaded): one
of ``images`` single photos and one of ``videos`` videos of ``frames`` frames each, of the
synthetic person of :func:`icon.bench.robust.make_person` (shifted, scaled and mirrored
so that no two inputs are the same). Each folder goes through the workflow (the
repository's profile, ``--cores 2``, the default config but for the avatar, which is
left out) to every subject's clothed meshes (``mesh_sheet.png``), in a fresh working
directory, timed from the command's start to its end.

Figures (last line, JSON):

- ``sec_per_image``: wall-clock seconds of the photo folder per photo;
- ``sec_per_video_frame``: wall-clock seconds of the video folder per video frame (the
  per-frame chain, no avatar);
- ``jobs_per_image`` / ``jobs_per_video_frame``: Snakemake jobs per photo / per frame
  (its "Job stats" table), what per-job start-up costs scale with;
- ``job_seconds_images`` / ``job_seconds_videos``: per rule, the summed wall-clock
  seconds of its jobs (Snakemake's benchmark files, process start-up included);
- ``stage_seconds_images`` / ``stage_seconds_videos``: per stage inside the jobs
  (frames, segment, ..., refine, reconstruct, clean, colour), the summed seconds their
  records give (``logs/<job>/<subject>.json``), where the time goes;
- ``cores``, ``seconds``.
"""

from __future__ import annotations

import csv
import json
import logging
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from icon.bench.robust import make_person, paste, run_workflow, workflow_command, write_video
from icon.io import write_image

log = logging.getLogger(__name__)

CORES = 2
#: a folder's run may take this long (s) before the bench gives up on it
TIMEOUT_S = 3 * 3600


def add_arguments(parser) -> None:
    parser.add_argument("--images", type=int, default=12, help="single photos (default 12)")
    parser.add_argument("--videos", type=int, default=2, help="videos (default 2)")
    parser.add_argument("--frames", type=int, default=24, help="frames per video (default 24)")
    parser.add_argument("--workdir", type=Path, default=None,
                        help="scratch folder (default: a temporary one, removed after)")


def variants(person: np.ndarray, mask: np.ndarray, n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` different frames of the person: on the backdrop's colour, scaled by 0.8-1.0,
    shifted and (every other one) mirrored."""
    rng = np.random.default_rng(seed)
    size = person.shape[0]
    backdrop = person[:8].reshape(-1, 3).mean(0).astype(np.uint8)
    out = []
    for k in range(n):
        canvas = np.empty_like(person)
        canvas[:] = backdrop
        scale = float(rng.uniform(0.8, 1.0))
        side = round(size * scale)
        x0, y0 = (int(v) for v in rng.integers(0, size - side + 1, 2))
        rgb, m = (person[:, ::-1], mask[:, ::-1]) if k % 2 else (person, mask)
        out.append(paste(canvas, np.ascontiguousarray(rgb), np.ascontiguousarray(m), scale,
                         x0, y0))
    return out


def job_total(output: str) -> int:
    """How many jobs a Snakemake run's output says finished (the aggregate target
    ``all`` left out: it runs nothing)."""
    rules = re.findall(r"Finished jobid: \d+ \(Rule: (\w+)\)", output)
    return sum(rule != "all" for rule in rules)


def job_seconds(workdir: Path) -> dict[str, float]:
    """rule -> summed seconds of its jobs' benchmark files under ``workdir/benchmarks``."""
    out: dict[str, float] = {}
    root = workdir / "benchmarks"
    for path in sorted(root.rglob("*.tsv")):  # benchmarks/<rule>/[<subject>/]<name>.tsv
        with path.open() as f:
            rows = list(csv.DictReader(f, delimiter="\t"))
        if rows:
            rule = path.relative_to(root).parts[0]
            out[rule] = out.get(rule, 0.0) + float(rows[-1]["s"])
    return {rule: round(seconds, 1) for rule, seconds in out.items()}


def stage_seconds(workdir: Path) -> dict[str, float]:
    """stage -> summed seconds of its runs in the jobs' stage records
    (``logs/<job>/<subject>.json``, :func:`icon.stages.chain.observe_subject` /
    :func:`~icon.stages.chain.mesh_subject`)."""
    out: dict[str, float] = {}
    for path in sorted((workdir / "logs").glob("*/*.json")):
        for stage, record in json.loads(path.read_text()).get("stages", {}).items():
            out[stage] = out.get(stage, 0.0) + float(record["seconds"])
    return {stage: round(seconds, 1) for stage, seconds in out.items()}


def _run_folder(root: Path, name: str, write_inputs) -> dict[str, Any]:
    inputs = root / f"{name}_input"
    inputs.mkdir(parents=True)
    count = write_inputs(inputs)
    work = root / f"{name}_work"
    work.mkdir()
    # the default config but for the avatar
    config = root / f"{name}.yaml"
    config.write_text(yaml.safe_dump({"input_dir": str(inputs), "avatar": {"subjects": "none"}}))
    log.info("%s: %d frames through %s", name, count, " ".join(workflow_command(work, config)))
    started = time.perf_counter()
    done = run_workflow(work, config, "--cores", str(CORES), timeout=TIMEOUT_S)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"the {name} folder failed:\n{done.output[-3000:]}")
    return {"frames": count, "seconds": round(seconds, 1), "jobs": job_total(done.output),
            "job_seconds": job_seconds(work), "stages": stage_seconds(work)}


def run(images: int = 12, videos: int = 2, frames: int = 24, workdir: Path | None = None
        ) -> dict[str, Any]:
    """The throughput benchmark (see the module docstring)."""
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    started = time.perf_counter()
    root = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="throughput_"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        person, mask = make_person()
        pictures = variants(person, mask, images + videos * frames)

        def photos(folder: Path) -> int:
            for k in range(images):
                write_image(folder / f"photo_{k:02d}.png", pictures[k])
            return images

        def clips(folder: Path) -> int:
            for v in range(videos):
                first = images + v * frames
                write_video(folder / f"clip_{v}.mp4", pictures[first:first + frames])
            return videos * frames

        stills = _run_folder(root, "images", photos) if images else None
        moving = _run_folder(root, "videos", clips) if videos and frames else None
    finally:
        if workdir is None:
            shutil.rmtree(root, ignore_errors=True)
    result: dict[str, Any] = {"cores": CORES}
    if stills:
        result.update(sec_per_image=round(stills["seconds"] / images, 1),
                      jobs_per_image=round(stills["jobs"] / images, 2),
                      job_seconds_images=stills["job_seconds"],
                      stage_seconds_images=stills["stages"])
    if moving:
        n = moving["frames"]
        result.update(sec_per_video_frame=round(moving["seconds"] / n, 1),
                      jobs_per_video_frame=round(moving["jobs"] / n, 2),
                      job_seconds_videos=moving["job_seconds"],
                      stage_seconds_videos=moving["stages"])
    result["seconds"] = round(time.perf_counter() - started, 1)
    return result
