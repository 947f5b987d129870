"""Fitted bodies as training inputs: each synthetic sample's body as the pipeline fits it.

At inference G_front / G_back get the body the pipeline fitted to the photo, not the body
under the clothes. That body errs in ways random noise on the true parameters does not
imitate: it matches the *clothed* silhouette (so it is fatter wherever clothes stand off the
body, with a heavy body's anatomy: chest, belly), it guesses depth from one view (lean,
limbs in front of the torso), and its errors are correlated over the whole body. Trained
only on the true body plus noise, the networks learn "the cloth is the body plus a thin
layer" and, on a real photo, paint the fitted body's anatomy inside the clothes.

:func:`fitted_maps` puts every sample of a shard through the pipeline's own segment and
landmarks stages (:func:`icon.stages.hps.observe_frame`: MediaPipe's mask and crop) and the
body fit (:func:`icon.hps.fit.fit_frames`, frames fitted independently, the workflow's
``hps`` settings), then ray-casts the fitted body with the fit's camera carried back from
the crop to the sample's own frame (:func:`icon.stages.segment.uncrop_camera`). The maps are
pixel-aligned with the sample's image and targets, like the perturbed body's maps of
:func:`icon.normals.data.load_samples`, which uses them in their place (``fitted_prob``).

File (``results/synth/{split}/fitted_{shard}.npz``, :func:`write_fitted`): ``normal_front``,
``normal_back`` (N, H, W, 3) uint8 encoded as :func:`icon.render.camera.encode_normals`
(zeros where a frame could not be fitted), ``ok`` (N,) bool, ``reason`` (N,) str (empty when
ok), ``version`` (:data:`FORMAT`).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

FORMAT = 1
#: the keys of a fitted-maps file
KEYS = ("normal_front", "normal_back", "ok", "reason")


def fitted_maps(shard_path: str | os.PathLike, *, hps: Mapping[str, Any] | None = None,
                segment: Mapping[str, Any] | None = None, body=None) -> dict[str, np.ndarray]:
    """The fitted body's front and back normal maps for every sample of one shard.

    Args:
        shard_path: a synthetic-data shard (:mod:`icon.synth.shards`).
        hps: the configuration's ``hps`` section (fit settings); None: the defaults.
        segment: the ``segment`` section (crop size, margin, threshold); None: defaults.
        body: the body model (default: anny).

    Returns:
        ``{"normal_front", "normal_back": (N, H, W, 3) uint8, "ok": (N,) bool,
        "reason": (N,) str}`` in sample order (see the module docstring).
    """
    import torch

    from icon.body import load_body_model
    from icon.config import validate_config
    from icon.hps.fit import fit_frames
    from icon.hps.landmarks import create_pose, observation_from
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster
    from icon.stages.hps import fit_settings, observe_frame
    from icon.stages.segment import create_segmenter, uncrop_camera
    from icon.synth.shards import Shard

    cfg = validate_config({k: dict(v) for k, v in (("hps", hps), ("segment", segment))
                           if v is not None})
    seg, settings = dict(cfg["segment"]), fit_settings(cfg["hps"])
    body = body if body is not None else load_body_model("anny")
    faces = body.faces.numpy()
    t0 = time.perf_counter()
    shard = Shard(shard_path)
    try:
        n = len(shard)
        size = int(shard.sample(0)["rgb"].shape[0]) if n else 0
        front = np.zeros((n, size, size, 3), np.uint8)
        back = np.zeros_like(front)
        ok = np.zeros(n, bool)
        reason = np.full(n, "", dtype=object)
        obs, where = [], []
        with create_segmenter() as seg_pose, create_pose() as lm_pose:
            for i in range(n):
                sample = shard.sample(i)
                seen = observe_frame(seg_pose, lm_pose, sample["rgb"], seg)
                if not seen.ok:
                    reason[i] = seen.reason
                    continue
                obs.append(observation_from(seen.landmarks, seen.mask))
                where.append((i, seen.record["crop"],
                              OrthoCamera.from_dict(sample["meta"]["camera"]).image_size))
        results = fit_frames(body, obs, video=False, settings=settings) if obs else []
        for res, (i, crop, frame_size) in zip(results, where, strict=True):
            if not res.ok:
                reason[i] = f"fit: {res.reason}"
                continue
            camera = uncrop_camera(res.camera, crop, frame_size)
            with torch.no_grad():
                verts = body(res.params).vertices[0].numpy()
            f, b = RayCaster(verts, faces, size=frame_size).render_pair(camera)
            front[i], back[i], ok[i] = f.normal_rgb(), b.normal_rgb(), True
    finally:
        shard.close()
    log.info("%s: %d of %d samples fitted in %.0f s", shard_path, int(ok.sum()), n,
             time.perf_counter() - t0)
    return {"normal_front": front, "normal_back": back, "ok": ok, "reason": reason.astype(str)}


def write_fitted(maps: Mapping[str, np.ndarray], path: str | os.PathLike) -> Path:
    """Write :func:`fitted_maps`' answer atomically (compressed ``.npz``)."""
    from icon.io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, version=np.int64(FORMAT), **{k: maps[k] for k in KEYS})
    return path


def read_fitted(path: str | os.PathLike, samples: int | None = None) -> dict[str, np.ndarray]:
    """Read a fitted-maps file; ``samples``: the shard's sample count, checked."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no fitted bodies; build them with "
                                "`snakemake train_normals` (rule fitted_bodies)")
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in (*KEYS, "version") if k not in z.files]
        if missing or int(z["version"]) != FORMAT:
            raise ValueError(f"{path}: not a fitted-bodies file of format {FORMAT} (missing "
                             f"{missing or 'nothing'}); delete it and rerun the workflow")
        out = {k: z[k] for k in KEYS}
    if samples is not None and len(out["ok"]) != samples:
        raise ValueError(f"{path}: {len(out['ok'])} samples, its shard has {samples}; "
                         "delete it and rerun the workflow")
    return out
