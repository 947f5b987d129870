"""Stages ``refine``, ``reconstruct``, ``clean``, ``colour`` and ``mesh_sheet``: the paper's
per-frame inference, from a segmented frame and its fitted body to a clothed mesh.

One function per stage; each reads plain paths, calls the library that does the work and
writes its outputs atomically (:mod:`icon.io`):

1. :func:`refine_frame` (:mod:`icon.refine.loop`, :mod:`icon.normals`): the fitted body is
   moved towards the clothed normals the normal networks predict from the crop and the
   body's own normal maps (the paper's Sec. 3.1); then the refined body's normal maps are
   ray-cast at the crop's resolution and the networks predict the FINAL clothed normals
   there, which the implicit reconstruction reads.
2. :func:`reconstruct_frame` (:mod:`icon.implicit`): ICON's local features of the refined
   body and the final normal maps -> implicit function -> raw surface.
3. :func:`clean_frame` (:mod:`icon.post.clean`): repair, keep the person, fill holes, ...
4. :func:`colour_frame` (:mod:`icon.post.colour`, :mod:`icon.post.views`): vertex colours
   from the crop; the mesh over the crop and a turntable, to judge it.
5. :func:`mesh_sheet`: one contact sheet of a subject's frames.

Frames and units: meshes and body parameters are in the body frame (metres, Z up, the
body faces -Y, the subject's left is +X); the camera maps it to the crop's NDC frame
(:mod:`icon.render.camera`); normal maps are unit normals in the front camera frame,
stored as :func:`~icon.render.camera.encode_normals` PNGs (the back map pixel-aligned
with the front, zeros off the person).

Outputs::

    refine_dir/                      (refine_frame)
      refined_body.json   the refined body: the keys of a fit output
                          (icon.stages.hps.PARAM_SHAPES: shape, global_orient, body_pose,
                          transl, camera_rotation, camera_scale, camera_translation,
                          image_size), readable with icon.stages.hps.read_fit_params
      body.ply            the refined body mesh, body frame, metres
      normal_front.png    the final clothed normal maps at the crop's resolution
      normal_back.png
      loss.png            the loop's loss per iteration (log scale)
      overlay.png         before | after: the body's normals over the crop, mask outlined
      loop.gif            the body during the loop over the crop
      refine.json         settings, loss history, iterations, seconds
    mesh_raw/{frame}.ply, .json   (reconstruct_frame) the raw surface and its stats
    clean_dir/                    (clean_frame) mesh.obj, mesh.ply, mesh.glb, clean.json
    coloured_dir/                 (colour_frame) mesh.ply, mesh.glb (vertex colours),
                                  overlay.png, turntable.png, colour.json

Heavy imports (torch, the body model, open3d, pymeshlab) happen inside the functions, so
that the workflow can import this module (for the checkpoint paths) at no cost.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from icon import weights
from icon.geometry.topology import mesh_topology
from icon.io import atomic_directory, read_image, read_json, write_image, write_json

if TYPE_CHECKING:
    from icon.body.model import BodyModel
    from icon.refine.loop import RefineSettings
    from icon.render.camera import OrthoCamera

log = logging.getLogger(__name__)

#: the packaged networks (icon.weights)
PACKAGED_NORMALS, PACKAGED_NORMALS_NOPRIOR, PACKAGED_IMPLICIT = (
    weights.NORMALS, weights.NORMALS_NOPRIOR, weights.IMPLICIT)

# file names inside the stage folders
REFINED_BODY = "refined_body.json"
BODY_MESH = "body.ply"
NORMAL_FRONT, NORMAL_BACK = "normal_front.png", "normal_back.png"
LOSS_PNG, REFINE_OVERLAY, LOOP_GIF, REFINE_RECORD = (
    "loss.png", "overlay.png", "loop.gif", "refine.json")
MESH_OBJ, MESH_PLY, MESH_GLB, CLEAN_RECORD = "mesh.obj", "mesh.ply", "mesh.glb", "clean.json"
MESH_OVERLAY, TURNTABLE, COLOUR_RECORD = "overlay.png", "turntable.png", "colour.json"
#: the files each stage writes into its folder (the workflow's rules list the same)
REFINE_FILES = (REFINED_BODY, BODY_MESH, NORMAL_FRONT, NORMAL_BACK, LOSS_PNG,
                REFINE_OVERLAY, LOOP_GIF, REFINE_RECORD)
CLEAN_FILES = (MESH_OBJ, MESH_PLY, MESH_GLB, CLEAN_RECORD)
COLOUR_FILES = (MESH_PLY, MESH_GLB, MESH_OVERLAY, TURNTABLE, COLOUR_RECORD)

#: yaw views of the turntable (0, 90, 180, 270 degrees)
TURNTABLE_VIEWS = 4
#: frames per second of loop.gif
GIF_FPS = 6.0


class ReconstructError(RuntimeError):
    """The implicit function found no surface for a frame."""


@dataclasses.dataclass(frozen=True)
class ReconstructSettings:
    """Settings of :func:`reconstruct_frame` (the workflow's ``reconstruct`` section,
    without ``checkpoint``).

    Attributes:
        resolution: final grid cells per axis of the surface extraction over the cube
            around the body (a multiple of 8; the coarse level is ``resolution // 8``).
        margin_m: how far clothes may reach from the body, metres (the cube's margin).
        use_body_normal: feed the body-normal feature (False: the paper's ablation; it
            must match how the checkpoint was trained).
    """

    resolution: int = 256
    margin_m: float = 0.15
    use_body_normal: bool = True

    def __post_init__(self) -> None:
        if self.resolution < 16 or self.resolution % 8:
            raise ValueError(f"reconstruct resolution must be a multiple of 8 and >= 16, "
                             f"got {self.resolution}")
        if not self.margin_m > 0:
            raise ValueError(f"reconstruct margin_m must be > 0, got {self.margin_m}")


# ---------------------------------------------------------------- helpers


def _settings(cls: type, settings: Mapping[str, Any] | Any | None, what: str) -> Any:
    """A settings dataclass from a mapping (unknown keys are an error naming them)."""
    if settings is None:
        return cls()
    if isinstance(settings, cls):
        return settings
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise ValueError(f"unknown {what} setting(s) {', '.join(unknown)} "
                         f"(known: {', '.join(known)})")
    return cls(**dict(settings))


def refine_settings(settings: Mapping[str, Any] | None) -> tuple[RefineSettings, bool]:
    """(:class:`~icon.refine.loop.RefineSettings`, loop) from the ``refine`` section.

    ``iterations: 0`` is the variant without the loop: the body stays as fitted (the loss
    is evaluated once, nothing moves) and the normals are predicted once; ``loop`` is then
    False.
    """
    from icon.refine.loop import RefineSettings

    s = dict(settings or {})
    if "optimize" in s:
        s["optimize"] = tuple(s["optimize"])
    loop = int(s.get("iterations", RefineSettings.iterations)) > 0
    if not loop:  # one loss evaluation, nothing moves; loop.gif shows the fitted body
        s.update(iterations=1, optimize=(), patience=None, snapshot_every=0)
    return _settings(RefineSettings, s, "refine"), loop


def _read_crop(crop_path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """((S, S, 3) uint8 RGB, (S, S) bool person mask) of a segment-stage crop."""
    from icon.hps.landmarks import mask_from_alpha

    rgba = read_image(crop_path, keep_alpha=True)
    if rgba.shape[0] != rgba.shape[1]:
        raise ValueError(f"{crop_path}: crops are square, got {rgba.shape[:2]}")
    mask = mask_from_alpha(rgba[..., 3])
    if not mask.any():
        raise ValueError(f"{crop_path}: the crop's person mask is empty")
    return np.ascontiguousarray(rgba[..., :3]), mask


def _check_size(size: int, multiple: int, what: str) -> None:
    if size % multiple:
        raise ValueError(f"{what} is {size} px; the normal networks need a multiple of "
                         f"{multiple}")


def _camera_from(record: Mapping[str, Any]) -> OrthoCamera:
    from icon.render.camera import OrthoCamera

    return OrthoCamera(rotation=np.asarray(record["camera_rotation"], dtype=np.float64),
                       scale=float(record["camera_scale"]),
                       translation=np.asarray(record["camera_translation"], dtype=np.float64),
                       image_size=int(record["image_size"]))


def read_refined_camera(refine_dir: str | os.PathLike) -> OrthoCamera:
    """The camera stored in a refine folder's ``refined_body.json`` (no body model needed)."""
    path = Path(refine_dir) / REFINED_BODY
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no refined body; run the refine stage")
    return _camera_from(read_json(path))


def _read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of a PLY/OBJ file."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    mesh = trimesh.load(str(path), process=False, force="mesh")
    return (np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3))


def _body_vertices(body: BodyModel, params) -> np.ndarray:
    import torch

    with torch.no_grad():
        return body(params).vertices[0].cpu().numpy().astype(np.float64)


# ---------------------------------------------------------------- stage refine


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
    from icon.normals.predict import load_normals
    from icon.post.export import write_ply
    from icon.refine.infer import refine_with_networks
    from icon.refine.loop import loop_gif, loss_curve_png, overlay_png, render_snapshots
    from icon.render.camera import encode_normals
    from icon.stages.hps import read_fit_params

    t_start = time.perf_counter()
    s, loop = refine_settings(settings)
    rgb, mask = _read_crop(crop_path)
    size = rgb.shape[0]
    if body is None:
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

    initial_vertices = _body_vertices(body, params)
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


# ---------------------------------------------------------------- stage reconstruct


def reconstruct_frame(refine_dir: str | os.PathLike, out_path: str | os.PathLike,
                      settings: Mapping[str, Any] | ReconstructSettings | None = None,
                      implicit_checkpoint: str | os.PathLike | None = None, *,
                      stats_path: str | os.PathLike | None = None,
                      body: BodyModel | None = None, model: Any = None) -> dict[str, Any]:
    """The clothed surface of one frame from its refine folder (the refined body and the
    final clothed normal maps), by :func:`icon.implicit.reconstruct.reconstruct`.

    Args:
        refine_dir: output folder of :func:`refine_frame`.
        out_path: the raw mesh to write (PLY, body frame, metres; atomically).
        settings: fields of :class:`ReconstructSettings`.
        implicit_checkpoint: the implicit function (None: the packaged one).
        stats_path: JSON of what was done (default: ``out_path`` with ``.json``).
        body: the body model (default: anny).
        model: the function of ``implicit_checkpoint`` already loaded
            (:func:`icon.implicit.train.load_implicit`; None: loaded here).

    Returns:
        The stats written: vertex and face counts, topology, field queries, seconds,
        settings.

    Raises:
        ReconstructError: no surface was found.
    """
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.implicit.train import load_implicit
    from icon.post.export import write_ply
    from icon.stages.hps import read_fit_params

    t_start = time.perf_counter()
    s = _settings(ReconstructSettings, settings, "reconstruct")
    refine_dir = Path(refine_dir)
    front = read_image(refine_dir / NORMAL_FRONT)
    back = read_image(refine_dir / NORMAL_BACK)
    if body is None:
        from icon.body import load_body_model

        body = load_body_model("anny")
    params, camera = read_fit_params(refine_dir / REFINED_BODY, body,
                                     image_size=front.shape[0])
    if model is None:
        model = load_implicit(implicit_checkpoint)
    vertices = _body_vertices(body, params)
    view = View.from_encoded(camera, front, back)
    surface = reconstruct(model, vertices, body.faces.cpu().numpy(), view,
                          resolution=s.resolution, margin_m=s.margin_m,
                          use_body_normal=s.use_body_normal)
    if len(surface.faces) == 0:
        raise ReconstructError(f"{refine_dir}: the implicit function found no surface "
                               "(check the normal maps and the refined body)")
    write_ply(out_path, surface.vertices, surface.faces)
    stats = {
        "refine_dir": str(refine_dir),
        "implicit_checkpoint": str(implicit_checkpoint) if implicit_checkpoint else "packaged",
        "settings": dataclasses.asdict(s),
        "vertices": len(surface.vertices),
        "faces": len(surface.faces),
        "topology": mesh_topology(surface.faces).as_dict(),
        "bounds_m": [surface.vertices.min(0).tolist(), surface.vertices.max(0).tolist()],
        "queries": int(surface.queries),
        "seconds": {"extraction": round(float(surface.seconds), 3),
                    "field": round(float(surface.field_seconds), 3),
                    "total": round(time.perf_counter() - t_start, 3)},
    }
    write_json(stats_path or Path(out_path).with_suffix(".json"), stats)
    log.info("%s: %d vertices, %d faces in %.1f s", out_path, stats["vertices"],
             stats["faces"], stats["seconds"]["total"])
    return stats


# ---------------------------------------------------------------- stage clean


def clean_frame(raw_mesh: str | os.PathLike, out_dir: str | os.PathLike,
                settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Clean a raw mesh (:func:`icon.post.clean.clean_mesh`) and write it as OBJ, PLY and
    GLB (no colours yet) with ``clean.json``.

    Args:
        raw_mesh: PLY of :func:`reconstruct_frame`.
        out_dir: the folder to write (replaced; atomically).
        settings: fields of :class:`~icon.post.clean.CleanSettings` (the workflow's
            ``clean`` section).

    Returns:
        What was written to ``clean.json``: ``watertight``, ``components_removed`` and
        the cleaning report (input and output counts and topology, steps, seconds).
    """
    from icon.post.clean import CleanSettings, clean_mesh
    from icon.post.export import write_glb, write_obj, write_ply

    s = _settings(CleanSettings, settings, "clean")
    vertices, faces = _read_mesh(raw_mesh)
    result = clean_mesh(vertices, faces, s)
    if len(result.faces) == 0:
        raise ValueError(f"{raw_mesh}: nothing is left after cleaning")
    record = {"raw_mesh": str(raw_mesh), "watertight": bool(result.watertight),
              "components_removed": int(result.components_removed), **result.report}
    with atomic_directory(out_dir) as tmp:
        write_obj(tmp / MESH_OBJ, result.vertices, result.faces)
        write_ply(tmp / MESH_PLY, result.vertices, result.faces)
        write_glb(tmp / MESH_GLB, result.vertices, result.faces)
        write_json(tmp / CLEAN_RECORD, record)
    log.info("%s: %d -> %d faces, watertight %s, %d pieces removed (%.2f s)", raw_mesh,
             len(faces), len(result.faces), result.watertight, result.components_removed,
             result.report["seconds"])
    return record


# ---------------------------------------------------------------- stage colour


def colour_frame(clean_dir: str | os.PathLike, crop_path: str | os.PathLike,
                 refine_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                 unseen: str = "ray", views: int = TURNTABLE_VIEWS) -> dict[str, Any]:
    """Vertex colours of a cleaned mesh from its crop, and pictures to judge it.

    Args:
        clean_dir: output folder of :func:`clean_frame`.
        crop_path: the frame's RGBA crop (the colours and the overlay's background).
        refine_dir: output folder of :func:`refine_frame` (its camera).
        out_dir: the folder to write (replaced; atomically): ``mesh.ply`` / ``mesh.glb``
            with vertex colours, ``overlay.png`` (the mesh, grey and shaded, over the
            crop), ``turntable.png`` (``views`` yaw views, coloured) and ``colour.json``.
        unseen: rule for vertices the camera does not see (:func:`vertex_colours`).

    Returns:
        What was written to ``colour.json``.
    """
    from icon.post.colour import vertex_colours
    from icon.post.export import write_glb, write_ply
    from icon.post.views import overlay_png, turntable_png

    t_start = time.perf_counter()
    vertices, faces = _read_mesh(Path(clean_dir) / MESH_PLY)
    rgb, mask = _read_crop(crop_path)
    camera = dataclasses.replace(read_refined_camera(refine_dir), image_size=rgb.shape[0])
    colours, seen = vertex_colours(vertices, faces, rgb, camera, mask, unseen=unseen)
    record = {"clean_dir": str(clean_dir), "crop": str(crop_path), "unseen": unseen,
              "vertices": len(vertices), "faces": len(faces),
              "seen_fraction": round(float(seen.mean()), 4) if len(seen) else 0.0}
    with atomic_directory(out_dir) as tmp:
        write_ply(tmp / MESH_PLY, vertices, faces, colours)
        write_glb(tmp / MESH_GLB, vertices, faces, colours)
        overlay_png(rgb, vertices, faces, camera, tmp / MESH_OVERLAY)
        turntable_png(vertices, faces, colours, tmp / TURNTABLE, views, size=rgb.shape[0])
        record["seconds"] = round(time.perf_counter() - t_start, 3)
        write_json(tmp / COLOUR_RECORD, record)
    log.info("%s: coloured %d vertices (%.0f%% seen) in %.1f s", out_dir, len(vertices),
             100 * record["seen_fraction"], record["seconds"])
    return record


# ---------------------------------------------------------------- stage mesh_sheet


def mesh_sheet(coloured_dirs: Sequence[str | os.PathLike], out_path: str | os.PathLike, *,
               labels: Sequence[str] | None = None, tile_height: int = 192) -> Path:
    """One picture of a subject's meshes: per frame, the mesh over its crop next to its
    turntable, in a roughly square grid.

    Args:
        coloured_dirs: output folders of :func:`colour_frame`, in frame order.
        out_path: the PNG to write (atomically).
        labels: one text per frame (default: the folders' names, i.e. the frame ids).
        tile_height: pixels of each frame's row.
    """
    from icon.refine.infer import resize_square
    from icon.tiles import contact_sheet

    dirs = [Path(d) for d in coloured_dirs]
    if not dirs:
        raise ValueError("mesh_sheet: no frames")
    tiles = []
    for d in dirs:
        turntable = read_image(d / TURNTABLE)
        overlay = resize_square(read_image(d / MESH_OVERLAY), turntable.shape[0])
        tiles.append(np.concatenate([overlay, turntable], axis=1))
    aspect = tiles[0].shape[1] / tiles[0].shape[0]
    columns = max(1, round(math.sqrt(len(tiles) / aspect)))
    return contact_sheet(tiles, out_path, columns=columns, tile_height=tile_height,
                         labels=list(labels) if labels is not None else [d.name for d in dirs])
