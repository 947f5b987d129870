"""``python -m icon.bench avatar``: an animatable avatar of one synthetic subject, on unseen poses,
trained on ground-truth meshes and on the per-frame pipeline's reconstructions.

The subject of :class:`~icon.bench.avatar_data.AvatarDataSettings` (default: 24 training poses,
8 held-out poses, 4 from test-fp and 4 from test-nfp, meshed at 160, one frame camera per
pose at a random yaw, 512^2) is turned into an avatar by
:func:`~icon.avatar.train.train_avatar` at default :class:`AvatarSettings`, then posed in
each held-out pose (:func:`~icon.avatar.animate.pose_avatar`, meshed at 160) and compared
with that pose's ground-truth mesh (Chamfer, cm, :mod:`icon.metrics.surface`). Three
avatars are trained, each in its own folder (``train``, ``recon_vis``, ``recon_novis``):

- gt: on the 24 ground-truth meshes, with their frame cameras' visibility;
- recon_vis: on the pipeline's reconstructions of the same 24 frames
  (:func:`~icon.bench.avatar_data.reconstructed_frames`: each frame rendered from its camera at
  512^2 by the synthetic dataset's renderer, clothed normals predicted by the packaged
  normal networks from the image and the frame's ground-truth body, surface by the
  packaged implicit function at the pipeline's 256 grid, cleaned with default
  :class:`~icon.post.clean.CleanSettings`), each vertex weighted by whether the frame's
  camera saw it (weight 1 if seen, ``UNSEEN_WEIGHT`` = 0.1 if not, :mod:`icon.avatar.shape`);
- recon_novis: on the same reconstructions with every vertex counted as seen (weight 1).

Every avatar also gets its frames' person masks, as the ``avatar`` stage does
(:func:`~icon.avatar.train.silhouettes_from_masks`): the gt meshes' silhouettes from their
frame cameras for gt, the rendered images' masks for the recon avatars.

The body the reconstructions start from is the ground-truth one, not a fit: the recon
figures isolate what reconstruction and visibility weighting do, not body-fit error. The
held-out evaluation is the same for all three (ground-truth held-out meshes).

- ``chamfer_cm_heldout_gt`` / ``_recon_vis`` / ``_recon_novis``: the mean over the
  held-out poses (``..._fp`` / ``..._nfp``: per split); ``p2s_cm_heldout_*`` likewise.
- ``chamfer_cm_recon_frames``: the reconstructions' mean Chamfer against their own frames'
  ground-truth meshes (how good the training input was); ``recon_visible_fraction`` /
  ``gt_visible_fraction``: mean fraction of vertices seen by the frame camera.
- ``chamfer_cm_heldout_body_lbs``: reference without any learned shape: the ground-truth
  mesh of the first training pose, unskinned to canonical space with the body's weights
  at the closest posed-body point and skinned to each held-out pose with the same weights.
- ``chamfer_cm_heldout_body_only``: the naked posed body as the answer.
- ``chamfer_cm_train_gt``: the gt avatar in two of its training poses (fit, not
  generalisation).
- ``train_minutes`` (gt), ``train_minutes_recon_vis``, ``train_minutes_recon_novis``:
  wall-clock of each ``train_avatar`` (sample preparation included); ``train_cpu_minutes``
  the CPU time of the process during the gt training (on a busy machine, what the
  wall-clock would be on a free one, times the threads used); ``recon_minutes`` the
  24 reconstructions; ``data_minutes`` the dataset's meshing; ``eval_minutes`` the rest.

``recon=False`` runs the gt avatar only (the recon figures are null).
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from icon.avatar.animate import pose_avatar, render_sequence, turntable_png
from icon.avatar.canonical import repose_with_body_weights
from icon.avatar.train import AvatarSettings, silhouettes_from_masks, train_avatar
from icon.bench.avatar_data import (
    RECON_RESOLUTION,
    AvatarDataSettings,
    make_avatar_dataset,
    reconstructed_frames,
)
from icon.body import load_body_model
from icon.body.model import BodyParams
from icon.io import write_image
from icon.metrics.surface import surface_metrics
from icon.post.export import write_ply
from icon.render.raycast import RayCaster


def body_lbs_reference(body, source, targets) -> list[float]:
    """Chamfer (cm) of the body-weights-only avatar: ``source``'s mesh re-posed to each of
    ``targets`` (AvatarFrames) by the body's skinning
    (:func:`~icon.avatar.canonical.repose_with_body_weights`)."""
    params = BodyParams(*(torch.cat([getattr(f.params, fld.name) for f in targets])
                          for fld in dataclasses.fields(BodyParams)))
    posed = repose_with_body_weights(body, source.vertices, source.params, params)
    return [surface_metrics((frame.vertices, frame.faces), (x_p, source.faces)).chamfer_cm
            for x_p, frame in zip(posed, targets, strict=True)]


def evaluate(avatar, body, frames, resolution: int) -> tuple[list, list]:
    """The avatar in each of ``frames``' poses against their meshes: ``[(split, chamfer_cm,
    p2s_cm)]`` and the posed ``(vertices, faces)``."""
    rows, posed = [], []
    for frame in frames:
        mesh = pose_avatar(avatar, body, frame.params, resolution)
        posed.append((mesh.vertices, mesh.faces))
        m = surface_metrics((frame.vertices, frame.faces), (mesh.vertices, mesh.faces))
        rows.append((frame.name.split("/")[0], m.chamfer_cm, m.p2s_cm))
    return rows, posed


def _mean(values) -> float | None:
    return round(float(np.mean(values)), 3) if len(values) else None


def _figures(tag: str, rows, heldout) -> dict:
    """``chamfer_cm_heldout_<tag>`` (+ per split) and ``p2s_cm_heldout_<tag>``; null
    without rows."""
    out = {f"chamfer_cm_heldout_{tag}": _mean([c for _, c, _ in rows]),
           f"p2s_cm_heldout_{tag}": _mean([p for _, _, p in rows])}
    for split, _ in heldout:
        out[f"chamfer_cm_heldout_{tag}_{split.replace('test-', '')}"] = _mean(
            [c for s, c, _ in rows if s == split])
    return out


def run(train_poses: int = 24, heldout: tuple[tuple[str, int], ...] = (("test-fp", 4),
                                                                         ("test-nfp", 4)),
        resolution: int = 160, settings=None, out_dir: str | Path | None = None,
        train_fit_poses: int = 2, recon: bool = True, recon_resolution: int | None = None
        ) -> dict:
    """Build the dataset, train, evaluate (see the module docstring). ``out_dir`` keeps the
    training folders, the reconstructions (``recon_frames/``) and pictures (default: a
    temporary folder); ``recon=False`` skips the reconstruction-trained avatars;
    ``recon_resolution``: their grid (default: the pipeline's,
    :data:`~icon.bench.avatar_data.RECON_RESOLUTION`)."""
    settings = settings or AvatarSettings()
    body = load_body_model("anny")
    t0 = time.perf_counter()
    data = make_avatar_dataset(body, AvatarDataSettings(train_poses=train_poses,
                                                        heldout=tuple(heldout),
                                                        resolution=resolution))
    t1 = time.perf_counter()
    cpu1 = time.process_time()
    minutes: dict[str, float] = {}
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="avatar-bench-") as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        # the frames' person masks, as the avatar stage gives them: the gt meshes' own
        # silhouettes from the frame cameras
        gt_masks = [RayCaster(f.vertices, f.faces, size=f.camera.image_size)
                    .render("front", f.camera).mask for f in data.train]
        avatar = train_avatar([(f.vertices, f.faces) for f in data.train],
                              [f.params for f in data.train], [f.visibility for f in data.train],
                              folder / "train", settings, body=body,
                              silhouettes=silhouettes_from_masks(
                                  [f.camera for f in data.train], gt_masks))
        t2 = time.perf_counter()
        cpu2 = time.process_time()
        rows, posed = evaluate(avatar, body, data.heldout, resolution)
        fit = []
        for frame in data.train[:train_fit_poses]:
            mesh = pose_avatar(avatar, body, frame.params, resolution)
            fit.append(surface_metrics((frame.vertices, frame.faces),
                                       (mesh.vertices, mesh.faces)).chamfer_cm)
        reference = body_lbs_reference(body, data.train[0], data.heldout)
        naked = []
        for frame in data.heldout:
            with torch.no_grad():
                verts = body(frame.params).vertices[0].numpy()
            naked.append(surface_metrics((frame.vertices, frame.faces),
                                         (verts, body.faces.numpy())).chamfer_cm)
        if out_dir is not None:
            render_sequence(posed, folder / "heldout.gif", fps=2.0)
            turntable_png(*posed[0], folder / "turntable.png")
        t_eval = time.perf_counter() - t2

        recs = []
        if recon:
            t3 = time.perf_counter()
            recs = reconstructed_frames(body, data, resolution=recon_resolution or RECON_RESOLUTION)
            minutes["recon"] = (time.perf_counter() - t3) / 60.0
            if out_dir is not None:
                for r in recs:
                    stem = folder / "recon_frames" / r.name.replace("/", "_")
                    stem.parent.mkdir(parents=True, exist_ok=True)
                    write_ply(stem.with_suffix(".ply"), r.vertices, r.faces)
                    write_image(stem.with_suffix(".png"), r.rgb)
            for tag, visibility in (("recon_vis", [r.visibility for r in recs]),
                                    ("recon_novis", [np.ones(len(r.vertices), dtype=bool)
                                                     for r in recs])):
                t4 = time.perf_counter()
                trained = train_avatar([(r.vertices, r.faces) for r in recs],
                                       [f.params for f in data.train], visibility,
                                       folder / tag, settings, body=body,
                                       silhouettes=silhouettes_from_masks(
                                           [f.camera for f in data.train],
                                           [r.mask for r in recs]))
                t5 = time.perf_counter()
                minutes[tag] = (t5 - t4) / 60.0
                rows_t, posed_t = evaluate(trained, body, data.heldout, resolution)
                results[tag] = {"rows": rows_t, "kept": trained.meta.get("kept", [])}
                if out_dir is not None:
                    render_sequence(posed_t, folder / tag / "heldout.gif", fps=2.0)
                    turntable_png(*posed_t[0], folder / tag / "turntable.png")
                t_eval += time.perf_counter() - t5
        recon_frames = [surface_metrics((f.vertices, f.faces), (r.vertices, r.faces)).chamfer_cm
                        for f, r in zip(data.train, recs, strict=False)]

    def rounded(key: str) -> float | None:
        return round(minutes[key], 2) if key in minutes else None

    return {
        "bench": "avatar", "train_poses": train_poses,
        "heldout_poses": [f.name for f in data.heldout],
        **_figures("gt", rows, heldout),
        **_figures("recon_vis", results.get("recon_vis", {}).get("rows", []), heldout),
        **_figures("recon_novis", results.get("recon_novis", {}).get("rows", []), heldout),
        "chamfer_cm_recon_frames": _mean(recon_frames),
        "recon_visible_fraction": _mean([r.visibility.mean() for r in recs]),
        "gt_visible_fraction": _mean([f.visibility.mean() for f in data.train]),
        "chamfer_cm_heldout_body_lbs": _mean(reference),
        "chamfer_cm_heldout_body_only": _mean(naked),
        "chamfer_cm_train_gt": _mean(fit),
        "canonical_kept": _mean(avatar.meta.get("kept", [])),
        **{f"canonical_kept_{tag}": _mean(r["kept"]) for tag, r in results.items()},
        "train_minutes": round((t2 - t1) / 60.0, 2),
        "train_cpu_minutes": round((cpu2 - cpu1) / 60.0, 2),
        "train_minutes_recon_vis": rounded("recon_vis"),
        "train_minutes_recon_novis": rounded("recon_novis"),
        "recon_minutes": rounded("recon"),
        "data_minutes": round((t1 - t0) / 60.0, 2),
        "eval_minutes": round(t_eval / 60.0, 2),
        "threads": torch.get_num_threads(),
        "targets": {"chamfer_cm_heldout_gt": 1.0, "train_minutes": 15,
                    "chamfer_cm_heldout_recon_vis": "< chamfer_cm_heldout_recon_novis"},
    }
