"""Stage ``animate``: one subject's avatar driven by another video subject's filmed motion.

:func:`animate_avatar` reads the avatar folder of subject A (stage ``avatar``) and the
results folder of a video subject B (:func:`read_filmed_motion`: its fitted frames in
order, their refined bodies, crops and timestamps), puts B's motion in the avatar's world
and on A's body (:func:`icon.avatar.retarget.retarget_motion`: upright, smoothed, feet on
the floor, travelling sideways as B did), and writes::

    motion.mp4            the avatar posed in every frame (pose-dependent shape, colours)
    motion.glb            the rigged, coloured canonical avatar (as ``avatar.glb``) with
                          the motion as a glTF animation: Blender or a game engine plays it
    motion_turntable.png  the first frame from 8 yaws
    motion.json           frames, source of the bodies, fps, smoothing, travel, timings
                          and how far the GLB's first frame lies from the avatar's own
                          skinning of the same mesh

in ``out_dir`` (by default ``results/A/animated/B``, :func:`default_out_dir`), written
atomically as one folder. A and B may be the same subject.

The motion's bodies are B's refined bodies (``refine/{frame}/refined_body.json``) when
every fitted frame has one, else its fitted bodies (``fit/{frame}.npz``). The fps is
``settings.fps``, or the rate of B's kept frames (their timestamps in
``frames/frames.json``), or :data:`DEFAULT_FPS`.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from icon.avatar.animate import animate, load_avatar, skin_vertices
from icon.avatar.export import (
    gltf_animation_from_body_params,
    pose_glb_skin,
    read_rigged_glb,
    rigged_avatar_glb,
    validate_glb,
)
from icon.avatar.retarget import DEFAULT_SMOOTH_SIGMA, FilmedMotion, retarget_motion
from icon.body import load_body_model
from icon.body.model import BodyModel, BodyParams
from icon.errors import UserError
from icon.io import CheckpointError, atomic_directory, check_checkpoint, read_json, write_json
from icon.render.camera import GLTF_FROM_BODY
from icon.segment import Crop
from icon.stages.avatar import AVATAR_PT, CANONICAL_PLY, MOTION_TURNTABLE, read_coloured_mesh
from icon.stages.frames import FRAMES_JSON
from icon.stages.hps import FIT_INDEX, read_fit_index, read_fit_params
from icon.stages.per_frame import REFINED_BODY, settings_from
from icon.stages.segment import SEGMENT_INDEX

log = logging.getLogger(__name__)

MOTION_MP4, MOTION_GLB, MOTION_RECORD = "motion.mp4", "motion.glb", "motion.json"
#: the files of the stage's folder (the workflow's rule lists the same)
ANIMATE_FILES = (MOTION_MP4, MOTION_GLB, MOTION_TURNTABLE, MOTION_RECORD)
#: frames per second when neither the settings nor the frames' timestamps give one
DEFAULT_FPS = 8.0
SOURCE_REFINE, SOURCE_FIT = "refine", "fit"


class MotionInputError(UserError):
    """The avatar or the motion folder cannot be used (missing, unfitted, too short)."""


@dataclasses.dataclass(frozen=True)
class AnimateSettings:
    """The workflow's ``animate`` section.

    Attributes:
        fps: frames per second of the video and the animation (None: the motion's own).
        smooth_sigma: temporal smoothing of the motion, frames (0: none).
        resolution: marching-cubes grid of the posed meshes of the video.
        influences: joints per vertex in the GLB (a multiple of 4).
        size: the video's side, pixels.
    """

    fps: float | None = None
    smooth_sigma: float = DEFAULT_SMOOTH_SIGMA
    resolution: int = 160
    influences: int = 4
    size: int = 256

    def __post_init__(self) -> None:
        if self.fps is not None and not self.fps > 0:
            raise ValueError(f"animate fps must be > 0, got {self.fps}")
        if self.smooth_sigma < 0:
            raise ValueError(f"animate smooth_sigma must be >= 0, got {self.smooth_sigma}")


def default_out_dir(avatar_dir: str | os.PathLike, motion_dir: str | os.PathLike) -> Path:
    """``results/A/animated/B`` for the avatar ``results/A/avatar`` and motion ``results/B``."""
    return Path(avatar_dir).parent / "animated" / Path(motion_dir).resolve().name


def _fitted_frames(motion_dir: Path) -> list[str]:
    index_path = motion_dir / "fit" / FIT_INDEX
    try:
        index = read_fit_index(motion_dir / "fit")
    except FileNotFoundError:
        raise MotionInputError(
            f"{index_path}: no such file, so {motion_dir} has no fitted bodies; --motion "
            f"must be a video subject's results folder (results/B, with fit/ from the "
            f"workflow: snakemake results/{motion_dir.name}/fit_sheet.png)") from None
    frames = list(index.get("fitted") or [])
    if len(frames) < 2:
        why = f" ({index['error']})" if index.get("error") else ""
        raise MotionInputError(f"{index_path}: {len(frames)} fitted frame(s){why}; a motion "
                               "needs at least 2: give the subject a video with more frames "
                               "in which the person is seen")
    return frames


def _motion_fps(motion_dir: Path, frames: list[str]) -> float | None:
    """1 / the median spacing of the frames' timestamps, or None when unknown."""
    path = motion_dir / "frames" / FRAMES_JSON
    if not path.is_file():
        return None
    stamps = {r.get("frame"): r.get("timestamp") for r in read_json(path).get("frames", [])}
    t = [stamps.get(f) for f in frames]
    if any(s is None for s in t):
        return None
    step = float(np.median(np.diff(t)))
    return 1.0 / step if step > 0 else None


def read_filmed_motion(motion_dir: str | os.PathLike, body: BodyModel
                       ) -> tuple[FilmedMotion, str, float | None]:
    """A video subject's fitted bodies (see the module docstring).

    Args:
        motion_dir: the subject's results folder (``results/B``).
        body: the body model the subject was fitted with.

    Returns:
        the :class:`~icon.avatar.retarget.FilmedMotion`, the source of its bodies
        (:data:`SOURCE_REFINE` or :data:`SOURCE_FIT`) and the frames' rate (frames per
        second, None when unknown).

    Raises:
        MotionInputError: no fit folder, fewer than 2 fitted frames, a fitted frame's file
            missing.
    """
    motion_dir = Path(motion_dir)
    frames = _fitted_frames(motion_dir)
    refined = [motion_dir / "refine" / f / REFINED_BODY for f in frames]
    source = SOURCE_REFINE if all(p.is_file() for p in refined) else SOURCE_FIT
    paths = refined if source == SOURCE_REFINE else \
        [motion_dir / "fit" / f"{f}.npz" for f in frames]
    if source == SOURCE_FIT:
        log.info("%s: not every fitted frame is refined; the motion uses the fitted bodies",
                 motion_dir)
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise MotionInputError(f"{missing[0]}: no such file, though {motion_dir / 'fit'} lists "
                               f"its frame as fitted ({len(missing)} missing); rerun the "
                               "subject's fit (the folder is incomplete)")
    read = [read_fit_params(p, body) for p in paths]
    params = BodyParams(*(torch.cat([getattr(p, f.name) for p, _ in read])
                          for f in dataclasses.fields(BodyParams)))
    crops = None
    segment_index = motion_dir / "segment" / SEGMENT_INDEX
    if segment_index.is_file():
        by_frame = {r["frame"]: r.get("crop") for r in read_json(segment_index)["frames"]}
        if all(by_frame.get(f) for f in frames):
            crops = [Crop.from_any(by_frame[f]) for f in frames]
    if crops is None:
        log.warning("%s: no crops for the fitted frames; the motion will not travel",
                    segment_index)
    filmed = FilmedMotion(params=params, cameras=[c for _, c in read], crops=crops,
                          frames=frames)
    return filmed, source, _motion_fps(motion_dir, frames)


def _read_avatar(avatar_dir: Path):
    """(avatar, canonical vertices (V, 3), faces (F, 3), colours (V, 3) uint8) of an
    avatar folder."""
    fix = (f"--avatar must be the avatar stage's folder (results/A/avatar; the workflow "
           f"makes it: snakemake {avatar_dir / 'avatar.glb'})")
    if not avatar_dir.is_dir():
        raise MotionInputError(f"{avatar_dir}: no such folder; {fix}")
    for name in (AVATAR_PT, CANONICAL_PLY):
        if not (avatar_dir / name).is_file():
            raise MotionInputError(f"{avatar_dir / name}: no such file; {fix}")
    try:
        check_checkpoint(avatar_dir / AVATAR_PT, "the avatar")
    except CheckpointError:
        raise MotionInputError(
            f"{avatar_dir / AVATAR_PT}: not a whole avatar (truncated, or not written by the "
            f"avatar stage); rebuild it: snakemake --forcerun avatar "
            f"{avatar_dir / 'avatar.glb'}") from None
    vertices, faces, colours = read_coloured_mesh(avatar_dir / CANONICAL_PLY)
    return load_avatar(avatar_dir / AVATAR_PT), vertices.astype(np.float32), faces, colours


def animate_avatar(avatar_dir: str | os.PathLike, motion_dir: str | os.PathLike,
                   out_dir: str | os.PathLike | None = None,
                   settings: Mapping[str, Any] | AnimateSettings | None = None
                   ) -> dict[str, Any]:
    """Drive the avatar of ``avatar_dir`` with the motion filmed in ``motion_dir`` and write
    the video and the animated GLB (see the module docstring).

    Args:
        avatar_dir: the avatar stage's folder of subject A (``avatar.pt``,
            ``canonical.ply``).
        motion_dir: the results folder of a video subject B (``fit/``, ``refine/``,
            ``segment/``, ``frames/``).
        out_dir: the output folder (replaced atomically); default
            :func:`default_out_dir`.
        settings: :class:`AnimateSettings` or the workflow's ``animate`` section.

    Returns:
        What was written to ``motion.json``.

    Raises:
        MotionInputError: an unusable avatar or motion folder (names the file and the fix).
    """
    t0 = time.perf_counter()
    s = settings_from(AnimateSettings, settings, "animate")
    avatar_dir, motion_dir = Path(avatar_dir), Path(motion_dir)
    out_dir = default_out_dir(avatar_dir, motion_dir) if out_dir is None else Path(out_dir)
    avatar, verts_c, faces_c, colours = _read_avatar(avatar_dir)
    body = load_body_model("anny")
    filmed, source, filmed_fps = read_filmed_motion(motion_dir, body)
    fps = round(float(s.fps or filmed_fps or DEFAULT_FPS), 6)
    poses = retarget_motion(filmed, body, avatar.body_shape[0], s.smooth_sigma)
    t_read = time.perf_counter() - t0

    with atomic_directory(out_dir) as tmp:
        glb = rigged_avatar_glb(avatar, body, verts_c, faces_c, tmp / MOTION_GLB, colours,
                                influences=s.influences,
                                animation=gltf_animation_from_body_params(body, poses, fps))
        validate_glb(glb)
        back = read_rigged_glb(glb)
        if back["animation"] is None or back["animation"].frames != poses.batch_size:
            raise RuntimeError(f"{glb}: the animation did not read back with "
                               f"{poses.batch_size} keyframes")
        first = BodyParams(*(x[:1] for x in dataclasses.astuple(poses)))
        ours = skin_vertices(avatar, verts_c, avatar.transforms(body, first)) @ GLTF_FROM_BODY.T
        glb_error = np.linalg.norm(pose_glb_skin(back, *back["animation"].frame(0)) - ours,
                                   axis=1)
        t_glb = time.perf_counter() - t0 - t_read
        posed = animate(avatar, body, poses, tmp, resolution=s.resolution, fps=fps,
                        size=s.size, colours=(verts_c, colours), name=MOTION_MP4)
        (tmp / "turntable.png").rename(tmp / MOTION_TURNTABLE)
        transl = poses.transl.detach().cpu().double().numpy()
        record = {
            "avatar": str(avatar_dir),
            "motion": str(motion_dir),
            "frames": filmed.frames,
            "source": source,
            "fps": fps,
            "duration_s": round(poses.batch_size / fps, 3),
            "settings": dataclasses.asdict(s),
            "travel_m": round(float(np.ptp(transl[:, 0])), 4),
            "root_height_m": [round(float(transl[:, 2].min()), 4),
                              round(float(transl[:, 2].max()), 4)],
            "glb_first_frame_mm": {"max": round(1e3 * float(glb_error.max()), 3),
                                   "mean": round(1e3 * float(glb_error.mean()), 3)},
            "motion_vertices_mean": int(np.mean([len(m.vertices) for m in posed])),
            "seconds": {"read": round(t_read, 1), "glb": round(t_glb, 1),
                        "video": round(time.perf_counter() - t0 - t_read - t_glb, 1),
                        "total": round(time.perf_counter() - t0, 1)},
        }
        write_json(tmp / MOTION_RECORD, record)
    log.info("%s: %d frames of %s at %.1f fps in %.0f s (GLB's first frame within %.2f mm "
             "of the avatar's skinning)", out_dir, poses.batch_size, motion_dir, fps,
             record["seconds"]["total"], record["glb_first_frame_mm"]["max"])
    return record
