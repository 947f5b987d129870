"""The paper's comparison table on our synthetic test splits.

Protocol
--------
- **Frames.** ``subjects`` held-out people of each test split (test-fp: the training pose
  families; test-nfp: the held-out families ``kick``, ``sitting``, ``dance``, as
  CAPE-NFP), made by :func:`icon.synth.generate.make_subject` with the synth seed, one
  512^2 view each (:func:`~icon.synth.generate.render_views` with ``views=1``: the same
  frames as ``python -m icon.bench implicit`` and ``frame``). Subject ``index`` of a split
  is always the same person, so a larger evaluation contains the smaller one.
- **Perturbed body**: the ground-truth body with the paper's noise at full scale
  (:func:`icon.body.perturb.perturb_params`: pose += 0.15 mu rad, shape += 0.125 mu), one
  draw per frame from ``SeedSequence([seed, split, index])``.
- **Metrics** (:mod:`icon.metrics`): Chamfer and P2S in cm with ``samples`` points on each
  surface, the normal image error over 4 views (0/90/180/270 degrees) at 512^2, each
  against the ground-truth clothed mesh; per split the mean over its frames, "all" the
  mean over the frames of both splits.
- **Alignment.** Every row except the HPS fit is in the ground truth's frame through the
  frame's known camera (reconstructions are made in the body frame the camera maps into
  the image): "camera". The fit has its own camera; its body is carried into the ground
  truth's frame through the image (``gt_camera.from_ndc(fit_camera.to_ndc(v))``: x, y and
  scale from the two cameras, the unobservable depth offset from nothing) and then
  aligned by two-way similarity ICP to the clothed ground truth
  (:func:`icon.metrics.align.icp_align` started from there, ``symmetric=True``: the
  reconstruction's points paired with the truth's surface and the truth's points with the
  reconstruction's, as ``python -m icon.bench real`` aligns; one-way, a badly fitted mesh
  shrank onto the truth's inside, to 0.67-0.72 of its size on a val frame, and came out
  further from it than without any alignment): reported as "image + similarity ICP", next
  to the ground-truth body moved by the same ICP, and not comparable one-to-one with the
  camera rows (ICP removes the depth, placement and scale error a camera-aligned row
  keeps, and may inflate a naked body a little towards the clothes).
- **Reconstructions** are the implicit surface as extracted (largest connected piece, at
  ``resolution``), not cleaned, for every method alike.

Each row is one function of :data:`ROWS`; a row whose model is missing says so in the
table (``missing``) instead of being filled in, and a frame a producer cannot handle (no
MediaPipe landmarks, an empty surface) is left out of that row and counted.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.body.perturb import perturb_params
from icon.eval.table import METRICS, SPLITS, Table, TableRow, write_table
from icon.hps.fit import fit_frames
from icon.hps.landmarks import create_pose, detect_landmarks, observation_from
from icon.implicit.features import View
from icon.implicit.global_model import load_global, reconstruct_global
from icon.implicit.reconstruct import reconstruct
from icon.implicit.train import PACKAGED_7D, PACKAGED_NOBODYNORMAL, load_implicit, predicted_view
from icon.io import write_image
from icon.metrics.align import SimilarityTransform, icp_align
from icon.metrics.normals import normal_error
from icon.metrics.surface import surface_metrics
from icon.normals.predict import load_normals
from icon.post.views import turntable_image
from icon.refine.infer import refine_with_networks
from icon.refine.loop import RefineSettings
from icon.synth.generate import subject_views
from icon.tiles import tile_grid

log = logging.getLogger(__name__)

TEST_SPLITS = SPLITS[:2]
#: the alignment of rows without the frame's camera
ALIGN_ICP = "image + similarity ICP"
COMMAND = ".venv/bin/snakemake evaluate --cores 2"


@dataclasses.dataclass
class EvalSettings:
    """The workflow's ``evaluate`` config section (see the schema for each key)."""

    subjects: int = 5  # per test split
    seed: int = 0
    resolution: int = 256
    samples: int = 20_000
    normal_size: int = 512
    rows: tuple[str, ...] | None = None  # None: every row of ROWS
    implicit: str | None = None  # checkpoints; None: the packaged ones
    implicit_nobodynormal: str | None = None
    implicit_7d: str | None = None
    global_model: str | None = None
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.rows is not None:
            self.rows = tuple(self.rows)
            unknown = set(self.rows) - {r.key for r in ROWS}
            if unknown:
                raise ValueError(f"unknown rows {sorted(unknown)}; known: "
                                 f"{[r.key for r in ROWS]}")


@dataclasses.dataclass
class TestFrame:
    """One held-out image and what is known about it.

    Attributes:
        rgb: (512, 512, 3) uint8; mask: (512, 512) bool; camera: its ``OrthoCamera``.
        gt_vertices, gt_faces: the ground-truth clothed mesh, body frame, metres.
        body_params / body_vertices: the ground-truth body (BodyParams, (V, 3) metres).
        perturbed_params / perturbed_vertices: the same with the paper's noise.
    """

    split: str
    index: int
    rgb: np.ndarray
    mask: np.ndarray
    camera: object
    gt_vertices: np.ndarray
    gt_faces: np.ndarray
    body_params: object
    body_vertices: np.ndarray
    perturbed_params: object
    perturbed_vertices: np.ndarray
    cache: dict = dataclasses.field(default_factory=dict, repr=False)


def make_test_frame(body, split: str, index: int, seed: int = 0) -> TestFrame:
    """Frame ``index`` of ``split`` (see the module docstring)."""
    view, = subject_views(body, split, index, seed)
    subject = view.subject
    gt = BodyParams.from_numpy(subject.meta["body_params"])
    rng = np.random.default_rng(np.random.SeedSequence([seed, TEST_SPLITS.index(split), index]))
    noisy = perturb_params(body, gt, rng, scale=1.0)
    with torch.no_grad():
        gt_v = body(gt).vertices[0].numpy().astype(np.float64)
        noisy_v = body(noisy).vertices[0].numpy().astype(np.float64)
    return TestFrame(split, index, view.rgb, view.mask, view.camera, subject.mesh_vertices,
                     subject.mesh_faces, gt, gt_v, noisy, noisy_v)


class Unavailable(Exception):
    """A row cannot be produced on this frame (the reason is the message)."""


class Models:
    """The networks and the body model, each loaded on first use."""

    def __init__(self, settings: EvalSettings, body=None):
        self.settings = settings
        self._body = body

    @functools.cached_property
    def body(self):
        return self._body if self._body is not None else load_body_model("anny")

    @functools.cached_property
    def faces(self) -> np.ndarray:
        return self.body.faces.numpy()

    @functools.cached_property
    def normals(self):
        return load_normals()

    @functools.cached_property
    def normals_noprior(self):
        return load_normals(variant="noprior")

    @functools.cached_property
    def implicit(self):
        return load_implicit(self.settings.implicit)

    @functools.cached_property
    def implicit_nobodynormal(self):
        return load_implicit(self.settings.implicit_nobodynormal or PACKAGED_NOBODYNORMAL)

    @functools.cached_property
    def implicit_7d(self):
        return load_implicit(self.settings.implicit_7d or PACKAGED_7D)

    @functools.cached_property
    def global_model(self):
        return load_global(self.settings.global_model)

    @functools.cached_property
    def pose(self):
        return create_pose()

    def close(self) -> None:
        if "pose" in self.__dict__:
            self.pose.close()


# ----------------------------------------------------------------------------- producers
# Each takes (frame, models) and returns (vertices (V, 3), faces (F, 3)) in the ground
# truth's body frame, metres.

def _surface(result) -> tuple[np.ndarray, np.ndarray]:
    if len(result.faces) == 0:
        raise Unavailable("empty surface")
    return result.vertices, result.faces


def _view(frame: TestFrame, models: Models, net_name: str, vertices_name: str):
    """The clothed normals ``net_name`` predicts from the image and a body (cached)."""
    key = ("view", net_name, vertices_name)
    if key not in frame.cache:
        frame.cache[key] = predicted_view(getattr(models, net_name), frame.rgb, frame.mask,
                                          getattr(frame, vertices_name), models.faces,
                                          frame.camera)
    return frame.cache[key]


def _reconstruct(models: Models, model, vertices, view, use_body_normal: bool = True):
    return _surface(reconstruct(model, vertices, models.faces, view,
                                resolution=models.settings.resolution,
                                use_body_normal=use_body_normal))


def body_gt(frame: TestFrame, models: Models):
    return frame.body_vertices, models.faces


def body_perturbed(frame: TestFrame, models: Models):
    return frame.perturbed_vertices, models.faces


def fit_split(frames: list[TestFrame], models: Models) -> None:
    """Fit the body to every frame of a split in one batch (as ``python -m icon.bench hps``;
    frames independent, ``video=False``): ``frame.cache["fit"]``. Frames fitted already
    (by an earlier row's preparation) are not fitted again."""
    observations, fitted = [], []
    for frame in (f for f in frames if "fit" not in f.cache):
        lm = detect_landmarks(frame.rgb, pose=models.pose)
        if lm is None:
            frame.cache["fit"] = Unavailable("MediaPipe found no person")
        else:
            observations.append(observation_from(lm, frame.mask))
            fitted.append(frame)
    for frame, fit in zip(fitted, fit_frames(models.body, observations, video=False)
                          if observations else [], strict=True):
        frame.cache["fit"] = fit


def body_fit(frame: TestFrame, models: Models):
    fit = frame.cache["fit"]
    if isinstance(fit, Unavailable):
        raise fit
    if not fit.ok:
        raise Unavailable(f"fit failed: {fit.reason}")
    with torch.no_grad():
        v = models.body(fit.params).vertices[0].numpy().astype(np.float64)
    v = frame.camera.from_ndc(fit.camera.to_ndc(v))  # through the image
    return _icp(frame, v, models.faces), models.faces


def _icp(frame: TestFrame, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Two-way similarity ICP of a mesh onto the clothed ground truth, started where
    ``vertices`` are (see the module docstring)."""
    v, _ = icp_align(vertices, frame.gt_vertices, frame.gt_faces, with_scale=True,
                     init=SimilarityTransform.identity(), symmetric=True, rec_f=faces)
    return v


def body_gt_icp(frame: TestFrame, models: Models):
    return _icp(frame, frame.body_vertices, models.faces), models.faces


def ours_gt_body(frame: TestFrame, models: Models):
    return _reconstruct(models, models.implicit, frame.body_vertices,
                        _view(frame, models, "normals", "body_vertices"))


def ours_no_body_normal(frame: TestFrame, models: Models):
    return _reconstruct(models, models.implicit_nobodynormal, frame.body_vertices,
                        _view(frame, models, "normals", "body_vertices"), use_body_normal=False)


def ours_7d(frame: TestFrame, models: Models):
    return _reconstruct(models, models.implicit_7d, frame.body_vertices,
                        _view(frame, models, "normals", "body_vertices"))


def ours_noprior_normals(frame: TestFrame, models: Models):
    return _reconstruct(models, models.implicit, frame.body_vertices,
                        _view(frame, models, "normals_noprior", "body_vertices"))


def ours_perturbed(frame: TestFrame, models: Models):
    return _reconstruct(models, models.implicit, frame.perturbed_vertices,
                        _view(frame, models, "normals", "perturbed_vertices"))


def ours_br(frame: TestFrame, models: Models):
    refined = refine_with_networks(models.body, frame.perturbed_params, frame.camera,
                                   frame.rgb, frame.mask, models.normals, RefineSettings())
    return _reconstruct(models, models.implicit, refined.vertices,
                        View(frame.camera, refined.cloth_front, refined.cloth_back))


def _fit_refined(frame: TestFrame, models: Models):
    """(fit, refinement) of the frame: our HPS fit (``fit_split``) refined by the loop with
    the fit's own camera (cached)."""
    if "fit_br" not in frame.cache:
        fit = frame.cache["fit"]
        if isinstance(fit, Unavailable):
            raise fit
        if not fit.ok:
            raise Unavailable(f"fit failed: {fit.reason}")
        frame.cache["fit_br"] = fit, refine_with_networks(
            models.body, fit.params, fit.camera, frame.rgb, frame.mask, models.normals,
            RefineSettings())
    return frame.cache["fit_br"]


def body_fit_br(frame: TestFrame, models: Models):
    fit, refined = _fit_refined(frame, models)
    return _icp(frame, frame.camera.from_ndc(fit.camera.to_ndc(refined.vertices)),
                models.faces), models.faces


def ours_fit_br(frame: TestFrame, models: Models):
    fit, refined = _fit_refined(frame, models)
    v, f = _reconstruct(models, models.implicit, refined.vertices,
                        View(fit.camera, refined.cloth_front, refined.cloth_back))
    return _icp(frame, frame.camera.from_ndc(fit.camera.to_ndc(v)), f), f


def global_encoder(frame: TestFrame, models: Models):
    return _surface(reconstruct_global(models.global_model, frame.rgb, frame.mask,
                                       frame.camera, resolution=models.settings.resolution))


@dataclasses.dataclass(frozen=True)
class RowSpec:
    key: str
    label: str
    how: str
    produce: Callable
    alignment: str = "camera"
    prepare: Callable | None = None  # (frames of one split, models), called once first


ROWS: tuple[RowSpec, ...] = (
    RowSpec("body_gt", "Body only (ground truth)",
            "the ground-truth naked body mesh itself as the answer", body_gt),
    RowSpec("body_perturbed", "Body only (perturbed)",
            "the ground-truth body with the paper's noise (pose 0.15 mu rad, shape "
            "0.125 mu), as the answer", body_perturbed),
    RowSpec("body_fit", "Body only (our fit)",
            "our HPS fit (MediaPipe landmarks + mask, icon.hps.fit_frames, one frame) of "
            "the render; carried into the ground truth's frame through the two cameras, then "
            "similarity ICP onto the clothed ground truth", body_fit, ALIGN_ICP, fit_split),
    RowSpec("body_gt_icp", "Body only (ground truth), ICP-aligned",
            "the ground-truth body, moved by the same similarity ICP as the fit (what that "
            "alignment alone does to a perfect body)", body_gt_icp, ALIGN_ICP),
    RowSpec("ours_gt_body", "Ours (ground-truth body)",
            "ground-truth body; clothed normals predicted by the packaged G_front/G_back "
            "from the image and that body; packaged implicit function", ours_gt_body),
    RowSpec("ours_no_fnb", "Ours w/o F_n^b",
            "as 'ours (ground-truth body)' with the implicit function trained without the "
            "body-normal feature (icon/implicit/weights/implicit_nobodynormal.pt)",
            ours_no_body_normal),
    RowSpec("ours_7d", "Ours, ICON's 7-d feature alone",
            "as 'ours (ground-truth body)' with the implicit function trained on the paper's "
            "7-d feature without the two silhouette channels (icon/implicit/weights/"
            "implicit_7d.pt)", ours_7d),
    RowSpec("ours_noprior", "Ours, ICON_N-dagger (normal nets w/o body prior)",
            "as 'ours (ground-truth body)' with the normals predicted by the networks "
            "trained without the body normal map as input (packaged 'noprior' variant)",
            ours_noprior_normals),
    RowSpec("ours_perturbed", "Ours, perturbed body, no loop",
            "perturbed body; normals predicted once from it; packaged implicit function",
            ours_perturbed),
    RowSpec("ours_br", "Ours + BR (perturbed body, with the loop)",
            "perturbed body refined by the normal-guided loop (icon.refine."
            "refine_with_networks, default RefineSettings), normals re-predicted from the "
            "refined body, packaged implicit function", ours_br),
    RowSpec("body_fit_br", "Body only (our fit + BR)",
            "our HPS fit refined by the normal-guided loop with the fit's camera (default "
            "RefineSettings); carried into the ground truth's frame through the two cameras, "
            "then similarity ICP onto the clothed ground truth", body_fit_br, ALIGN_ICP,
            fit_split),
    RowSpec("ours_fit_br", "Ours (our fit + BR)",
            "what a user gets: our HPS fit, the loop, normals re-predicted from the refined "
            "body, packaged implicit function, in the fit's camera; carried and ICP-aligned "
            "as the fit's row", ours_fit_br, ALIGN_ICP, fit_split),
    RowSpec("global", "Global encoder (PIFu*-like)",
            "no body: a small U-Net image encoder's pixel-aligned features + the point's "
            "depth, the same MLP (icon/implicit/global_model.py, weights/global.pt), same "
            "extraction and visual hull", global_encoder),
)


def _attempt(spec: RowSpec, missing: dict[str, str], call: Callable, *args):
    """``call(*args)``, or None with ``missing[spec.key]`` set where a model it needs is absent
    (no checkpoint, or one of another version); :class:`Unavailable` passes through."""
    try:
        return call(*args)
    except (FileNotFoundError, ValueError) as exc:
        if isinstance(exc, ValueError) and "checkpoint" not in str(exc):
            raise
        missing[spec.key] = str(exc).split(";")[0]
        log.warning("row %s not produced: %s", spec.key, exc)
        return None


def _save_mesh(folder: str | Path, name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    Path(folder).mkdir(parents=True, exist_ok=True)
    np.savez_compressed(Path(folder) / f"{name}.npz", vertices=np.asarray(vertices, np.float32),
                        faces=np.asarray(faces, np.int32))


def _load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    z = np.load(path)
    return z["vertices"], z["faces"]


def _row_specs(settings: EvalSettings) -> list[RowSpec]:
    return [r for r in ROWS if settings.rows is None or r.key in settings.rows]


def evaluate(settings: EvalSettings | None = None, *, body=None, mesh_dir: str | Path | None = None,
             command: str = COMMAND) -> Table:
    """Make the test frames once, run every row on each, return the :class:`Table`.

    ``mesh_dir``: also write each row's mesh of the first frame of every split there
    (``{split}_{index}_{row}.npz``, vertices and faces) for pictures.
    """
    s = settings or EvalSettings()
    if s.threads:
        torch.set_num_threads(s.threads)
    t0 = time.perf_counter()
    models = Models(s, body)
    specs = _row_specs(s)
    missing: dict[str, str] = {}
    per_frame: dict[str, list[tuple[str, dict[str, float]]]] = {r.key: [] for r in specs}
    skipped: dict[str, list[str]] = {r.key: [] for r in specs}
    seconds: dict[str, float] = {r.key: 0.0 for r in specs}
    try:
        for split in TEST_SPLITS:
            t_split = time.perf_counter()
            frames = [make_test_frame(models.body, split, i, s.seed) for i in range(s.subjects)]
            log.info("%s: %d frames made (%.1f s)", split, len(frames),
                     time.perf_counter() - t_split)
            if mesh_dir is not None and frames:
                _save_mesh(mesh_dir, f"{split}_0_gt", frames[0].gt_vertices, frames[0].gt_faces)
            for spec in specs:
                if spec.prepare is not None and spec.key not in missing:
                    t = time.perf_counter()
                    _attempt(spec, missing, spec.prepare, frames, models)
                    seconds[spec.key] += time.perf_counter() - t
            for frame in frames:
                index, t_frame = frame.index, time.perf_counter()
                for spec in specs:
                    if spec.key in missing:
                        continue
                    t = time.perf_counter()
                    try:
                        got = _attempt(spec, missing, spec.produce, frame, models)
                    except Unavailable as exc:
                        skipped[spec.key].append(f"{split} {index}: {exc}")
                        log.warning("row %s, %s %d: %s", spec.key, split, index, exc)
                        continue
                    if got is None:
                        continue
                    v, f = got
                    gt = (frame.gt_vertices, frame.gt_faces)
                    m = surface_metrics(gt, (v, f), n=s.samples)
                    values = {"chamfer_cm": m.chamfer_cm, "p2s_cm": m.p2s_cm,
                              "normal": normal_error(*gt, v, f, size=s.normal_size)}
                    seconds[spec.key] += time.perf_counter() - t
                    per_frame[spec.key].append((split, values))
                    if mesh_dir is not None and index == 0:
                        _save_mesh(mesh_dir, f"{split}_{index}_{spec.key}", v, f)
                    log.info("%s %d %s: chamfer %.2f p2s %.2f normal %.4f (%.1f s)", split,
                             index, spec.key, values["chamfer_cm"], values["p2s_cm"],
                             values["normal"], time.perf_counter() - t)
                log.info("%s %d done in %.1f s", split, index, time.perf_counter() - t_frame)
    finally:
        models.close()
    rows = []
    for spec in specs:
        row = TableRow(spec.key, spec.label, spec.how, spec.alignment,
                       missing=missing.get(spec.key))
        got = per_frame[spec.key]
        if row.missing is None and not got:
            row.missing = "no frame could be produced: " + "; ".join(skipped[spec.key])
        if row.missing is None:
            for split in SPLITS:
                vals = [v for sp, v in got if split == "all" or sp == split]
                row.frames[split] = len(vals)
                if vals:
                    row.figures[split] = {k: float(np.mean([v[k] for v in vals]))
                                          for k in METRICS}
            if skipped[spec.key]:
                row.how += f"; left out: {'; '.join(skipped[spec.key])}"
        rows.append(row)
    minutes = (time.perf_counter() - t0) / 60
    notes = [f"{s.subjects} subjects per test split, one 512^2 view each; meshes at "
             f"{s.resolution}^3 (coarse-to-fine), {s.samples} surface points per mesh for "
             f"Chamfer / P2S (cm), normal error over 4 views at {s.normal_size}^2 "
             "(icon/metrics/normals.py). Protocol: icon/eval/evaluate.py.",
             "Seconds per frame: " + ", ".join(
                 f"{k} {seconds[k] / max(len(per_frame[k]), 1):.1f}" for k in seconds
                 if per_frame[k])]
    return Table(rows, command=command, notes=notes, minutes=minutes)


def summary(table: Table) -> dict:
    """The table's main figures for ``python -m icon.bench eval``."""
    def get(key: str, split: str, metric: str = "chamfer_cm"):
        try:
            v = table.row(key).value(split, metric)
        except KeyError:
            return None
        return None if v is None else round(v, 3)

    out = {"bench": "eval"}
    names = {"ours": "ours_br", "ours_gtbody": "ours_gt_body", "body_only": "body_gt",
             "body_perturbed": "body_perturbed", "body_fit": "body_fit",
             "ours_nofnb": "ours_no_fnb", "ours_noprior": "ours_noprior",
             "ours_noloop": "ours_perturbed", "global": "global",
             "ours_ourfit": "ours_fit_br", "body_only_ourfit": "body_fit_br"}
    for name, key in names.items():
        for split, tag in (("test-fp", "fp"), ("test-nfp", "nfp")):
            out[f"{name}_chamfer_{tag}"] = get(key, split)
    out["ours_p2s_nfp"] = get("ours_br", "test-nfp", "p2s_cm")
    out["ours_normal_nfp"] = get("ours_br", "test-nfp", "normal")
    out["global_normal_nfp"] = get("global", "test-nfp", "normal")
    out["missing"] = {r.key: r.missing for r in table.rows if not r.produced}
    out["minutes"] = round(table.minutes or 0.0, 2)
    return out


#: the rows of the comparison picture, after the ground truth
PICTURE_ROWS = ("ours_gt_body", "ours_br", "global")


def comparison_png(frame_meshes: dict[str, tuple[np.ndarray, np.ndarray]], path: str | Path,
                   rows: tuple[str, ...] = PICTURE_ROWS, size: int = 256) -> Path:
    """Turntables (4 views) of the ground truth and ``rows`` of one frame, stacked and
    labelled (:func:`icon.tiles.tile_grid`); ``frame_meshes`` maps row keys (and "gt") to
    (vertices, faces)."""
    keys = [key for key in ("gt", *rows) if key in frame_meshes]
    tiles = [turntable_image(*frame_meshes[key], size=size) for key in keys]
    write_image(path, tile_grid(tiles, columns=1, labels=keys))
    return Path(path)


def run_evaluation(md_path: str | Path, csv_path: str | Path, picture_path: str | Path,
                   settings: dict | None = None, threads: int | None = None) -> Table:
    """The workflow's ``evaluate``: :func:`evaluate`, then ``benchmark.md`` / ``.csv`` and
    ``picture_path``: the first test-nfp frame's turntables (:func:`comparison_png`)."""
    s = EvalSettings(**(settings or {}))
    if threads:
        s.threads = threads
    with tempfile.TemporaryDirectory() as tmp:
        table = evaluate(s, mesh_dir=tmp)
        write_table(table, md_path, csv_path)
        meshes = {key: _load_mesh(f) for key in ("gt", *PICTURE_ROWS)
                  if (f := Path(tmp) / f"test-nfp_0_{key}.npz").is_file()}
        comparison_png(meshes, picture_path)
    return table
