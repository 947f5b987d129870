"""Stage ``refine``: the fitted body of one frame moved towards the clothed normals the
normal networks predict, and the final clothed normal maps of the refined body.

:func:`refine_frame` (:mod:`icon.refine.loop`, :mod:`icon.normals`): the fitted body is
moved towards the clothed normals the normal networks predict from the crop and the
body's own normal maps (the paper's Sec. 3.1); then the refined body's normal maps are
ray-cast at the crop's resolution and the networks predict the FINAL clothed normals
there, which the implicit reconstruction (:mod:`icon.stages.reconstruct`) reads. The
folder it writes, and the frames and units, are those of :mod:`icon.stages.per_frame`.

Heavy imports (torch, the body model, the networks) happen inside the functions, so that
the workflow can import this module (for the checkpoint paths) at no cost.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from icon import weights
from icon.io import atomic_directory, write_image, write_json
from icon.stages.per_frame import (
    BODY_MESH,
    LOOP_GIF,
    LOSS_PNG,
    NORMAL_BACK,
    NORMAL_FRONT,
    REFINE_OVERLAY,
    REFINE_RECORD,
    REFINED_BODY,
    body_vertices,
    read_crop,
    settings_from,
)

if TYPE_CHECKING:
    from icon.body.model import BodyModel
    from icon.refine.loop import RefineSettings

log = logging.getLogger(__name__)

#: the packaged normal networks (icon.weights): with the body's normals, and image-only
PACKAGED_NORMALS, PACKAGED_NORMALS_NOPRIOR = weights.NORMALS, weights.NORMALS_NOPRIOR
#: frames per second of loop.gif
GIF_FPS = 6.0


def refine_settings(settings: Mapping[str, Any] | None) -> tuple[RefineSettings, bool]:
    """(:class:`~icon.refine.loop.RefineSettings`, loop) from the ``refine`` section.

    ``iterations: 0`` is the variant without the loop: the body stays as fitted (the loss
    is evaluated once, nothing moves) and the normals are predicted once; ``loop`` is then
    False.
    """
    # lazy: workflow/rules/common.smk imports this module when the Snakefile is parsed
    from icon.refine.loop import RefineSettings

    s = dict(settings or {})
    if "optimize" in s:
        s["optimize"] = tuple(s["optimize"])
    loop = int(s.get("iterations", RefineSettings.iterations)) > 0
    if not loop:  # one loss evaluation, nothing moves; loop.gif shows the fitted body
        s.update(iterations=1, optimize=(), patience=None, snapshot_every=0)
    return settings_from(RefineSettings, s, "refine"), loop


def _check_size(size: int, multiple: int, what: str) -> None:
    if size % multiple:
        raise ValueError(f"{what} is {size} px; the normal networks need a multiple of "
                         f"{multiple}")


def refine_frame(crop_path: str | os.PathLike, fit_params_path: str | os.PathLike,
                 out_dir: str | os.PathLike,
                 settings: Mapping[str, Any] | None = None,
                 normals_checkpoint: str | os.PathLike | None = None, *,
                 loop_normals_checkpoint: str | os.PathLike | None = None,
                 body: BodyModel | None = None, net: Any = None,
                 loop_net: Any = None) -> dict[str, Any]:
    """Refine one frame's fitted body against predicted clothed normals; predict the final
    clothed normal maps of the refined body.

    The loop (:func:`icon.refine.loop.refine_body`) runs at ``settings["size"]`` pixels:
    the crop's RGB (area) and mask (area, then >= :data:`icon.refine.infer.MASK_CUT`) are
    resized to it and
    bound into the predictor, which feeds the normal networks the current body's
    differentiable normal maps. After the loop the refined body's normal maps are
    ray-cast at the crop's own resolution and the networks predict the final front and
    back clothed normals there (zeros off the person mask).

    Args:
        crop_path: RGBA crop of the segment stage (square, side a multiple of 32;
            alpha = person mask).
        fit_params_path: the frame's fit output (``.npz`` or ``.json`` with the keys of
            :data:`icon.stages.hps.PARAM_SHAPES`: body parameters and camera).
        out_dir: the folder to write (replaced; atomically). See the module docstring.
        settings: fields of :class:`~icon.refine.loop.RefineSettings` (the workflow's
            ``refine`` section); ``iterations: 0`` keeps the body as fitted.
        normals_checkpoint: the normal networks (None: the packaged ones).
        loop_normals_checkpoint: the image-only pair that gives the loop its targets when
            ``settings["loop_normals"]`` is "noprior" (None: the packaged one); unused with
            "prior".
        body: the body model (default: anny).
        net, loop_net: the networks of ``normals_checkpoint`` / ``loop_normals_checkpoint``
            already loaded (:func:`icon.normals.predict.load_normals`), so that a job
            refining many frames loads them once (None: loaded here).

    Returns:
        What was written to ``refine.json``.
    """
    # lazy: workflow/rules/common.smk imports this module when the Snakefile is parsed
    from icon.normals.predict import load_normals
    from icon.post.export import write_ply
    from icon.refine.infer import refine_with_networks
    from icon.refine.loop import loop_gif, loss_curve_png, overlay_png, render_snapshots
    from icon.render.camera import encode_normals
    from icon.stages.hps import read_fit_params

    t_start = time.perf_counter()
    s, loop = refine_settings(settings)
    rgb, mask = read_crop(crop_path)
    size = rgb.shape[0]
    if body is None:
        # lazy: workflow/rules/common.smk imports this module when the Snakefile is parsed
        from icon.body import load_body_model

        body = load_body_model("anny")
    params, camera = read_fit_params(fit_params_path, body, image_size=size)
    if net is None:
        net = load_normals(normals_checkpoint)
    if s.loop_normals != "noprior":
        loop_net = None
    else:
        if loop_net is None:
            loop_net = load_normals(loop_normals_checkpoint, variant="noprior")
        if loop_net.use_body:
            raise ValueError(f"{loop_normals_checkpoint}: refine.loop_normals is noprior, but "
                             "these networks take the body's normals; give the image-only "
                             "pair (normals_noprior.pt) as normals.noprior_checkpoint")
    multiple = net.front.multiple
    _check_size(size, multiple, f"the crop {crop_path}")
    _check_size(int(s.size), multiple, "refine.size")
    faces = body.faces.cpu().numpy()
    t_loaded = time.perf_counter()

    refined = refine_with_networks(body, params, camera, rgb, mask, net, s, loop_net=loop_net)
    result, vertices = refined.result, refined.vertices
    cloth_front, cloth_back = refined.cloth_front, refined.cloth_back
    t_loop = t_loaded + refined.seconds["loop"]
    t_final = time.perf_counter()

    initial_vertices = body_vertices(body, params)
    if result.snapshots:
        snapshots = result.snapshots
        labels = [f"it {i}" for i in result.snapshot_iterations]
    elif loop:
        snapshots, labels = [initial_vertices, vertices], ["fitted", "refined"]
    else:
        snapshots, labels = [initial_vertices], ["fitted (no refinement)"]
    frames = render_snapshots(snapshots, faces, camera, size=int(s.size), image_rgb=rgb,
                              labels=labels)

    arrays = {k: v[0] for k, v in result.params.as_numpy().items()}
    arrays.update(camera_rotation=np.asarray(camera.rotation, dtype=np.float64),
                  camera_scale=float(camera.scale),
                  camera_translation=np.asarray(camera.translation, dtype=np.float64),
                  image_size=int(size))
    history = result.history.as_dict()
    record = {
        "crop": str(crop_path),
        "fit": str(fit_params_path),
        "normals_checkpoint": str(normals_checkpoint) if normals_checkpoint else "packaged",
        "loop_normals_checkpoint": (None if loop_net is None
                                    else str(loop_normals_checkpoint or "packaged")),
        "refined": loop,
        "settings": {**dataclasses.asdict(s), "iterations": s.iterations if loop else 0},
        "size": size,
        "loop_size": int(s.size),
        "iterations": result.iterations if loop else 0,
        "stopped_early": result.stopped_early,
        "predictor_calls": result.predictor_calls,
        "loss_initial": history["total"][0],
        "loss_final": history["total"][-1],
        "history": history,
        "seconds": {"load": round(t_loaded - t_start, 3),
                    "loop": round(t_loop - t_loaded, 3),
                    "final_normals": round(t_final - t_loop, 3),
                    "total": round(time.perf_counter() - t_start, 3)},
    }
    with atomic_directory(out_dir) as tmp:
        write_json(tmp / REFINED_BODY, {"source": "refine", "refined": loop,
                                        **{k: np.asarray(v).tolist() for k, v in arrays.items()}})
        write_ply(tmp / BODY_MESH, vertices, faces)
        write_image(tmp / NORMAL_FRONT, encode_normals(cloth_front, mask))
        write_image(tmp / NORMAL_BACK, encode_normals(cloth_back, mask))
        loss_curve_png(result.history, tmp / LOSS_PNG)
        overlay_png(rgb, mask, result.normal_before, result.normal_after, tmp / REFINE_OVERLAY)
        loop_gif(frames, tmp / LOOP_GIF, fps=GIF_FPS)
        record["seconds"]["total"] = round(time.perf_counter() - t_start, 3)
        write_json(tmp / REFINE_RECORD, record)
    log.info("%s: %s in %.1f s (%d iterations, loss %.4f -> %.4f)", crop_path,
             "refined" if loop else "not refined (iterations 0)", record["seconds"]["total"],
             record["iterations"], record["loss_initial"], record["loss_final"])
    return record
