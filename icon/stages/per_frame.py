"""What the per-frame stages share: the files of their folders, and reading them.

The stages :mod:`~icon.stages.refine`, :mod:`~icon.stages.reconstruct`,
:mod:`~icon.stages.clean` and :mod:`~icon.stages.colour` are the paper's per-frame
inference, from a segmented frame and its fitted body to a clothed mesh; the meshes job
runs them (:mod:`icon.stages.chain`). Each reads the folders of the stages before it, by
the names below.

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

Heavy imports (trimesh; torch, which the camera and landmark modules import) happen inside
the functions, so that the workflow can import the stage modules (for file names and
checkpoint paths) at no cost.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from icon.io import read_image, read_json

if TYPE_CHECKING:
    from icon.body.model import BodyModel
    from icon.render.camera import OrthoCamera

#: file names inside the stage folders
REFINED_BODY = "refined_body.json"
BODY_MESH = "body.ply"
NORMAL_FRONT, NORMAL_BACK = "normal_front.png", "normal_back.png"
LOSS_PNG, REFINE_OVERLAY, LOOP_GIF, REFINE_RECORD = (
    "loss.png", "overlay.png", "loop.gif", "refine.json")
MESH_OBJ, MESH_PLY, MESH_GLB, CLEAN_RECORD = "mesh.obj", "mesh.ply", "mesh.glb", "clean.json"
MESH_OVERLAY, TURNTABLE, COLOUR_RECORD = "overlay.png", "turntable.png", "colour.json"
#: the coloured mesh with its texture (:mod:`icon.post.texture`): an OBJ with its
#: material and image, and a GLB
TEXTURED_OBJ, TEXTURED_MTL, TEXTURED_PNG, TEXTURED_GLB = (
    "textured.obj", "textured.mtl", "textured.png", "textured.glb")
#: the files each stage writes into its folder (the workflow's rules list the same)
REFINE_FILES = (REFINED_BODY, BODY_MESH, NORMAL_FRONT, NORMAL_BACK, LOSS_PNG,
                REFINE_OVERLAY, LOOP_GIF, REFINE_RECORD)
CLEAN_FILES = (MESH_OBJ, MESH_PLY, MESH_GLB, CLEAN_RECORD)
COLOUR_FILES = (MESH_PLY, MESH_GLB, MESH_OVERLAY, TURNTABLE, COLOUR_RECORD)
#: ... and with ``colour.texture``
TEXTURED_FILES = (TEXTURED_OBJ, TEXTURED_MTL, TEXTURED_PNG, TEXTURED_GLB)


def settings_from(cls: type, settings: Mapping[str, Any] | Any | None, what: str) -> Any:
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


def read_crop(crop_path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """((S, S, 3) uint8 RGB, (S, S) bool person mask) of a segment-stage crop."""
    from icon.hps.landmarks import mask_from_alpha  # lazy: torch (see the module docstring)

    rgba = read_image(crop_path, keep_alpha=True)
    if rgba.shape[0] != rgba.shape[1]:
        raise ValueError(f"{crop_path}: crops are square, got {rgba.shape[:2]}")
    mask = mask_from_alpha(rgba[..., 3])
    if not mask.any():
        raise ValueError(f"{crop_path}: the crop's person mask is empty")
    return np.ascontiguousarray(rgba[..., :3]), mask


def _camera_from(record: Mapping[str, Any]) -> OrthoCamera:
    from icon.render.camera import OrthoCamera  # lazy: torch (see the module docstring)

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


def read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of a PLY/OBJ file."""
    import trimesh  # lazy: 0.6 s to import (see the module docstring)

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    mesh = trimesh.load(str(path), process=False, force="mesh")
    return (np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3))


def body_vertices(body: BodyModel, params) -> np.ndarray:
    """(V, 3) float64 vertices of the body of ``params`` (B = 1), body frame, metres."""
    import torch  # lazy: see the module docstring

    with torch.no_grad():
        return body(params).vertices[0].cpu().numpy().astype(np.float64)
