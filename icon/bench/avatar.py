"""``python -m icon.bench avatar``: an animatable avatar of one synthetic subject, on unseen poses.

The subject of :class:`~icon.avatar.data.AvatarDataSettings` (default: 24 training poses,
8 held-out poses, 4 from test-fp and 4 from test-nfp, meshed at 160) is turned into an
avatar by :func:`~icon.avatar.train.train_avatar` at default :class:`AvatarSettings`,
trained on the ground-truth meshes with their frame cameras' visibility, then posed in
each held-out pose (:func:`~icon.avatar.animate.pose_avatar`, meshed at 160) and
compared with that pose's ground-truth mesh (Chamfer, cm, :mod:`icon.metrics.surface`).

- ``chamfer_cm_heldout_gt``: the mean over the held-out poses (``_fp`` / ``_nfp``: per split).
- ``chamfer_cm_heldout_body_lbs``: reference without any learned shape: the ground-truth
  mesh of the first training pose, unskinned to canonical space with the body's weights
  at the closest posed-body point and skinned to each held-out pose with the same weights.
- ``chamfer_cm_heldout_body_only``: the naked posed body as the answer.
- ``chamfer_cm_train_gt``: the avatar in two of its training poses (fit, not generalisation).
- ``chamfer_cm_heldout_recon_vis`` / ``_novis``: the same trained on the pipeline's
  reconstructions with / without visibility weighting: null until those exist.
- ``train_minutes``: wall-clock of ``train_avatar`` (sample preparation included, the
  dataset's meshing not); ``train_cpu_minutes`` the CPU time of the process meanwhile
  (on a busy machine, what the wall-clock would be on a free one, times the threads
  used); ``data_minutes`` and ``eval_minutes`` the rest.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def body_lbs_reference(body, source, targets) -> list[float]:
    """Chamfer (cm) of the body-weights-only avatar: ``source``'s mesh unskinned with the
    body's closest-point weights and reskinned to each of ``targets`` (AvatarFrames)."""
    from icon.avatar.canonical import (
        body_weights_at,
        canonical_body,
        canonical_to_posed,
        forward_lbs,
        inverse_lbs,
    )
    from icon.body.model import BodyParams
    from icon.metrics.surface import surface_metrics

    canon = canonical_body(body, source.params.shape)
    a_src, out_src = canonical_to_posed(body, source.params, canon)
    w = body_weights_at(source.vertices, out_src.vertices[0].numpy(), body.faces.numpy(),
                        body.skinning_weights.numpy())
    w = torch.from_numpy(w)[None]
    x_c = inverse_lbs(torch.from_numpy(source.vertices)[None], w, a_src.float())
    params = BodyParams(*(torch.cat([getattr(f.params, fld.name) for f in targets])
                          for fld in dataclasses.fields(BodyParams)))
    params.shape = source.params.shape.expand(len(targets), -1)
    a_tgt, _ = canonical_to_posed(body, params, canon)
    out = []
    for k, frame in enumerate(targets):
        x_p = forward_lbs(x_c, w, a_tgt[k:k + 1].float())[0].numpy()
        out.append(surface_metrics((frame.vertices, frame.faces), (x_p, source.faces)).chamfer_cm)
    return out


def run(train_poses: int = 24, heldout: tuple[tuple[str, int], ...] = (("test-fp", 4),
                                                                         ("test-nfp", 4)),
        resolution: int = 160, settings=None, out_dir: str | Path | None = None,
        train_fit_poses: int = 2) -> dict:
    """Build the dataset, train, evaluate (see the module docstring). ``out_dir`` keeps the
    training folder and pictures (default: a temporary folder)."""
    from icon.avatar.animate import pose_avatar, render_sequence, turntable_png
    from icon.avatar.data import AvatarDataSettings, make_avatar_dataset
    from icon.avatar.train import AvatarSettings, train_avatar
    from icon.body import load_body_model
    from icon.metrics.surface import surface_metrics

    settings = settings or AvatarSettings()
    body = load_body_model("anny")
    t0 = time.perf_counter()
    data = make_avatar_dataset(body, AvatarDataSettings(train_poses=train_poses,
                                                        heldout=tuple(heldout),
                                                        resolution=resolution))
    t1 = time.perf_counter()
    cpu1 = time.process_time()
    with tempfile.TemporaryDirectory(prefix="avatar-bench-") as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        avatar = train_avatar([(f.vertices, f.faces) for f in data.train],
                              [f.params for f in data.train], [f.visibility for f in data.train],
                              folder / "train", settings, body=body)
        t2 = time.perf_counter()
        cpu2 = time.process_time()
        rows = []
        posed = []
        for frame in data.heldout:
            mesh = pose_avatar(avatar, body, frame.params, resolution)
            posed.append((mesh.vertices, mesh.faces))
            m = surface_metrics((frame.vertices, frame.faces), (mesh.vertices, mesh.faces))
            rows.append((frame.name.split("/")[0], m.chamfer_cm, m.p2s_cm))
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
        t3 = time.perf_counter()

    def mean(values) -> float | None:
        return round(float(np.mean(values)), 3) if len(values) else None

    per_split = {split: mean([c for s, c, _ in rows if s == split]) for split, _ in heldout}
    return {
        "bench": "avatar", "train_poses": train_poses,
        "heldout_poses": [f.name for f in data.heldout],
        "chamfer_cm_heldout_gt": mean([c for _, c, _ in rows]),
        "p2s_cm_heldout_gt": mean([p for _, _, p in rows]),
        **{f"chamfer_cm_heldout_gt_{s.replace('test-', '')}": v for s, v in per_split.items()},
        "chamfer_cm_heldout_recon_vis": None,
        "chamfer_cm_heldout_recon_novis": None,
        "chamfer_cm_heldout_body_lbs": mean(reference),
        "chamfer_cm_heldout_body_only": mean(naked),
        "chamfer_cm_train_gt": mean(fit),
        "canonical_kept": mean(avatar.meta.get("kept", [])),
        "train_minutes": round((t2 - t1) / 60.0, 2),
        "train_cpu_minutes": round((cpu2 - cpu1) / 60.0, 2),
        "data_minutes": round((t1 - t0) / 60.0, 2),
        "eval_minutes": round((t3 - t2) / 60.0, 2),
        "threads": torch.get_num_threads(),
        "targets": {"chamfer_cm_heldout_gt": 1.0, "train_minutes": 15},
    }
