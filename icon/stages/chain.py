"""A subject's stages in two jobs: ``observe`` (frames -> segment -> landmarks -> fit) and
``meshes`` (refine -> reconstruct -> clean -> colour of every fitted frame).

Each job is one process: Python, torch and the networks start once per subject instead of
once per stage and frame (a photo went through eleven jobs, most of whose time was
start-up). The stages themselves are the functions of :mod:`icon.stages.frames`,
:mod:`~icon.stages.segment`, :mod:`~icon.stages.hps`, :mod:`~icon.stages.refine`,
:mod:`~icon.stages.reconstruct`, :mod:`~icon.stages.clean`, :mod:`~icon.stages.colour` and
the contact sheets of :mod:`~icon.stages.preview`, unchanged; a
:class:`~icon.stages.memo.Memo` under ``<subject>/.memo`` keeps every finished stage, so
that a changed setting reruns only the stages it affects (and a killed job restarts at the
stage it was in).

Layout of a subject folder (``results/<subject>``), one folder per stage as before::

    frames/  segment/  segment_sheet.png  landmarks.json  fit/  fit_sheet.png   (observe)
    refine/<frame>/  mesh_raw/<frame>.ply|.json  mesh/<frame>/  coloured/<frame>/
    mesh_sheet.png                                                               (meshes)

Both functions return a record of what ran: per stage, the runs, how many were restored
from the memo and the seconds.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from icon import weights
from icon.stages.clean import clean_frame
from icon.stages.colour import colour_frame, colour_settings
from icon.stages.frames import extract_frames
from icon.stages.hps import (
    FitError,
    detect_subject_landmarks,
    fit_subject,
    read_fit_index,
    write_failed_fit,
)
from icon.stages.joblog import LOG_FORMAT
from icon.stages.memo import Memo
from icon.stages.per_frame import (
    BODY_MESH,
    MESH_OVERLAY,
    MESH_PLY,
    NORMAL_BACK,
    NORMAL_FRONT,
    REFINED_BODY,
    TURNTABLE,
)
from icon.stages.preview import fit_contact_sheet, mesh_sheet, segment_contact_sheet
from icon.stages.reconstruct import reconstruct_frame
from icon.stages.refine import refine_frame, refine_settings
from icon.stages.segment import segment_frames

log = logging.getLogger(__name__)

#: the memo's folder inside a subject folder
MEMO_DIR = ".memo"
#: folder / file names of the stages inside a subject folder
FRAMES, SEGMENT, SEGMENT_SHEET = "frames", "segment", "segment_sheet.png"
LANDMARKS, FIT, FIT_SHEET = "landmarks.json", "fit", "fit_sheet.png"
REFINE, MESH_RAW, MESH, COLOURED, MESH_SHEET = (
    "refine", "mesh_raw", "mesh", "coloured", "mesh_sheet.png")
#: a worker process of the meshes job costs about what a frame does (its Python, torch
#: and networks): each one gets at least this many frames
FRAMES_PER_WORKER = 4
#: what each job writes into the subject folder
OBSERVE_OUTPUTS = (FRAMES, SEGMENT, SEGMENT_SHEET, LANDMARKS, FIT, FIT_SHEET)
MESHES_OUTPUTS = (REFINE, MESH_RAW, MESH, COLOURED, MESH_SHEET)


def _record(memo: Memo, started: float, **extra: Any) -> dict[str, Any]:
    return {**extra, "stages": memo.summary(),
            "seconds": round(time.perf_counter() - started, 3)}


def observe_subject(source: str | os.PathLike, subject_dir: str | os.PathLike, *,
                    frames: Mapping[str, Any] | None = None,
                    segment: Mapping[str, Any] | None = None,
                    fit: Mapping[str, Any] | None = None,
                    video: bool | None = None,
                    params_dir: str | os.PathLike | None = None,
                    memo: bool = True) -> dict[str, Any]:
    """Frames, person crops, landmarks and the fitted body of one subject, with their
    contact sheets.

    Args:
        source: the subject's video, image folder or image.
        subject_dir: the subject's results folder (see the module docstring).
        frames: keyword arguments of :func:`icon.stages.frames.extract_frames`.
        segment: keyword arguments of :func:`icon.stages.segment.segment_frames`.
        fit: the fit settings (:func:`icon.stages.hps.fit_subject` ``settings``; a
            ``lifter`` path in them is an input of the fit).
        video, params_dir: as :func:`icon.stages.hps.fit_subject`.
        memo: keep and reuse finished stages (False: run all, keep nothing).

    Returns:
        ``{"subject", "fitted", "stages", "seconds"}``. A subject none of whose frames can
        be fitted is not an error here: its fit folder records why
        (:func:`icon.stages.hps.write_failed_fit`), the stages before it stay, and
        :func:`mesh_subject` raises the :class:`~icon.stages.hps.FitError`.
    """
    started = time.perf_counter()
    root = Path(subject_dir)
    name = root.name
    frames, segment, fit = dict(frames or {}), dict(segment or {}), dict(fit or {})
    m = Memo(root / MEMO_DIR, enabled=memo)
    out = {k: root / k for k in OBSERVE_OUTPUTS}
    m.run("frames", name, settings=frames, inputs=[source], outputs=[out[FRAMES]],
          compute=lambda: extract_frames(source, out[FRAMES], **frames))
    m.run("segment", name, settings=segment, inputs=[out[FRAMES]], outputs=[out[SEGMENT]],
          compute=lambda: segment_frames(out[FRAMES], out[SEGMENT], **segment))
    m.run("segment_sheet", name, settings=None, inputs=[out[SEGMENT]],
          outputs=[out[SEGMENT_SHEET]],
          compute=lambda: segment_contact_sheet(out[SEGMENT], out[SEGMENT_SHEET]))
    m.run("landmarks", name, settings=None, inputs=[out[SEGMENT]], outputs=[out[LANDMARKS]],
          compute=lambda: detect_subject_landmarks(out[SEGMENT], out[LANDMARKS]))
    lifter = fit.get("lifter")
    if lifter == "packaged":
        lifter = weights.LIFTER

    def do_fit():
        try:
            fit_subject(out[SEGMENT], out[LANDMARKS], out[FIT], video=video,
                        params_dir=params_dir, settings=fit)
        except FitError as e:  # keep what came before; the meshes job reports it
            log.error("%s", e)
            write_failed_fit(out[FIT], str(e))

    m.run("fit_body", name, settings={"fit": fit, "video": video, "params_dir": str(params_dir)},
          inputs=[out[SEGMENT], out[LANDMARKS], lifter, params_dir], outputs=[out[FIT]],
          compute=do_fit)
    m.run("fit_sheet", name, settings=None, inputs=[out[FIT]], outputs=[out[FIT_SHEET]],
          compute=lambda: fit_contact_sheet(out[FIT], out[FIT_SHEET]))
    fitted = read_fit_index(out[FIT])["fitted"]
    return _record(m, started, subject=name, fitted=fitted)


class _Models:
    """The body model and networks of the meshes job, loaded when a stage first needs
    them (a rerun whose stages are all restored loads nothing)."""

    def __init__(self, paths: Mapping[str, str | None]) -> None:
        self._paths = paths  # "normals", "loop" (the image-only pair), "implicit"
        self._loaded: dict[str, Any] = {}

    def get(self, what: str) -> Any:
        if what not in self._loaded:
            if what == "body":
                # lazy: torch and the networks' modules take seconds to import, and a
                # rerun whose stages are all restored needs none of them
                from icon.body import load_body_model

                self._loaded[what] = load_body_model("anny")
            elif what == "implicit":
                # lazy: as the body model's
                from icon.implicit.train import load_implicit

                self._loaded[what] = load_implicit(self._paths["implicit"])
            else:
                # lazy: as the body model's
                from icon.normals.predict import load_normals

                variant = "noprior" if what == "loop" else "prior"
                self._loaded[what] = load_normals(self._paths[what], variant=variant)
        return self._loaded[what]


def _mesh_frames(root: Path, frames: list[str], settings: dict[str, Any],
                 paths: dict[str, str | None], memo: bool) -> list[tuple[str, str, bool, float]]:
    """Refine, reconstruct, clean and colour ``frames`` of the subject folder ``root`` in
    this process (see :func:`mesh_subject`); the memo's runs."""
    refine, reconstruct, clean = settings["refine"], settings["reconstruct"], settings["clean"]
    models = _Models(paths)
    m = Memo(root / MEMO_DIR, enabled=memo)
    segment, fit = root / SEGMENT, root / FIT
    for frame in frames:
        crop, params = segment / f"{frame}.png", fit / f"{frame}.npz"
        refined = root / REFINE / frame
        raw = root / MESH_RAW / f"{frame}.ply"
        cleaned, coloured = root / MESH / frame, root / COLOURED / frame

        def do_refine(crop=crop, params=params, refined=refined):
            refine_frame(crop, params, refined, settings=refine,
                         normals_checkpoint=paths["normals"],
                         loop_normals_checkpoint=paths["loop"], body=models.get("body"),
                         net=models.get("normals"),
                         loop_net=models.get("loop") if paths["loop"] else None)

        m.run("refine", frame,
              settings={"refine": refine, "normals": paths["normals"], "loop": paths["loop"]},
              inputs=[crop, params, paths["normals"], paths["loop"]],
              outputs=[refined], compute=do_refine)
        m.run("reconstruct", frame,
              settings={"reconstruct": reconstruct, "implicit": paths["implicit"]},
              inputs=[refined / REFINED_BODY, refined / NORMAL_FRONT,
                      refined / NORMAL_BACK, paths["implicit"]],
              outputs=[raw, raw.with_suffix(".json")],
              compute=lambda refined=refined, raw=raw: reconstruct_frame(
                  refined, raw, settings=reconstruct, implicit_checkpoint=paths["implicit"],
                  body=models.get("body"), model=models.get("implicit")))
        m.run("clean", frame, settings=clean, inputs=[raw], outputs=[cleaned],
              compute=lambda raw=raw, cleaned=cleaned: clean_frame(raw, cleaned,
                                                                   settings=clean))
        m.run("colour", frame, settings=settings["colour"],
              inputs=[cleaned / MESH_PLY, crop, refined / REFINED_BODY, refined / BODY_MESH],
              outputs=[coloured],
              compute=lambda c=cleaned, crop=crop, r=refined, o=coloured: colour_frame(
                  c, crop, r, o, body=models.get("body"), **settings["colour"]))
    return m.runs


def _worker_init() -> None:
    """A worker process of :func:`mesh_subject`: one thread (the numbers of a one-thread
    run, whatever the worker count), logging to the job's log (its inherited stderr)."""
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)


def mesh_subject(subject_dir: str | os.PathLike, *,
                 refine: Mapping[str, Any] | None = None,
                 reconstruct: Mapping[str, Any] | None = None,
                 clean: Mapping[str, Any] | None = None,
                 colour: Mapping[str, Any] | None = None,
                 normals_checkpoint: str | os.PathLike | None = None,
                 loop_normals_checkpoint: str | os.PathLike | None = None,
                 implicit_checkpoint: str | os.PathLike | None = None,
                 memo: bool = True, workers: int = 1) -> dict[str, Any]:
    """The clothed mesh of every fitted frame of a subject (refine, reconstruct, clean,
    colour; the stage functions of :mod:`icon.stages.refine`, :mod:`~icon.stages.reconstruct`,
    :mod:`~icon.stages.clean` and :mod:`~icon.stages.colour`) and its contact sheet.

    Args:
        subject_dir: the subject's results folder, with the outputs of
            :func:`observe_subject`.
        refine, reconstruct, clean, colour: the settings of those stages (the
            workflow's sections; ``reconstruct`` without ``checkpoint``; ``colour``:
            ``texture``, see :func:`~icon.stages.colour.colour_frame`).
        normals_checkpoint, loop_normals_checkpoint, implicit_checkpoint: the networks
            (None: the packaged ones); the loop's pair is read only when
            ``refine["loop_normals"]`` is "noprior".
        memo: keep and reuse finished stages (False: run all, keep nothing).
        workers: processes that share the frames (each one thread, loading the networks
            once; at most one per :data:`FRAMES_PER_WORKER` frames; 1: this process).
            The outputs do not depend on it. The workers are spawned, so they import the
            calling script: call this under ``if __name__ == "__main__":`` there.

    Returns:
        ``{"subject", "frames", "workers", "stages", "seconds"}``.

    Raises:
        FitError: no frame of the subject was fitted (the fit folder says why).
    """
    started = time.perf_counter()
    root = Path(subject_dir)
    settings = {"refine": dict(refine or {}), "reconstruct": dict(reconstruct or {}),
                "clean": dict(clean or {}), "colour": colour_settings(colour)}
    uses_loop_net = refine_settings(settings["refine"])[0].loop_normals == "noprior"

    def text(path):
        return None if path is None else str(path)

    paths = {"normals": text(normals_checkpoint),
             "loop": text(loop_normals_checkpoint) if uses_loop_net else None,
             "implicit": text(implicit_checkpoint)}
    if uses_loop_net and paths["loop"] is None:
        paths["loop"] = str(weights.NORMALS_NOPRIOR)
    index = read_fit_index(root / FIT)
    frames = index["fitted"]
    if not frames:
        raise FitError(index.get("error") or f"{root / FIT}: no frame of the subject was fitted")
    workers = max(1, min(int(workers), len(frames) // FRAMES_PER_WORKER))
    m = Memo(root / MEMO_DIR, enabled=memo)
    if workers == 1:
        m.runs.extend(_mesh_frames(root, frames, settings, paths, memo))
    else:
        shares = [frames[k::workers] for k in range(workers)]
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_worker_init) as pool:
            for runs in pool.map(_mesh_frames, [root] * workers, shares,
                                 [settings] * workers, [paths] * workers, [memo] * workers):
                m.runs.extend(runs)
    coloured_dirs = [root / COLOURED / f for f in frames]
    sheet = root / MESH_SHEET
    m.run("mesh_sheet", root.name, settings=None,
          inputs=[d / name for d in coloured_dirs for name in (MESH_OVERLAY, TURNTABLE)],
          outputs=[sheet], compute=lambda: mesh_sheet(coloured_dirs, sheet))
    for folder in (REFINE, MESH_RAW, MESH, COLOURED):  # a subject's folders exist even if
        (root / folder).mkdir(parents=True, exist_ok=True)  # Snakemake removed them
    return _record(m, started, subject=root.name, frames=frames, workers=workers)
