"""Stage ``avatar``: one subject's per-frame clothed meshes -> an animatable, coloured avatar.

:func:`build_avatar` reads every fitted frame's coloured mesh (stage ``colour``: body
frame, metres, sRGB vertex colours) and refined body (stage ``refine``: parameters and the
frame's camera), and then:

1. gives every frame the subject's one body shape (the mean of the frames' refined
   shapes: an avatar has one canonical body) and computes each mesh's per-vertex
   visibility from its frame's camera (:func:`icon.render.raycast.vertex_visibility`: what
   that frame saw), which weights the avatar's loss;
2. trains the avatar (:func:`icon.avatar.train.train_avatar`, the settings of the
   workflow's ``avatar.train`` section) in ``train_dir``, which is kept between runs so
   that an interrupted training resumes (a run for other inputs or settings starts afresh);
3. meshes the canonical shape, colours its vertices from the frames' coloured meshes
   (:mod:`icon.avatar.colour`) and, unless ``texture_size`` is 0, cuts it into a UV atlas
   (:func:`icon.geometry.texture.uv_atlas`) and bakes a texture from the frames' crops
   (:func:`icon.avatar.colour.canonical_texture`); exports it as a rigged glTF binary
   bound in the canonical pose (:func:`icon.avatar.export.rigged_avatar_glb`; textured,
   or with vertex colours), checked by reading it back;
4. animates it to a built-in motion it was not trained on (:mod:`icon.avatar.motion`).

Outputs (``out_dir``, written atomically as one folder)::

    avatar.glb        the rigged, textured (or vertex-coloured) canonical mesh
    canonical.ply     the same mesh with vertex colours
    canonical.obj, canonical.mtl, canonical.png   with a texture: the mesh with its UVs,
                      vertex colours, material and texture image
    avatar.pt         the trained avatar (icon.avatar.animate.load_avatar)
    motion.gif        the avatar dancing (the motion's poses, coloured)
    motion_turntable.png   the first pose of the motion from 8 yaws
    canonical_turntable.png  the canonical avatar from 4 yaws (textured if it has one)
    loss_curve.png    training losses
    avatar.json       settings, frames used, timings, visibility and colour figures
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import trimesh

from icon.avatar.animate import animate, canonical_mesh, load_avatar, turntable_png
from icon.avatar.canonical import carry_to_shape
from icon.avatar.colour import canonical_colours, canonical_texture
from icon.avatar.export import read_rigged_glb, rigged_avatar_glb, validate_glb
from icon.avatar.motion import builtin_motion
from icon.avatar.train import AvatarSettings, silhouettes_from_masks, train_avatar
from icon.body import load_body_model
from icon.errors import UserError
from icon.geometry.texture import uv_atlas
from icon.io import atomic_directory, write_json
from icon.post.export import write_obj, write_ply
from icon.render.raycast import vertex_visibility
from icon.stages.hps import read_fit_params
from icon.stages.per_frame import read_crop

log = logging.getLogger(__name__)

AVATAR_GLB, CANONICAL_PLY, AVATAR_PT = "avatar.glb", "canonical.ply", "avatar.pt"
MOTION_GIF, MOTION_TURNTABLE, CANONICAL_TURNTABLE = (
    "motion.gif", "motion_turntable.png", "canonical_turntable.png")
LOSS_CURVE, AVATAR_RECORD = "loss_curve.png", "avatar.json"
#: the files of the stage's folder (the workflow's rule lists the same)
AVATAR_FILES = (AVATAR_GLB, CANONICAL_PLY, AVATAR_PT, MOTION_GIF, MOTION_TURNTABLE,
                CANONICAL_TURNTABLE, LOSS_CURVE, AVATAR_RECORD)
#: the files a textured avatar adds (the OBJ names its material and image after itself)
CANONICAL_OBJ = "canonical.obj"
TEXTURE_FILES = (CANONICAL_OBJ, "canonical.mtl", "canonical.png")


class AvatarInputError(UserError):
    """The subject's frames cannot make an avatar (too few, or unreadable)."""


@dataclasses.dataclass(frozen=True)
class AvatarStageSettings:
    """The workflow's ``avatar`` section (without ``subjects``).

    Attributes:
        min_frames: fewer fitted frames than this is an error (an avatar needs poses).
        max_frames: train on at most this many frames, evenly spaced (None: all).
        resolution: marching-cubes grid of the canonical and posed meshes.
        influences: joints per vertex in the GLB (a multiple of 4).
        texture_size: side of the baked texture, texels (0: vertex colours only).
        motion: ``family`` (a pose family of icon.synth.poses), ``keys``,
            ``frames_per_key``, ``seed`` of :func:`icon.avatar.motion.builtin_motion`.
        train: overrides of :class:`icon.avatar.train.AvatarSettings` fields.
    """

    min_frames: int = 2
    max_frames: int | None = 48
    resolution: int = 160
    influences: int = 4
    texture_size: int = 1024
    motion: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    train: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.min_frames < 1:
            raise ValueError(f"avatar min_frames must be >= 1, got {self.min_frames}")
        if self.max_frames is not None and self.max_frames < self.min_frames:
            raise ValueError(f"avatar max_frames ({self.max_frames}) is below min_frames "
                             f"({self.min_frames})")
        if self.texture_size < 0:
            raise ValueError(f"avatar texture_size must be >= 0, got {self.texture_size}")


def _settings(settings: Mapping[str, Any] | AvatarStageSettings | None) -> AvatarStageSettings:
    if isinstance(settings, AvatarStageSettings):
        return settings
    raw = dict(settings or {})
    raw.pop("subjects", None)
    known = {f.name for f in dataclasses.fields(AvatarStageSettings)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValueError(f"unknown avatar settings {unknown}; expected {sorted(known)}")
    return AvatarStageSettings(**raw)


def _train_settings(overrides: Mapping[str, Any]):
    known = {f.name for f in dataclasses.fields(AvatarSettings)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown avatar.train settings {unknown}; expected some of "
                         f"{sorted(known)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    return AvatarSettings(**values)


def even_subset(n: int, keep: int | None) -> list[int]:
    """Indices of at most ``keep`` of ``n`` items, evenly spaced, first and last included."""
    if keep is None or n <= keep:
        return list(range(n))
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, keep)})


def read_coloured_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices, (F, 3) int64 faces and (V, 3) uint8 colours of a PLY."""
    path = Path(path)
    if not path.is_file():
        raise AvatarInputError(f"{path}: no such mesh; run the colour stage")
    mesh = trimesh.load(str(path), process=False, force="mesh")
    colours = getattr(mesh.visual, "vertex_colors", None)
    # trimesh fills in a default grey for a mesh without colours (visual kind None)
    if getattr(mesh.visual, "kind", None) != "vertex" or len(colours) != len(mesh.vertices):
        raise AvatarInputError(f"{path}: the mesh has no vertex colours (expected the colour "
                               "stage's mesh.ply)")
    if len(mesh.faces) == 0:
        raise AvatarInputError(f"{path}: the mesh has no faces")
    return (np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.int64), np.asarray(colours)[:, :3].astype(np.uint8))


@dataclasses.dataclass
class AvatarFrames:
    """What the avatar is trained on, per frame (F frames, same order).

    Attributes:
        meshes: ``(vertices (V, 3) float64, faces (F, 3) int64)`` coloured meshes, body
            frame, metres.
        colours: (V, 3) uint8 sRGB vertex colours of each mesh.
        params: refined bodies (B = 1 each), every one with the subject's ``shape``.
        visibility: (V,) bool: the vertex was seen by its frame's camera.
        cameras: each frame's crop camera (the refined body's).
        shape: (1, S) the subject's one shape, the mean of the frames' refined shapes.
    """

    meshes: list[tuple[np.ndarray, np.ndarray]]
    colours: list[np.ndarray]
    params: list
    visibility: list[np.ndarray]
    cameras: list
    shape: torch.Tensor


def read_avatar_frames(mesh_paths: Sequence[str | os.PathLike],
                       body_paths: Sequence[str | os.PathLike], body) -> AvatarFrames:
    """Read the frames an avatar is trained on (step 1 of the module docstring): each
    frame's coloured mesh (``coloured/{frame}/mesh.ply``) and refined body
    (``refine/{frame}/refined_body.json``, same order), the mesh's visibility from the
    frame's camera, and every body given the mean shape.

    Raises:
        AvatarInputError: a mesh without colours, or no such file.
    """
    meshes, colours, params, visible, cameras = [], [], [], [], []
    for mesh_path, body_path in zip(mesh_paths, body_paths, strict=True):
        v, f, c = read_coloured_mesh(mesh_path)
        p, camera = read_fit_params(body_path, body)
        cameras.append(camera)
        meshes.append((v, f))
        colours.append(c)
        params.append(p)
        visible.append(vertex_visibility(v, f, camera))
    shape = torch.stack([p.shape[0] for p in params]).mean(0, keepdim=True)
    # each mesh was reconstructed around its frame's own refined shape: carried onto the
    # shared one, so that the frames agree in canonical space (carry_to_shape says why)
    meshes = [(carry_to_shape(body, v, p, shape), f) for (v, f), p in zip(meshes, params,
                                                                           strict=True)]
    params = [dataclasses.replace(p, shape=shape.clone()) for p in params]
    return AvatarFrames(meshes, colours, params, visible, cameras, shape)


def build_avatar(mesh_paths: Sequence[str | os.PathLike],
                 body_paths: Sequence[str | os.PathLike], out_dir: str | os.PathLike,
                 train_dir: str | os.PathLike,
                 settings: Mapping[str, Any] | AvatarStageSettings | None = None,
                 crop_paths: Sequence[str | os.PathLike] | None = None) -> dict[str, Any]:
    """Train, colour, export and animate one subject's avatar (see the module docstring).

    Args:
        mesh_paths: each frame's coloured mesh (``coloured/{frame}/mesh.ply``).
        body_paths: the same frames' ``refine/{frame}/refined_body.json``, same order.
        out_dir: the stage's folder (replaced atomically).
        train_dir: the training folder (checkpoint, history; kept for resumption).
        settings: :class:`AvatarStageSettings` or the workflow's ``avatar`` section.
        crop_paths: the same frames' RGBA crops (``segment/{frame}.png``), same order:
            the texture's pixels (needed unless ``texture_size`` is 0).

    Returns:
        What was written to ``avatar.json``.

    Raises:
        AvatarInputError: fewer frames than ``min_frames``, mismatched lists, a mesh
            without colours.
    """
    t0 = time.perf_counter()
    s = _settings(settings)
    train_settings = _train_settings(s.train)
    if len(mesh_paths) != len(body_paths):
        raise AvatarInputError(f"{len(mesh_paths)} meshes but {len(body_paths)} refined "
                               "bodies: one of each per frame")
    if len(mesh_paths) < s.min_frames:
        raise AvatarInputError(
            f"{out_dir}: {len(mesh_paths)} reconstructed frame(s), the avatar needs at least "
            f"{s.min_frames} (config avatar.min_frames); give the subject more frames "
            "(frames.max_frames, frames.fps) or leave it out of avatar.subjects")
    if s.texture_size and crop_paths is None:
        raise AvatarInputError(f"a textured avatar needs one crop per frame: {len(mesh_paths)} "
                               "meshes, no crops (or set avatar.texture_size to 0)")
    if crop_paths is not None and len(crop_paths) != len(mesh_paths):
        raise AvatarInputError(f"{len(mesh_paths)} meshes but {len(crop_paths)} crops: one "
                               "crop (segment/{frame}.png) per frame, in the meshes' order")
    chosen = even_subset(len(mesh_paths), s.max_frames)
    body = load_body_model("anny")
    frames = read_avatar_frames([mesh_paths[i] for i in chosen],
                                [body_paths[i] for i in chosen], body)
    meshes, colours, params = frames.meshes, frames.colours, frames.params
    visible, cameras, shape = frames.visibility, frames.cameras, frames.shape
    t_read = time.perf_counter() - t0

    # the crops (rgb, person mask), read once: the masks keep the avatar out of what the
    # frames saw as background, the pixels are the texture's
    crops = None if crop_paths is None else [read_crop(crop_paths[i]) for i in chosen]
    silhouettes = None if crops is None else silhouettes_from_masks(
        cameras, [mask for _, mask in crops])
    avatar = train_avatar(meshes, params, visible, train_dir, train_settings, body=body,
                          restart_on_mismatch=True, silhouettes=silhouettes)
    t_train = time.perf_counter() - t0 - t_read

    verts_c, faces_c, _ = canonical_mesh(avatar, resolution=s.resolution)
    painted = canonical_colours(avatar, body, verts_c,
                                [(v, c, vis, p) for (v, _), c, vis, p in
                                 zip(meshes, colours, visible, params, strict=True)])
    texture = atlas = None
    t_texture = time.perf_counter()
    if s.texture_size:
        atlas = uv_atlas(verts_c, faces_c, size=s.texture_size)
        t_atlas = time.perf_counter() - t_texture
        views = [(rgb, mask, camera, p) for (rgb, mask), camera, p in
                 zip(crops, cameras, params, strict=True)]
        texture = canonical_texture(avatar, body, verts_c, faces_c, atlas, views, painted.colours)
        del views
    t_texture = time.perf_counter() - t_texture
    motion_cfg = {"family": "dance", "keys": 4, "frames_per_key": 6, "seed": 0,
                  **dict(s.motion)}
    poses = builtin_motion(body, shape[0], **motion_cfg)
    train_dir = Path(train_dir)
    with atomic_directory(out_dir) as tmp:
        # glTF multiplies a texture by COLOR_0: a textured file has no vertex colours
        glb = rigged_avatar_glb(avatar, body, verts_c, faces_c, tmp / AVATAR_GLB,
                                None if texture else painted.colours, influences=s.influences,
                                atlas=atlas, texture=None if texture is None else texture.image)
        validate_glb(glb)
        back = read_rigged_glb(glb)
        wrote = len(verts_c) if atlas is None else len(atlas.uv)
        if len(back["vertices"]) != wrote or (texture is not None and back["texture"] is None):
            raise RuntimeError(f"{glb}: read back {len(back['vertices'])} vertices, wrote "
                               f"{wrote}")
        write_ply(tmp / CANONICAL_PLY, verts_c, faces_c, painted.colours)
        if texture is not None:
            write_obj(tmp / CANONICAL_OBJ, verts_c, faces_c, painted.colours, uv=atlas.uv,
                      uv_faces=atlas.faces, texture=texture.image)
        shutil.copyfile(train_dir / "avatar.pt", tmp / AVATAR_PT)
        load_avatar(tmp / AVATAR_PT)  # the copy loads
        shutil.copyfile(train_dir / "loss_curve.png", tmp / LOSS_CURVE)
        turntable_png(verts_c, faces_c, tmp / CANONICAL_TURNTABLE, views=4,
                      colours=painted.colours,
                      texture=None if texture is None else (atlas.face_uvs(), texture.image))
        posed = animate(avatar, body, poses, tmp, resolution=s.resolution,
                        colours=(verts_c, painted.colours), name=MOTION_GIF)
        (tmp / "turntable.png").rename(tmp / MOTION_TURNTABLE)
        record = {
            "frames": [str(Path(mesh_paths[i]).parent.name) for i in chosen],
            "frames_available": len(mesh_paths),
            "shape": shape[0].tolist(),
            "visible_fraction": [round(float(v.mean()), 4) for v in visible],
            "masks": silhouettes is not None,  # the crops' person masks shaped the avatar
            "canonical_vertices": len(verts_c),
            "colour_seen_fraction": round(painted.seen_fraction, 4),
            "texture": None if texture is None else {
                "size": s.texture_size, "atlas_vertices": len(atlas.uv),
                "covered_fraction": round(texture.covered_fraction, 4),
                "seen_fraction": round(texture.seen_fraction, 4),
                "seconds": {"atlas": round(t_atlas, 1), "bake": round(t_texture - t_atlas, 1)}},
            "canonical_kept": [round(k, 4) for k in avatar.meta.get("kept", [])],
            "motion": dict(motion_cfg, frames=poses.batch_size),
            "motion_vertices_mean": int(np.mean([len(m.vertices) for m in posed])),
            "train_settings": train_settings.as_dict(),
            "stage_settings": {k: v for k, v in dataclasses.asdict(s).items()
                               if k != "train"},
            "seconds": {"read": round(t_read, 1), "train": round(t_train, 1),
                        "total": round(time.perf_counter() - t0, 1)},
        }
        write_json(tmp / AVATAR_RECORD, record)
    log.info("%s: avatar from %d frames in %.0f s (train %.0f s); colours %.0f%% from seen "
             "vertices", out_dir, len(chosen), record["seconds"]["total"], t_train,
             100 * painted.seen_fraction)
    return record
