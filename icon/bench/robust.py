"""Bad input, interruptions, concurrency and reproducibility of the workflow, measured.

``python -m icon.bench robust`` makes its own corpus (nothing downloaded, nothing from
``../shared``): a synthetic person rendered by the project, written as videos and images
in every way a user's files go wrong, plus bad configs, bad checkpoints and bad
machines. Every case is run through the real workflow (Snakemake, the repository's
profile, a tiny config) in a scratch folder and judged:

- a case that should fail must fail with its specific message (naming the file or the
  config key, what is wrong and what to do), in the job's log and on the console, and
  with no Python traceback anywhere;
- a case that should go through must reach the landmarks with a person found (where the
  handling of input ends; a few go on to the body fit), with what happened recorded (a
  skipped image, a note on a lying header, the choice between two people);
- the outputs of the subjects that finished before the bad input arrived must be there,
  byte for byte, after every case (``outputs_lost`` counts those missing or changed).

Then the whole tiny chain (frames to avatar) runs twice in two folders
(``runs_identical``: every output the same, JSON reports but for their wall-clock
``seconds``), and each long stage is killed with SIGKILL in the middle and the same
command run again (``resumed_identical``: every kill point ends with the outputs of an
uninterrupted run; the per-frame stages and synth_shard here, the trainings through
:func:`icon.bench.resume.kill_and_resume`).

The cases come in groups (``--groups``, :data:`GROUPS`): ``inputs`` (the input corpus,
one workflow run beside the finished subjects), ``folders`` (a missing, empty or clashing
input folder), ``config`` (bad keys, types, ranges, checkpoints, parameter files),
``machine`` (an unreadable file, a read-only results folder, a full disk, two runs on one
folder, two folders on one cache), ``identical`` and ``resume``.

Figures (last line, JSON): ``cases``, ``clear_errors`` (cases that failed as they should,
message and all) of ``expected_errors``, ``went_through`` of ``expected_through``,
``tracebacks``, ``outputs_lost``, ``runs_identical``, ``resumed_identical``, ``failures``
(the names of the cases that did not behave), ``skipped`` (cases this machine cannot
stage, with the reason: e.g. mounts need root), ``seconds``; ``per_case`` has each case's
outcome and message, ``identical`` and ``kills`` the details of the last two groups.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import multiprocessing
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from PIL import Image

from icon.errors import user_message
from icon.io import write_image
from icon.stages.frames import extract_frames
from icon.stages.inputs import discover_subjects

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
#: a workflow run of the bench may take this long before it is counted as hung (s)
RUN_TIMEOUT_S = 900
TRACEBACK = "Traceback (most recent call last)"
#: the tiny workflow config of every run (the code paths, not useful meshes)
TINY_CONFIG: dict[str, Any] = {
    "frames": {"max_frames": 3},
    "segment": {"size": 128},
    "hps": {"iterations": 8, "silhouette_size": 32},
    "refine": {"iterations": 2, "size": 64, "snapshot_every": 2},
    "reconstruct": {"resolution": 48},
    "avatar": {"subjects": "none"},
}
#: the subjects that finish before the bad input arrives (their outputs must survive)
GOOD = ("good_images", "good_video")
#: the corpus cases run on to their meshes (the others stop at the observe job, where the
#: handling of input ends): those whose failure shows only there (a subject with nobody
#: to fit keeps its crops and fails in the meshes job)
FIT_CASES = ("no_person", "tiny_person", "one_frame")


@dataclasses.dataclass
class Case:
    """One thing a user can get wrong, and what the workflow must do with it.

    Attributes:
        name: the case's name (also its subject name in the input corpus).
        expect: "error" (fails with ``needle`` in its message) or "through" (reaches the
            landmarks with a person found; ``check`` confirms what was recorded).
        needle: text the error message must contain (regular expression).
        check: for "through" cases, a function of the subject's results folder that
            returns None when all is well, else what is wrong.
    """

    name: str
    expect: str
    needle: str = ""
    check: Callable[[Path], str | None] | None = None


# ---------------------------------------------------------------- the person


def make_person(size: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic clothed person seen from the front: (size, size, 3) uint8 RGB on a
    photographic backdrop and its (size, size) bool mask (val subject 1 of the
    generator, the view of four nearest to the front)."""
    # lazy: torch and the synthetic data's modules (seconds); the bench's other cases run
    # the workflow in subprocesses and need neither
    from icon.body import load_body_model
    from icon.synth.generate import SynthSettings, subject_views

    settings = SynthSettings(size=size, views=4, resolution=128, cloth="drape", look="photo")
    views = subject_views(load_body_model("anny"), "val", 1, 0, settings)
    view = min(views, key=lambda v: min(v.meta["yaw"], 2 * math.pi - v.meta["yaw"]))
    return view.rgb.copy(), view.mask.copy()


def paste(canvas: np.ndarray, rgb: np.ndarray, mask: np.ndarray, scale: float, x0: int,
          y0: int) -> np.ndarray:
    """Paste the person (``rgb`` where ``mask``), scaled by ``scale``, with the top-left
    corner of its square at canvas pixel ``(x0, y0)`` (parts outside the canvas cut)."""
    side = max(1, round(rgb.shape[0] * scale))
    image = cv2.resize(rgb, (side, side), interpolation=cv2.INTER_AREA)
    keep = cv2.resize(mask.astype(np.uint8), (side, side), interpolation=cv2.INTER_NEAREST) > 0
    h, w = canvas.shape[:2]
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + side, w), min(y0 + side, h)
    sub = canvas[cy0:cy1, cx0:cx1]
    part = keep[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
    sub[part] = image[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0][part]
    return canvas


def write_video(path: Path, frames: list[np.ndarray], fps: float = 10.0,
                fourcc: str = "mp4v") -> Path:
    """Write RGB frames with OpenCV's VideoWriter."""
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h))
    for frame in frames:
        writer.write(np.ascontiguousarray(frame[..., ::-1]))
    writer.release()
    return path


def lie_about_avi(path: Path, frames: int, fps: int) -> Path:
    """Rewrite an (OpenCV-written, MJPG) AVI's headers to claim ``frames`` frames at
    ``fps`` frames/s: the main header's total frames, the video stream's rate and
    length."""
    data = bytearray(path.read_bytes())
    main = data.find(b"avih")
    stream = data.find(b"strh")
    if main < 0 or stream < 0:
        raise ValueError(f"{path}: no AVI headers")
    struct.pack_into("<I", data, main + 8 + 16, frames)  # dwTotalFrames
    struct.pack_into("<II", data, stream + 8 + 20, 1, fps)  # dwScale, dwRate
    struct.pack_into("<I", data, stream + 8 + 32, frames)  # dwLength
    path.write_bytes(bytes(data))
    return path


def _exif_rotated_jpeg(path: Path, upright: np.ndarray) -> Path:
    """A JPEG stored sideways with EXIF orientation 6 (rotate 90° clockwise to view), as
    phones write portrait photos; viewed correctly it is ``upright``."""
    stored = np.ascontiguousarray(np.rot90(upright, 1))  # 90° counter-clockwise
    image = Image.fromarray(stored)
    exif = image.getexif()
    exif[0x0112] = 6
    image.save(path, quality=92, exif=exif)
    return path


# ---------------------------------------------------------------- checks of results


def _frames_index(results: Path) -> dict:
    return json.loads((results / "frames" / "frames.json").read_text())


def _segment_index(results: Path) -> dict:
    return json.loads((results / "segment" / "index.json").read_text())


def _landmarks(results: Path) -> str | None:
    path = results / "landmarks.json"
    if not path.is_file():
        return "did not reach the landmarks"
    return None if json.loads(path.read_text())["n_detected"] > 0 else "no frame with landmarks"


def _all(*checks: Callable[[Path], str | None]) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        for c in checks:
            problem = c(results)
            if problem is not None:
                return problem
        return None
    return check


def _skipped_file(name: str) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        skipped = _frames_index(results).get("skipped", [])
        return None if any(Path(s["file"]).name == name for s in skipped) else (
            f"{name} not recorded as skipped in frames.json")
    return check


def _noted(text: str) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        notes = _frames_index(results).get("notes", [])
        return None if any(text in n for n in notes) else f"no note {text!r} in frames.json"
    return check


def _people(n: int) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        people = [f.get("people") for f in _segment_index(results)["frames"]]
        return None if people and all(p == n for p in people) else (
            f"segment recorded people={people}, expected {n}")
    return check


def _frame_shape(width: int, height: int) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        f = _frames_index(results)["frames"][0]
        got = (f["original_width"], f["original_height"])
        return None if got == (width, height) else (
            f"frame read as {got}, expected {(width, height)}")
    return check


def _scaled_to(side: int) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        f = _frames_index(results)["frames"][0]
        return None if max(f["width"], f["height"]) == side else (
            f"frame written at {f['width']}x{f['height']}, expected a longer side of {side}")
    return check


def _frame_count(n: int) -> Callable[[Path], str | None]:
    def check(results: Path) -> str | None:
        got = len(_frames_index(results)["frames"])
        return None if got == n else f"{got} frames, expected {n}"
    return check


# ---------------------------------------------------------------- the input corpus


def write_input_corpus(folder: Path, person: np.ndarray, mask: np.ndarray,
                       outside: Path) -> list[Case]:
    """Write every input case into ``folder`` (subject = case name, unless the case is
    about the name), with the files symlinked from ``outside``; return the cases.

    ``GOOD`` subjects are written by :func:`write_good_inputs` beforehand.
    """
    folder.mkdir(parents=True, exist_ok=True)
    outside.mkdir(parents=True, exist_ok=True)
    size = person.shape[0]
    backdrop = np.full_like(person, 0)
    backdrop[:] = person[:8].reshape(-1, 3).mean(0).astype(np.uint8)  # the backdrop's colour
    cases: list[Case] = []
    opened = r"OpenCV cannot open this video: "
    fix = r"; re-encode it"

    # videos
    video = write_video(outside / "source.mp4", [person, person[:, ::-1]])
    data = video.read_bytes()
    (folder / "truncated.mp4").write_bytes(data[: len(data) // 2])
    cases.append(Case("truncated", "error", opened + r"not a readable video \(corrupt, truncated"))
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, 20000, np.uint8).tobytes()
    (folder / "corrupt.mp4").write_bytes(data[:64] + noise)
    cases.append(Case("corrupt", "error", opened + r"not a readable video \(corrupt"))
    (folder / "zero_bytes.mp4").write_bytes(b"")
    cases.append(Case("zero_bytes", "error", opened + r"the file is empty \(0 bytes\)" + fix))
    (folder / "text.mp4").write_text("this is my holiday video, honest\n")
    cases.append(Case("text", "error", opened + r"it is a text file, not a video" + fix))
    write_video(folder / "one_frame.mp4", [person])
    cases.append(Case("one_frame", "through", check=_frame_count(1)))
    liar = write_video(folder / "lying_header.avi", [person, person[:, ::-1]], fourcc="MJPG")
    lie_about_avi(liar, frames=500, fps=240)
    cases.append(Case("lying_header", "through",
                      check=_noted("decoded 2 of the 500 frames the file claims")))

    # image folders
    bad_in = folder / "bad_image_in_folder"
    bad_in.mkdir()
    write_image(bad_in / "0001.png", person)
    (bad_in / "0002.png").write_text("not an image\n")
    write_image(bad_in / "0003.png", person[:, ::-1])
    (bad_in / "notes.txt").write_text("shot on a phone\n")
    cases.append(Case("bad_image_in_folder", "through",
                      check=_all(_skipped_file("0002.png"), _frame_count(2))))
    mixed = folder / "mixed_sizes"
    mixed.mkdir()
    write_image(mixed / "a.png", person)
    wide = np.ascontiguousarray(np.repeat(backdrop[:, :1], size + 288, 1))
    write_image(mixed / "b.png", paste(wide, person, mask, 1.0, 144, 0))
    cases.append(Case("mixed_sizes", "through", check=_frame_count(2)))
    only_bad = folder / "only_bad_images"
    only_bad.mkdir()
    (only_bad / "1.jpg").write_bytes(b"")
    (only_bad / "2.jpg").write_text("oops\n")
    cases.append(Case("only_bad_images", "error", r"only_bad_images: none of its 2 images can "
                                                  r"be read .*replace them or remove the folder"))

    # people in the frame
    write_image(folder / "no_person.png", backdrop)
    cases.append(Case("no_person", "error", r"no person detected"))
    two = np.ascontiguousarray(np.repeat(backdrop[:, :1], 2 * size + 64, 1))
    paste(two, person, mask, 0.9, 16, size // 10)  # both big enough for MediaPipe
    paste(two, person, mask, 1.0, size + 32, 0)
    write_image(folder / "two_people.png", two)
    cases.append(Case("two_people", "through", check=_people(2)))
    tiny = np.ascontiguousarray(np.repeat(np.repeat(backdrop[:1, :1], 1080, 0), 1920, 1))
    write_image(folder / "tiny_person.png", paste(tiny, person, mask, 0.35, 900, 700))
    cases.append(Case("tiny_person", "error", r"no person detected.*closer"))
    write_image(folder / "cut_by_edge.png",
                paste(backdrop.copy(), person, mask, 1.3, -size // 6, 0))
    cases.append(Case("cut_by_edge", "through"))

    # pixel formats
    gray = cv2.cvtColor(person, cv2.COLOR_RGB2GRAY)
    cv2.imwrite(str(folder / "grayscale.png"), gray)
    cases.append(Case("grayscale", "through"))
    rgba = np.dstack([person, np.where(mask, 255, 0).astype(np.uint8)])
    write_image(folder / "rgba.png", rgba)
    cases.append(Case("rgba", "through"))
    write_image(folder / "png16.png", person.astype(np.uint16) * 257)
    cases.append(Case("png16", "through"))
    Image.fromarray(person).convert("CMYK").save(folder / "cmyk.jpg", quality=92)
    cases.append(Case("cmyk", "through"))
    portrait = np.ascontiguousarray(np.repeat(backdrop[:1], size + 160, 0)[:, : size])
    paste(portrait, person, mask, 1.0, 0, 80)
    _exif_rotated_jpeg(folder / "exif_rotated.jpg", portrait)
    cases.append(Case("exif_rotated", "through",
                      check=_frame_shape(size, size + 160)))
    huge = cv2.resize(person, (7680, 7680), interpolation=cv2.INTER_LINEAR)[1680:6000]
    write_image(folder / "huge_8k.jpg", huge)
    cases.append(Case("huge_8k", "through", check=_scaled_to(1024)))

    # names and links
    write_image(folder / "name with spaces.png", person)
    cases.append(Case("name_with_spaces", "through"))
    write_image(folder / "café_ñandú.png", person[:, ::-1])
    cases.append(Case("caf___and_", "through"))
    (folder / "linked.mp4").symlink_to(video)
    cases.append(Case("linked", "through"))
    return cases


def write_good_inputs(folder: Path, person: np.ndarray) -> None:
    """The subjects that finish before any bad input arrives (:data:`GOOD`)."""
    images = folder / "good_images"
    images.mkdir(parents=True)
    write_image(images / "0001.png", person)
    write_image(images / "0002.png", person[:, ::-1])
    write_video(folder / "good_video.mp4", [person, person[:, ::-1]])


# ---------------------------------------------------------------- running the workflow


@dataclasses.dataclass
class Run:
    """A finished workflow run: exit status, console output (stdout + stderr), seconds."""

    returncode: int
    output: str
    seconds: float


def workflow_command(workdir: Path, config: Path, *targets: str) -> list[str]:
    """The snakemake command the bench runs (the repository's Snakefile and profile)."""
    return [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
            "--workflow-profile", str(REPO / "profiles" / "default"), "--directory",
            str(workdir), *targets, "--configfile", str(config)]


def run_workflow(workdir: Path, config: Path, *targets: str, env: dict | None = None,
                 timeout: float = RUN_TIMEOUT_S) -> Run:
    """Run the workflow to ``targets`` (default: its default target) and wait, at most
    ``timeout`` seconds (then its exit status is -1)."""
    started = time.perf_counter()
    command = workflow_command(workdir, config, *targets)
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # Snakemake and its running jobs
        output, _ = proc.communicate()
        return Run(-1, (output or "") + "\n(timed out)", time.perf_counter() - started)
    return Run(proc.returncode, output, time.perf_counter() - started)


def write_config(path: Path, input_dir: Path, **sections: Any) -> Path:
    """A tiny config (:data:`TINY_CONFIG`) with ``input_dir`` and ``sections`` merged in."""
    cfg: dict[str, Any] = {"input_dir": str(input_dir)}
    for key, value in TINY_CONFIG.items():
        cfg[key] = dict(value)
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            cfg[key] = {**cfg[key], **value}
        else:
            cfg[key] = value
    path.write_text(yaml.safe_dump(cfg, allow_unicode=True))
    return path


def fit_targets(subjects: list[str]) -> list[str]:
    """Every subject's body fit and its contact sheet."""
    return [f"results/{s}/fit_sheet.png" for s in subjects]


def corpus_targets(subjects: list[str], meshes: tuple[str, ...]) -> list[str]:
    """The targets of the corpus run: every subject's observe job (crops, landmarks, fit
    and their sheets: where input handling ends), and the meshes of the subjects in
    ``meshes``."""
    return fit_targets(subjects) + [f"results/{s}/mesh_sheet.png" for s in subjects
                                    if s in meshes]


#: JSON keys that record wall-clock time (the stages' reports keep them): the one part of
#: an output that differs between identical runs, left out of :func:`output_digest`
TIMING_KEYS = re.compile(r"(^|_)seconds$")


def _without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if not TIMING_KEYS.search(k)}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def output_digest(path: Path) -> str:
    """sha256 of a file's bytes; of a JSON (or JSON-lines) file, of its content without
    the :data:`TIMING_KEYS` (rewritten canonically)."""
    data = path.read_bytes()
    try:
        if path.suffix == ".json":
            data = json.dumps(_without_timings(json.loads(data)), sort_keys=True).encode()
        elif path.suffix == ".jsonl":
            data = b"\n".join(json.dumps(_without_timings(json.loads(line)),
                                          sort_keys=True).encode()
                               for line in data.splitlines() if line.strip())
    except ValueError:
        pass  # not JSON after all: its bytes
    return hashlib.sha256(data).hexdigest()


#: the trainings' resumable state (``<stage>_train/``, :mod:`icon.training`: working
#: files that record wall-clock time) and the stage memo (``.memo/``,
#: :mod:`icon.stages.memo`: links to outputs already counted): not outputs
TRAIN_STATE = re.compile(r"(^|/)([^/]+_train|\.memo)/")


def tree_hashes(root: Path) -> dict[str, str]:
    """relative path -> :func:`output_digest` of every file under ``root``, the
    :data:`TRAIN_STATE` left out."""
    out = {}
    if root.is_dir():
        for path in sorted(root.rglob("*")):
            relative = str(path.relative_to(root))
            if path.is_file() and not TRAIN_STATE.search(relative):
                out[relative] = output_digest(path)
    return out


def lost(before: dict[str, str], after: dict[str, str]) -> list[str]:
    """The files of ``before`` missing or changed in ``after``."""
    return sorted(k for k, v in before.items() if after.get(k) != v)


def failed_message(workdir: Path, subject: str) -> tuple[str | None, bool]:
    """The first "job failed: ..." message in the logs of ``subject``'s jobs, and whether
    any of its logs holds a Python traceback."""
    message, traceback = None, False
    for path in sorted((workdir / "logs").glob(f"*/{subject}.log")):
        text = path.read_text(errors="replace")
        traceback |= TRACEBACK in text
        match = re.search(r"job failed: (.*)", text)
        if match and message is None:
            message = match.group(1)
    return message, traceback


# ---------------------------------------------------------------- system cases


@contextlib.contextmanager
def mounted_tmpfs(path: Path, size: str) -> Iterator[None]:
    """A tmpfs of ``size`` (e.g. "4m") mounted at ``path`` for the block (needs root)."""
    path.mkdir(parents=True, exist_ok=True)
    options = f"size={size}"
    subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], check=True,
                   capture_output=True)
    try:
        yield
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False, capture_output=True)


@contextlib.contextmanager
def read_only_bind(path: Path) -> Iterator[None]:
    """``path`` remounted read-only for the block (a bind mount onto itself; needs root)."""
    subprocess.run(["mount", "--bind", str(path), str(path)], check=True, capture_output=True)
    try:
        subprocess.run(["mount", "-o", "remount,ro,bind", str(path)], check=True,
                       capture_output=True)
        yield
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False, capture_output=True)


def can_mount() -> str | None:
    """None if this process may mount file systems, else why not."""
    if os.geteuid() != 0:
        return "mounting a tmpfs needs root"
    with tempfile.TemporaryDirectory() as tmp:
        try:
            with mounted_tmpfs(Path(tmp) / "m", "1m"):
                pass
        except (subprocess.CalledProcessError, FileNotFoundError) as exc:
            return f"mount failed here ({exc})"
    return None


# ---------------------------------------------------------------- the benchmark


def add_arguments(parser) -> None:
    parser.add_argument("--workdir", type=Path, default=None,
                        help="scratch folder (default: a temporary one, removed after)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch folder")
    parser.add_argument("--groups", nargs="+", choices=GROUPS, default=list(GROUPS),
                        help="which groups of cases to run (default: all)")


#: the groups of cases, in the order they run
GROUPS = ("inputs", "folders", "config", "machine", "identical", "resume")


class _Tally:
    """Per-case results and the totals."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self.skipped: dict[str, str] = {}

    def add(self, name: str, expect: str, ok: bool, message: str | None, traceback: bool,
            problem: str | None = None) -> None:
        row = {"case": name, "expect": expect, "ok": bool(ok and not traceback),
               "message": message, "traceback": bool(traceback), "problem": problem}
        if traceback and problem is None:
            row["problem"] = "a Python traceback"
        self.rows.append(row)
        log.info("case %-28s %-7s %s %s", name, expect, "ok " if row["ok"] else "BAD",
                 row["problem"] or (message or "")[:160])

    def error_case(self, name: str, run: Run, needle: str, workdir: Path | None = None) -> None:
        """A run that must stop with ``needle`` (a regular expression) on its console or,
        for a failed job, in that job's log under ``workdir``."""
        logs = "" if workdir is None else "\n".join(
            p.read_text(errors="replace") for p in sorted((workdir / "logs").glob("*/*.log")))
        match = re.search(needle, run.output, re.DOTALL) or re.search(needle, logs, re.DOTALL)
        message = None
        if match is not None:
            text = match.string
            line0 = text.rfind("\n", 0, match.start()) + 1
            line1 = text.find("\n", match.end())
            message = text[line0:line1 if line1 >= 0 else None].strip()[:400]
        traceback = TRACEBACK in run.output or TRACEBACK in logs
        self.add(name, "error", run.returncode != 0 and match is not None, message, traceback,
                 None if match is not None else f"no message matching {needle!r}")


@dataclasses.dataclass
class _Scene:
    """What the groups share: the scratch folder, the person, the work folder whose
    good subjects must survive every case, and the outputs lost so far."""

    scratch: Path
    person: np.ndarray
    mask: np.ndarray
    tally: _Tally
    input_files: Path = dataclasses.field(init=False)
    input_link: Path = dataclasses.field(init=False)
    work: Path = dataclasses.field(init=False)
    config: Path = dataclasses.field(init=False)
    good: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    lost_files: list[str] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        self.input_files = _made(self.scratch / "input_files")
        self.input_link = self.scratch / "input"  # the workflow reads it through a symlink
        if not self.input_link.is_symlink():
            self.input_link.symlink_to(self.input_files)
        self.work = _made(self.scratch / "work")
        self.config = write_config(self.scratch / "config.yaml", self.input_link)

    def finish_good_subjects(self) -> None:
        """Run the good subjects to their fit; remember every output's hash."""
        write_good_inputs(self.input_files, self.person)
        first = run_workflow(self.work, self.config, *fit_targets(list(GOOD)))
        if first.returncode != 0:
            raise RuntimeError(f"the good subjects did not finish:\n{first.output[-3000:]}")
        self.good = {s: tree_hashes(self.work / "results" / s) for s in GOOD}

    def check_good(self, after: str) -> None:
        """Count the good outputs missing or changed after case ``after``."""
        for s, before in self.good.items():
            gone = lost(before, tree_hashes(self.work / "results" / s))
            if gone:
                log.warning("after %s: %d outputs of %s lost or changed", after, len(gone), s)
                self.lost_files.extend(f"{s}/{g} (after {after})" for g in gone)


def run(workdir: Path | None = None, keep: bool = False,
        groups: list[str] | tuple[str, ...] = GROUPS) -> dict:
    """The robustness benchmark (see the module docstring), the ``groups`` of
    :data:`GROUPS` chosen."""
    started = time.perf_counter()
    if not logging.getLogger().handlers:  # progress on stderr, case by case
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    unknown = set(groups) - set(GROUPS)
    if unknown:
        raise ValueError(f"unknown groups {sorted(unknown)} (known: {', '.join(GROUPS)})")
    scratch = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="robust_"))
    scratch.mkdir(parents=True, exist_ok=True)
    os.chmod(scratch, 0o755)
    tally = _Tally()
    identical: dict[str, Any] = {}
    resumed: dict[str, Any] = {}
    try:
        log.info("rendering the corpus's person ...")
        person, mask = make_person()
        scene = _Scene(scratch, person, mask, tally)
        if set(groups) - {"identical", "resume"}:
            scene.finish_good_subjects()
        for group, cases in (("inputs", _input_cases), ("folders", _folder_cases),
                             ("config", _config_cases), ("machine", _machine_cases)):
            if group in groups:
                log.info("--- %s", group)
                cases(scene)
        if "identical" in groups or "resume" in groups:
            log.info("--- identical")
            identical = identical_runs(scratch, person)
        if "resume" in groups:
            log.info("--- resume")
            resumed = resume_cases(scene, identical.get("reference"))
    finally:
        if not keep and workdir is None:
            shutil.rmtree(scratch, ignore_errors=True)
    errors = [r for r in tally.rows if r["expect"] == "error"]
    through = [r for r in tally.rows if r["expect"] == "through"]
    return {
        "cases": len(tally.rows),
        "expected_errors": len(errors),
        "clear_errors": sum(r["ok"] for r in errors),
        "expected_through": len(through),
        "went_through": sum(r["ok"] for r in through),
        "tracebacks": sum(r["traceback"] for r in tally.rows),
        "outputs_lost": len(scene.lost_files),
        "lost_files": scene.lost_files[:20],
        "failures": [r["case"] for r in tally.rows if not r["ok"]],
        "skipped": tally.skipped,
        "runs_identical": identical.get("runs_identical"),
        "identical": {k: v for k, v in identical.items() if k != "reference"},
        "resumed_identical": resumed.get("resumed_identical"),
        "kills": resumed.get("kills"),
        "seconds": round(time.perf_counter() - started, 1),
        "per_case": tally.rows,
    }


def _input_cases(scene: _Scene) -> None:
    """Every bad input at once, beside the good subjects (one workflow run)."""
    tally, work = scene.tally, scene.work
    cases = write_input_corpus(scene.input_files, scene.person, scene.mask,
                               scene.scratch / "elsewhere")
    (scene.input_files / "dangling.mp4").symlink_to(scene.scratch / "nowhere.mp4")
    subjects = list(discover_subjects(scene.input_link))
    corpus = run_workflow(work, scene.config, *corpus_targets(subjects, FIT_CASES))
    named = re.search(r"ignoring \S*dangling.mp4: not a video", corpus.output) is not None
    tally.add("dangling_symlink", "error", named, None, False,
              None if named else "the dangling link is not named")
    for case in cases:
        results = work / "results" / case.name
        message, traceback = failed_message(work, case.name)
        if case.expect == "error":
            found = message is not None and re.search(case.needle, message) is not None
            on_console = message is not None and message[:60] in corpus.output
            problem = None if found and on_console else (
                f"no failure message matching {case.needle!r}" if not found
                else "the message is not on the console")
            tally.add(case.name, "error", found and on_console, message, traceback, problem)
        else:
            problem = message or _landmarks(results) or (case.check and case.check(results))
            tally.add(case.name, "through", problem is None, message, traceback, problem)
    tally.add("corpus_console", "error", TRACEBACK not in corpus.output, None,
              TRACEBACK in corpus.output)
    scene.check_good("the bad inputs")


def _folder_cases(scene: _Scene) -> None:
    """The input folder itself: missing, empty, two inputs with one name."""
    scratch = scene.scratch
    for name, folder, needle in (
            ("missing_input_folder", scratch / "no_such_folder", r"does not exist"),
            ("empty_input_folder", _made(scratch / "empty_input"), r"holds no subjects"),
            ("name_clash", _clash(scratch / "clash"), r"two inputs map to the subject name "
                                                      r"'a_b'.*rename one")):
        cfg = write_config(scratch / f"{name}.yaml", folder)
        scene.tally.error_case(name, run_workflow(scene.work, cfg, "-n"), needle)
    scene.check_good("the input-folder cases")


def _config_cases(scene: _Scene) -> None:
    """Bad config values and the bad files a config names: each must stop the run
    before any job, although the good subjects' outputs exist and would be redone."""
    scratch = scene.scratch
    truncated = scratch / "truncated.pt"
    packaged = REPO / "icon" / "normals" / "weights" / "normals.pt"
    truncated.write_bytes(packaged.read_bytes()[: packaged.stat().st_size // 3])
    params = _made(scratch / "params" / "good_images")
    (params / "000000.json").write_text(json.dumps({"betas": [0.0] * 10, "pose": [0.0] * 72}))
    for name, sections, needle in (
            ("config_unknown_key", {"frames": {"strid": 2}},
             r"config key 'frames.strid' is not allowed"),
            ("config_wrong_type", {"segment": {"size": "big"}},
             r"config key 'segment.size' = 'big': must be an integer"),
            ("config_out_of_range", {"segment": {"margin": -1}},
             r"config key 'segment.margin' = -1: must be >= 0"),
            ("truncated_normals_checkpoint", {"normals": {"checkpoint": str(truncated)}},
             r"config key 'normals.checkpoint': \S*truncated.pt is not a whole checkpoint"),
            ("truncated_implicit_checkpoint", {"reconstruct": {"checkpoint": str(truncated)}},
             r"config key 'reconstruct.checkpoint': \S*truncated.pt is not a whole checkpoint"),
            ("truncated_lifter_checkpoint", {"hps": {"lifter": str(truncated)}},
             r"config key 'hps.lifter': \S*truncated.pt is not a whole checkpoint"),
            ("params_dir_wrong_keys", {"hps": {"params_dir": str(scratch / "params")}},
             r"000000.json: missing key 'shape'")):
        cfg = write_config(scratch / f"{name}.yaml", scene.input_link, **sections)
        done = run_workflow(scene.work, cfg, *fit_targets(list(GOOD)),
                            "results/good_images/mesh_sheet.png")
        scene.tally.error_case(name, done, needle)
        if "Execute " in done.output:
            scene.tally.rows[-1].update(ok=False, problem="jobs ran before the refusal")
        scene.check_good(name)


def _machine_cases(scene: _Scene) -> None:
    """Unreadable files, a read-only results folder, a full disk, two runs at once, two
    results folders sharing a cache."""
    tally, scratch, work, config = scene.tally, scene.scratch, scene.work, scene.config
    # an unreadable input: as root (who reads everything) the stage runs as nobody
    secret = _made(scratch / "secret") / "secret.png"
    write_image(secret, scene.person)
    secret.chmod(0)
    if os.geteuid() == 0:
        message = _frames_as_nobody(secret, scratch / "secret" / "frames")
        ok = message is not None and "secret.png: cannot be read (Permission denied)" in message
        tally.add("unreadable_file", "error", ok, message, False,
                  None if ok else "no message naming the unreadable file")
    else:
        write_image(scene.input_files / "secret.png", scene.person)
        (scene.input_files / "secret.png").chmod(0)
        done = run_workflow(work, config, "results/secret/segment")
        (scene.input_files / "secret.png").unlink()
        tally.error_case("unreadable_file", done,
                         r"secret.png: cannot be read \(Permission denied\)", work)

    why = can_mount()
    if why is not None:
        for name in ("read_only_results", "full_disk"):
            tally.skipped[name] = why
    else:
        # a read-only results folder: a new subject cannot be written, nothing is lost
        extra = scene.input_files / "newcomer.png"
        write_image(extra, scene.person)
        with read_only_bind(work / "results"):
            ro = run_workflow(work, config, "results/newcomer/segment")
        extra.unlink()
        tally.error_case("read_only_results", ro, r"the results folder \S*results is not "
                         r"writable \(Read-only file system\)", work)
        scene.check_good("read_only_results")

        # a full disk: a results folder on a tmpfs too small for one subject's fit
        disk = scratch / "small_disk"
        with mounted_tmpfs(disk, FULL_DISK_SIZE):
            full = run_workflow(disk, config, "results/good_images/fit_sheet.png")
            tally.error_case("full_disk", full, r"No space left on device; the disk is full",
                             disk)
            leftovers = [str(p.relative_to(disk)) for p in (disk / "results").rglob(".*")
                         if ".tmp" in p.name]
        if leftovers:
            tally.rows[-1].update(ok=False, problem=f"half-written files left: {leftovers[:3]}")

    # two workflows on one results folder: the second stops, the first finishes
    extra = scene.input_files / "latecomer.png"
    write_image(extra, scene.person)
    command = workflow_command(work, config, *fit_targets(["latecomer"]))
    first = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any((work / ".snakemake" / "locks").glob("*")):
        time.sleep(0.2)
    second = run_workflow(work, config, *fit_targets(["latecomer"]))
    first_out, _ = first.communicate(timeout=RUN_TIMEOUT_S)
    tally.error_case("two_runs_one_folder", second, r"(?i)directory cannot be locked")
    tally.add("first_run_finishes", "through", first.returncode == 0, None,
              TRACEBACK in first_out, None if first.returncode == 0 else first_out[-500:])
    scene.check_good("two_runs_one_folder")

    # two results folders sharing one fresh cache: both finish
    env = {**os.environ, "ICON_CACHE_DIR": str(scratch / "shared_cache")}
    env.pop("WARP_CACHE_PATH", None)
    runs = []
    for k in range(2):
        command = workflow_command(_made(scratch / f"cache_user_{k}"), config,
                                   "results/good_images/fit_sheet.png")
        runs.append(subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, env=env))
    outs = [p.communicate(timeout=RUN_TIMEOUT_S)[0] for p in runs]
    both = all(p.returncode == 0 for p in runs)
    tally.add("two_folders_one_cache", "through", both, None, any(TRACEBACK in o for o in outs),
              None if both else "; ".join(o[-300:] for o in outs))


#: a tmpfs this small fills up during one subject's body fit
FULL_DISK_SIZE = "700k"


def _frames_as_nobody(source: Path, out: Path) -> str | None:
    """Run the frames stage on ``source`` in a child process that has dropped root for
    user nobody; return the error message it reported (None if it succeeded)."""
    out.parent.chmod(0o777)
    context = multiprocessing.get_context("fork")
    parent, child = context.Pipe()
    process = context.Process(target=_frames_child, args=(source, out, child))
    process.start()
    message = parent.recv() if parent.poll(120) else "(the child did not answer)"
    process.join(30)
    return message


def _frames_child(source: Path, out: Path, pipe: Any) -> None:
    os.setgroups([])
    os.setgid(65534)
    os.setuid(65534)
    try:
        extract_frames(source, out)
        pipe.send(None)
    except Exception as exc:  # noqa: BLE001 - the message is the result
        pipe.send(user_message(exc) or f"(a bug: {exc!r})")


#: the avatar stage at a size that trains in seconds (its code path, not a useful avatar)
#: (the workflow tests use it too)
TINY_AVATAR: dict[str, Any] = {
    "resolution": 48, "texture_size": 64, "motion": {"keys": 2, "frames_per_key": 2},
    "train": {"points_per_frame": 256, "skin_steps": 4, "shape_steps": 4, "pose_dim": 4,
              "log_every": 2, "checkpoint_every": 2}}


def identical_runs(scratch: Path, person: np.ndarray) -> dict[str, Any]:
    """The whole tiny chain (frames to avatar) run twice in two folders from the same
    input and config: are all outputs byte-identical?

    Returns:
        ``runs_identical`` (bool), ``compared_files``, ``differing`` (the first 20 paths,
        relative to ``results/``), ``seconds`` (both runs).
    """
    started = time.perf_counter()
    source = _made(scratch / "identical_input")
    write_video(source / "clip.mp4", [person, person[:, ::-1]])
    config = write_config(scratch / "identical.yaml", source,
                          avatar={**TINY_AVATAR, "subjects": "all"})
    hashes, ok = [], True
    for k in range(2):  # (the first run is also the reference of kill_and_rerun)
        where = _made(scratch / f"identical_{k}")
        done = run_workflow(where, config)
        ok &= done.returncode == 0
        if done.returncode != 0:
            log.warning("identical run %d failed:\n%s", k, done.output[-2000:])
        hashes.append(tree_hashes(where / "results"))
    paths = sorted(set(hashes[0]) | set(hashes[1]))
    differing = [p for p in paths if hashes[0].get(p) != hashes[1].get(p)]
    return {"runs_identical": bool(ok and paths and not differing),
            "compared_files": len(paths), "differing": differing[:20],
            "seconds": round(time.perf_counter() - started, 1),
            "reference": hashes[0] if ok else None}


#: (job, stage): the stages killed in the middle (and synth_shard; the trainings:
#: icon.bench.resume)
KILL_STAGES = (("observe", "fit_body"), ("meshes", "refine"), ("meshes", "reconstruct"))
#: the trainings killed after a checkpoint (:func:`icon.bench.resume.kill_and_resume`)
KILL_TRAININGS = ("train_implicit", "train_normals", "avatar")


def _started(where: Path, rule: str, stage: str | None) -> bool:
    """Has a job of ``rule`` started (its log exists) and, with ``stage``, that stage of it
    (icon.stages.memo logs "<stage> <item>: running")?"""
    marker = re.compile(rf"icon\.stages\.memo: {re.escape(stage or '')} \S+: running")
    return any(stage is None or marker.search(path.read_text(errors="replace"))
               for path in (where / "logs" / rule).glob("**/*.log"))


def kill_and_rerun(where: Path, config: Path, rule: str, reference: dict[str, str] | None,
                   *targets: str, stage: str | None = None) -> dict[str, Any]:
    """Run the workflow to ``targets`` in ``where``, kill it (SIGKILL to Snakemake and its
    jobs) a moment after a job of ``rule`` (and in it, ``stage``) started, then run the
    same command again: does it finish, and are its outputs those of an uninterrupted run
    (``reference``: the :func:`tree_hashes` of its ``results/``)?"""
    started = time.perf_counter()
    _made(where)
    proc = subprocess.Popen(workflow_command(where, config, *targets), cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline, killed = time.time() + RUN_TIMEOUT_S, False
    while time.time() < deadline and proc.poll() is None:
        if _started(where, rule, stage):
            time.sleep(KILL_DELAY_S if stage is None else STAGE_KILL_DELAY_S)
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                killed = True
            break
        time.sleep(0.1)
    proc.wait()
    again = run_workflow(where, config, *targets)
    after = tree_hashes(where / "results")
    differing = None if reference is None else sorted(
        k for k in set(after) | set(reference) if reference.get(k) != after.get(k))
    return {"rule": rule if stage is None else f"{rule}/{stage}", "killed": killed,
            "finished": again.returncode == 0,
            "identical": None if differing is None else not differing,
            "differing": (differing or [])[:10], "traceback": TRACEBACK in again.output,
            "seconds": round(time.perf_counter() - started, 1)}


#: a synthetic-data target that takes a few seconds per shard
TINY_SYNTH = {"seed": 1, "shards": {"train": 2, "val": 0, "test-fp": 0, "test-nfp": 0},
              "subjects_per_shard": 1, "views": 2, "size": 64, "resolution": 64}


#: seconds between a job's start (its log appears) and the kill
KILL_DELAY_S = 3.0
#: seconds between a stage's start (its "running" line in the job's log) and the kill
STAGE_KILL_DELAY_S = 0.3


def resume_cases(scene: _Scene, reference: dict[str, str] | None) -> dict[str, Any]:
    """Kill each long stage in the middle and run again (``resumed_identical``: every
    one finished and equals an uninterrupted run)."""
    from icon.bench.resume import kill_and_resume  # lazy: it imports torch (see make_person)

    scratch = scene.scratch
    config = write_config(scratch / "identical.yaml", scratch / "identical_input",
                          avatar={**TINY_AVATAR, "subjects": "all"})
    synth = write_config(scratch / "synth.yaml", scratch / "identical_input", synth=TINY_SYNTH)
    synth_reference = _made(scratch / "synth_reference")
    run_workflow(synth_reference, synth, "synth")
    rows = []
    for rule, stage, cfg, ref, targets in (
            *((r, s, config, reference, ()) for r, s in KILL_STAGES),
            ("synth_shard", None, synth, tree_hashes(synth_reference / "results"),
             ("synth",))):
        name = rule if stage is None else stage
        row = kill_and_rerun(scratch / f"killed_{name}", cfg, rule, ref, *targets,
                             stage=stage)
        scene.tally.add(f"killed_in_{name}", "through", row["killed"] and row["finished"],
                        None, row["traceback"], None if row["killed"] and row["finished"]
                        else ("not killed in time" if not row["killed"] else "did not finish"))
        rows.append(row)
        log.info("killed in %s: %s", name, row)
    for stage in KILL_TRAININGS:
        try:
            row = kill_and_resume(stage, scene.scratch / f"resume_{stage}")
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            row = {"stage": stage, "identical": False, "error": str(exc)[-500:]}
        ok = bool(row.get("identical")) and row.get("resumed_from_step") not in (None, 0)
        scene.tally.add(f"killed_in_{stage}", "through", ok, None, False,
                        None if ok else f"resumed from {row.get('resumed_from_step')}, "
                                        f"identical {row.get('identical')}")
        rows.append(row)
        log.info("killed in %s: %s", stage, row)
    return {"resumed_identical": all(r.get("identical") is True and r.get("finished", True)
                                     for r in rows), "kills": rows}


def _made(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def _clash(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_image(folder / "a b.png", np.zeros((8, 8, 3), np.uint8))
    write_image(folder / "a_b.png", np.zeros((8, 8, 3), np.uint8))
    return folder
