"""Fitted bodies as training inputs: each synthetic sample's body as the pipeline fits it.

At inference G_front / G_back get the body the pipeline fitted to the photo, not the body
under the clothes. That body errs in ways random noise on the true parameters does not
imitate: it matches the *clothed* silhouette (so it is fatter wherever clothes stand off the
body, with a heavy body's anatomy: chest, belly), it guesses depth from one view (lean,
limbs in front of the torso), and its errors are correlated over the whole body. Trained
only on the true body plus noise, the networks learn "the cloth is the body plus a thin
layer" and, on a real photo, paint the fitted body's anatomy inside the clothes.

:func:`fitted_maps` puts every sample of a shard through the pipeline's own segment and
landmarks stages (:func:`icon.hps.observe.observe_frame`: MediaPipe's mask and crop) and the
body fit (:func:`icon.hps.fit.fit_frames`, frames fitted independently, the workflow's
``hps`` settings), then ray-casts the fitted body with the fit's camera carried back from
the crop to the sample's own frame (:func:`icon.segment.uncrop_camera`). The maps are
pixel-aligned with the sample's image and targets, like the perturbed body's maps of
:func:`icon.normals.data.load_samples`, which uses them in their place (``fitted_prob``).

The fitted body itself is kept too, carried into the sample's ground-truth frame
(:func:`into_sample_frame`): the similarity that makes the sample's own camera see it where
the fit's camera saw it (:func:`icon.metrics.align.through_image`), with the depth offset
that an orthographic image cannot see set so that its vertex centroid and the true body's
agree along the viewing axis. There it sits beside the ground-truth clothed mesh as the
pipeline's fit sits beside the person, so the implicit function can be trained on it
(:func:`icon.implicit.train.shard_features`, ``fitted_fraction``) with the true labels.

File (``results/synth/{split}/fitted_{shard}.npz``, :func:`write_fitted`): ``normal_front``,
``normal_back`` (N, H, W, 3) uint8 encoded as :func:`icon.render.camera.encode_normals`
(zeros where a frame could not be fitted), ``vertices`` (N, V, 3) float32 the fitted body
in the sample's frame (metres; zeros where not fitted), ``ok`` (N,) bool, ``reason`` (N,)
str (empty when ok), ``version`` (:data:`FORMAT`).

Making the files needs torch, the body fit and the renderer, imported inside the functions
that make them: the files' reader (:func:`read_fitted`) comes with every import of the
networks (through :mod:`icon.normals.data`) and needs none of them.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from icon.config import validate_config
from icon.hps.observe import fit_settings, observe_frame
from icon.io import atomic_path
from icon.segment import create_segmenter, uncrop_camera
from icon.synth.shards import Shard

log = logging.getLogger(__name__)

FORMAT = 2
#: the keys of a fitted-bodies file
KEYS = ("normal_front", "normal_back", "vertices", "ok", "reason")


def into_sample_frame(vertices: np.ndarray, fit_camera, sample_camera,
                      true_vertices: np.ndarray) -> np.ndarray:
    """A fitted body carried into a sample's ground-truth frame.

    Args:
        vertices: (V, 3) the fitted body in the fit's own frame (metres).
        fit_camera: the fit's :class:`~icon.render.camera.OrthoCamera`, mapping into the
            NDC of the sample's image (:func:`icon.segment.uncrop_camera` of the
            crop's camera).
        sample_camera: the sample's own camera (same image).
        true_vertices: (W, 3) the true body in the sample's frame: only its centroid's
            depth is used.

    Returns:
        (V, 3) float64: ``sample_camera`` projects them where ``fit_camera`` projected
        ``vertices`` (same pixels, same image-space normals); along the viewing axis,
        their centroid is the true body's.
    """
    from icon.metrics.align import through_image  # lazy: open3d (see the module docstring)

    moved = through_image(fit_camera, sample_camera).apply(np.asarray(vertices, np.float64))
    axis = np.asarray(sample_camera.rotation, np.float64)[2]  # viewing axis, body frame
    shift = float(axis @ (np.asarray(true_vertices, np.float64).mean(0) - moved.mean(0)))
    return moved + shift * axis


def fit_views(images, cameras, true_vertices, *, body, hps: Mapping[str, Any] | None = None,
              segment: Mapping[str, Any] | None = None) -> list[tuple[np.ndarray | None, str]]:
    """The pipeline's body fit of each image, carried into that image's ground-truth frame.

    Each image goes through the segment and landmarks stages
    (:func:`icon.hps.observe.observe_frame`) and the fit (:func:`icon.hps.fit.fit_frames`,
    frames independent); the fit's camera is carried back from the crop to the image
    (:func:`icon.segment.uncrop_camera`) and the body into the image's frame
    (:func:`into_sample_frame`).

    Args:
        images: N (H, W, 3) uint8 RGB images.
        cameras: N :class:`~icon.render.camera.OrthoCamera`, each image's own camera.
        true_vertices: N (W, 3) true bodies in those frames (their centroids' depth).
        body: the body model.
        hps: the configuration's ``hps`` section (fit settings); None: the defaults.
        segment: the ``segment`` section (crop size, margin, threshold); None: defaults.

    Returns:
        per image, ``(vertices, "")`` with (V, 3) float64 the fitted body in the image's
        frame (metres), or ``(None, reason)`` where no person, no landmarks or no fit.
    """
    # lazy: torch and the body fit (see the module docstring)
    import torch

    from icon.hps.fit import fit_frames
    from icon.hps.landmarks import create_pose, observation_from

    cfg = validate_config({k: dict(v) for k, v in (("hps", hps), ("segment", segment))
                           if v is not None})
    seg, settings = dict(cfg["segment"]), fit_settings(cfg["hps"])
    out: list[tuple[np.ndarray | None, str]] = [(None, "")] * len(images)
    obs, where = [], []
    with create_segmenter() as seg_pose, create_pose() as lm_pose:
        for i, rgb in enumerate(images):
            seen = observe_frame(seg_pose, lm_pose, rgb, seg)
            if not seen.ok:
                out[i] = (None, seen.reason)
                continue
            obs.append(observation_from(seen.landmarks, seen.mask))
            where.append((i, seen.record["crop"]))
    results = fit_frames(body, obs, video=False, settings=settings) if obs else []
    for res, (i, crop) in zip(results, where, strict=True):
        if not res.ok:
            out[i] = (None, f"fit: {res.reason}")
            continue
        camera = uncrop_camera(res.camera, crop, cameras[i].image_size)
        with torch.no_grad():
            verts = body(res.params).vertices[0].double().numpy()
        out[i] = (into_sample_frame(verts, camera, cameras[i], true_vertices[i]), "")
    return out


def fitted_maps(shard_path: str | os.PathLike, *, hps: Mapping[str, Any] | None = None,
                segment: Mapping[str, Any] | None = None, body=None) -> dict[str, np.ndarray]:
    """The fitted body (:func:`fit_views`) and its front and back normal maps for every
    sample of one shard.

    Args:
        shard_path: a synthetic-data shard (:mod:`icon.synth.shards`).
        hps: the configuration's ``hps`` section (fit settings); None: the defaults.
        segment: the ``segment`` section (crop size, margin, threshold); None: defaults.
        body: the body model (default: anny).

    Returns:
        ``{"normal_front", "normal_back": (N, H, W, 3) uint8, "vertices": (N, V, 3)
        float32, "ok": (N,) bool, "reason": (N,) str}`` in sample order (see the module
        docstring).
    """
    # lazy: torch, the body model and the renderer (see the module docstring)
    import torch

    from icon.body import BodyParams, load_body_model
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster

    body = body if body is not None else load_body_model("anny")
    faces = body.faces.numpy()
    t0 = time.perf_counter()
    shard = Shard(shard_path)
    try:
        n = len(shard)
        samples = [shard.sample(i) for i in range(n)]
        cameras = [OrthoCamera.from_dict(x["meta"]["camera"]) for x in samples]
        true = {}
        for x in samples:
            s = x["meta"]["subject"]
            if s not in true:
                params = BodyParams.from_numpy(shard.manifest["subjects"][s]["body_params"],
                                               dtype=body.dtype)
                with torch.no_grad():
                    true[s] = body(params).vertices[0].numpy()
        fits = fit_views([x["rgb"] for x in samples], cameras,
                         [true[x["meta"]["subject"]] for x in samples], body=body, hps=hps,
                         segment=segment)
    finally:
        shard.close()
    size = int(samples[0]["rgb"].shape[0]) if n else 0
    front = np.zeros((n, size, size, 3), np.uint8)
    back = np.zeros_like(front)
    vertices = np.zeros((n, body.num_vertices, 3), np.float32)
    for i, (verts, _) in enumerate(fits):
        if verts is not None:
            f, b = RayCaster(verts, faces, size=cameras[i].image_size).render_pair(cameras[i])
            front[i], back[i], vertices[i] = f.normal_rgb(), b.normal_rgb(), verts
    ok = np.array([v is not None for v, _ in fits], bool)
    log.info("%s: %d of %d samples fitted in %.0f s", shard_path, int(ok.sum()), n,
             time.perf_counter() - t0)
    return {"normal_front": front, "normal_back": back, "vertices": vertices, "ok": ok,
            "reason": np.array([r for _, r in fits], dtype=str).reshape(n)}


def write_fitted(maps: Mapping[str, np.ndarray], path: str | os.PathLike) -> Path:
    """Write :func:`fitted_maps`' answer atomically (compressed ``.npz``)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, version=np.int64(FORMAT), **{k: maps[k] for k in KEYS})
    return path


def read_fitted(path: str | os.PathLike, samples: int | None = None) -> dict[str, np.ndarray]:
    """Read a fitted-maps file; ``samples``: the shard's sample count, checked."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no fitted bodies; the workflow's rule fitted_bodies "
                                f"builds them (`snakemake {path}`)")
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
