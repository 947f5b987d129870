"""``python -m icon.bench avatar_real``: avatars of real videos, scored on held-out frames.

Each video's avatar is trained on most of its frames and judged on the others against
what the pipeline itself observed of them (the person masks, the predicted normals).

Inputs: the videos of ``<shared>/real/videos/`` (``<shared>`` is ``$ICON_SHARED_DIR``,
default ``<repository>/../shared``, or the ``--shared`` option; measuring only: nothing
read from there is committed, everything goes to ``results/bench_avatar_real/``,
git-ignored, or ``--out``). Without the folder the bench prints why and its JSON line says
``"skipped": true``.

Protocol, per video:

1. **The chain, as the workflow runs it**: the two per-subject jobs of
   :mod:`icon.stages.chain` (frames -> segment -> landmarks -> video body fit, then
   refine -> reconstruct -> clean -> colour of every fitted frame) at the workflow's
   default settings (:func:`icon.config.validate_config` of an empty config), on at most
   ``frames`` frames (default 48) taken every ``stride``-th source frame, the stride that
   spans the whole video (:func:`frame_stride`). The subject folder is kept: a rerun with
   the same video and settings reuses it (:func:`run_chain`; its minutes are those of the
   run that made it).
2. **Split**: of the fitted frames in order, every 4th (positions 2, 6, 10, ...:
   :func:`split_frames`, so that each has training frames on both sides) is held out; the
   rest train the avatar exactly as the ``avatar`` stage does
   (:func:`icon.stages.avatar.read_avatar_frames`: the coloured meshes, the refined
   bodies with the training frames' mean shape, each mesh carried onto it, visibility from
   each frame's camera, the person masks of the segment stage's crops;
   :func:`icon.avatar.train.train_avatar` at default
   :class:`~icon.avatar.train.AvatarSettings` (``--avatar KEY=VALUE`` replaces some),
   trained afresh in ``<out>/<video>/avatar_train``).
3. **Held-out frames**: the avatar is posed with the frame's refined body
   (:func:`icon.avatar.animate.pose_avatar`, the stage's grid 160, in the avatar's own
   shape, then carried onto the refined body's shape by
   :func:`icon.avatar.canonical.carry_to_shape`: the whole refined body, shape included,
   is the frame's estimate) and ray-cast with the frame's crop camera, the refined body's
   (:func:`icon.render.raycast.render_normal_maps`, front and back, 512^2). Scored against
   what the pipeline itself saw of that frame: the silhouette's IoU with the segment
   stage's person mask (:func:`icon.image.mask_iou`) and the mean angle, in degrees, between
   the rendered normals and the refine stage's predicted clothed normal maps
   (``normal_front.png`` / ``normal_back.png``, front camera frame) inside the
   intersection of the two masks (:func:`normal_difference_deg`).
4. **Baseline** ("nearest frame"): the training frame nearest in time (of two equally near,
   the one whose ``body_pose`` is nearer, L2 on the axis-angles) gives its own cleaned,
   coloured mesh, re-posed to the held-out body by the body's skinning alone
   (:func:`icon.avatar.canonical.repose_with_body_weights`, as the ``body_lbs`` reference
   of ``python -m icon.bench avatar``) and carried onto its shape likewise, rendered and
   scored the same way.

Figures (last line, JSON): ``per_video`` (each with ``per_frame`` rows) and their means:
``heldout_iou``, ``nearest_frame_iou``, ``heldout_normal_deg`` / ``nearest_frame_normal_deg``
(front), ``heldout_normal_back_deg`` / ``nearest_frame_normal_back_deg``,
``heldout_iou_no_hands`` / ``nearest_frame_iou_no_hands`` (the same IoUs with the pixels
within :data:`HANDS_RADIUS_PX` of the held-out body's projected wrists left out of both
silhouettes: the hands and what they hold, which a person mask includes; reported, not a
target),
``train_minutes`` (wall clock of ``train_avatar``) and ``train_cpu_minutes`` (its CPU time:
on a shared machine the wall clock includes waiting), ``chain_minutes``, ``frames`` (fitted
frames used), ``eval_minutes``; ``targets`` and ``targets_met``.

Picture per video, ``<out>/<video>/heldout.png``: for up to 4 held-out frames, one row:
the crop, the avatar's silhouette against the person mask (green both, red the mask only,
blue the render only), the avatar's front normals, the same two for the baseline, and the
refine stage's predicted front normals.

Heavy imports (the body model, the avatar, open3d) happen inside the functions, so that the
skip path and ``--help`` cost nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import resource
import shutil
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from icon.body.keypoints import COCO17
from icon.config import validate_config
from icon.hps.observe import STAGE_KEYS, fit_overrides, settings_of
from icon.image import mask_iou
from icon.io import read_image, read_json, write_json
from icon.normals.losses import angular_error_deg
from icon.paths import shared_dir
from icon.render.camera import decode_normals, encode_normals
from icon.stages.chain import COLOURED, FIT, REFINE, SEGMENT, mesh_subject, observe_subject
from icon.stages.hps import read_fit_index
from icon.stages.per_frame import MESH_PLY, NORMAL_BACK, NORMAL_FRONT, REFINED_BODY, read_crop
from icon.tiles import contact_sheet

log = logging.getLogger(__name__)

#: videos, inside the shared folder
VIDEOS_SUBDIR = Path("real") / "videos"
#: default output folder (git-ignored)
DEFAULT_OUT = Path("results") / "bench_avatar_real"
#: default frames per video
DEFAULT_FRAMES = 48
#: the chain's record inside a subject folder
CHAIN_RECORD = "chain.json"
#: every HELDOUT_EVERY-th fitted frame, from position HELDOUT_OFFSET, is held out
HELDOUT_EVERY, HELDOUT_OFFSET = 4, 2
#: held-out frames shown in the picture
PICTURE_FRAMES = 4
#: radius of the discs around the held-out body's wrists that the hands-free IoU leaves
#: out, pixels of a 512^2 crop (scaled with the crop)
HANDS_RADIUS_PX = 50
#: the wrists among the COCO-17 keypoints
WRISTS = [COCO17.index("left_wrist"), COCO17.index("right_wrist")]
#: the held-out scores, per frame, per video and over the videos
SCORES = ("heldout_iou", "nearest_frame_iou", "heldout_normal_deg", "nearest_frame_normal_deg",
          "heldout_normal_back_deg", "nearest_frame_normal_back_deg",
          "heldout_iou_no_hands", "nearest_frame_iou_no_hands")
#: video file extensions the bench picks up
VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm")
#: the targets (heldout_iou also has to beat nearest_frame_iou)
TARGETS = {"heldout_iou": 0.9, "train_minutes": 10.0}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's options (``python -m icon.bench avatar_real --help``)."""
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES,
                        help=f"frames per video, spread over it (default {DEFAULT_FRAMES})")
    parser.add_argument("--videos", nargs="+", default=None,
                        help="file names (or stems) of the videos to use (default: all)")
    parser.add_argument("--out", dest="out_dir", default=str(DEFAULT_OUT),
                        help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--workers", type=int, default=2,
                        help="processes of the meshes job (default 2)")
    parser.add_argument("--rerun-chain", dest="rerun_chain", action="store_true",
                        help="run the chain again even where the output folder has it")
    parser.add_argument("--shared", dest="shared", default=None,
                        help="the shared data folder (default $ICON_SHARED_DIR or ../shared)")
    parser.add_argument("--avatar", dest="avatar", nargs="+", default=None,
                        metavar="KEY=VALUE",
                        help="avatar training settings in place of the defaults (fields of "
                             "icon.avatar.train.AvatarSettings, e.g. silhouette_weight=0)")


# ---------------------------------------------------------------- scoring


def outside_discs(shape: tuple[int, int], centres: np.ndarray, radius: float) -> np.ndarray:
    """(H, W) bool: the pixels farther than ``radius`` from every centre ((K, 2) pixel
    coordinates u, v; pixel (u, v) covers [u, u+1) x [v, v+1), its centre at +0.5)."""
    v, u = np.mgrid[:shape[0], :shape[1]] + 0.5
    keep = np.ones(shape, dtype=bool)
    for cu, cv in np.asarray(centres, dtype=np.float64).reshape(-1, 2):
        keep &= (u - cu) ** 2 + (v - cv) ** 2 > radius ** 2
    return keep


def normal_difference_deg(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Mean angle, degrees, between two (H, W, 3) normal maps (same frame; need not be
    unit length) over the (H, W) bool ``mask`` (:func:`icon.normals.losses.angular_error_deg`);
    NaN for an empty mask."""
    a, b, mask = np.asarray(a, np.float32), np.asarray(b, np.float32), np.asarray(mask, bool)
    if a.shape != b.shape or a.shape[:2] != mask.shape or a.shape[-1] != 3:
        raise ValueError(f"normal maps {a.shape}, {b.shape} and mask {mask.shape} must be "
                         "(H, W, 3), (H, W, 3), (H, W)")
    if not mask.any():
        return float("nan")

    def chw(x):
        return torch.from_numpy(np.ascontiguousarray(np.moveaxis(x, -1, 0)))[None]

    unit_b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-6)
    return float(angular_error_deg(chw(a), chw(unit_b), chw(mask[..., None].astype(np.float32))))


def score_render(front, back, person_mask: np.ndarray, pred_front: np.ndarray,
                 pred_back: np.ndarray) -> dict:
    """The figures of one render of one frame.

    Args:
        front, back: :class:`~icon.render.raycast.RenderMaps` of the mesh with the frame's
            camera (normals in the front camera frame).
        person_mask: (H, W) bool, the segment stage's mask of the frame.
        pred_front, pred_back: (H, W, 3) float32, the refine stage's clothed normals
            (front camera frame).

    Returns:
        ``{"iou", "normal_deg", "normal_back_deg"}`` (angles over the masks' intersection).
    """
    return {"iou": mask_iou(front.mask, person_mask),
            "normal_deg": normal_difference_deg(front.normal, pred_front,
                                                front.mask & person_mask),
            "normal_back_deg": normal_difference_deg(back.normal, pred_back,
                                                     back.mask & person_mask)}


def split_frames(frames: list[str]) -> tuple[list[int], list[int]]:
    """(training, held-out) positions in ``frames``: every :data:`HELDOUT_EVERY`-th from
    :data:`HELDOUT_OFFSET` is held out (none if that leaves no training frame)."""
    held = list(range(HELDOUT_OFFSET, len(frames), HELDOUT_EVERY))
    if len(held) >= len(frames):
        held = []
    held_set = set(held)
    return [i for i in range(len(frames)) if i not in held_set], held


def nearest_frame(target: int, candidates: list[int], times: list[float],
                  poses: np.ndarray) -> int:
    """Of ``candidates`` (positions), the one nearest ``target`` in ``times``; of equally
    near ones, the one whose pose vector (``poses[i]``, any length) is nearest (L2)."""
    if not candidates:
        raise ValueError("no candidate frame")
    return min(candidates, key=lambda i: (abs(times[i] - times[target]),
                                          float(np.linalg.norm(poses[i] - poses[target]))))


def mask_picture(person: np.ndarray, render: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: green where both masks are on, red the person only, blue the
    render only, black neither."""
    out = np.zeros(person.shape + (3,), dtype=np.uint8)
    out[person & render] = (60, 200, 60)
    out[person & ~render] = (230, 40, 40)
    out[~person & render] = (40, 90, 240)
    return out


# ---------------------------------------------------------------- the chain


def frame_stride(video: str | Path, frames: int) -> int:
    """The stride that keeps at most ``frames`` frames of ``video`` spread over all of it
    (its header's frame count; 1 when the header has none)."""
    cap = cv2.VideoCapture(str(video))
    try:
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    return max(1, math.ceil(count / frames)) if count > 0 else 1


def chain_settings(video: str | Path, frames: int) -> dict:
    """The workflow's default sections for the two per-subject jobs, with ``frames``
    frames of ``video`` at the stride that spans it."""
    cfg = validate_config({})
    return {"frames": dict(cfg["frames"], stride=frame_stride(video, frames), max_frames=frames),
            "segment": cfg["segment"],
            "fit": {k: v for k, v in cfg["hps"].items() if k not in STAGE_KEYS},
            "video": cfg["hps"]["video"], "params_dir": cfg["hps"]["params_dir"],
            "refine": cfg["refine"],
            "reconstruct": {k: v for k, v in cfg["reconstruct"].items() if k != "checkpoint"},
            "clean": cfg["clean"], "memo": cfg["memo"]}


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (the meshes workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_chain(video: str | Path, subject_dir: str | Path, frames: int = DEFAULT_FRAMES,
              workers: int = 2, rerun: bool = False) -> dict:
    """The workflow's two per-subject jobs (:func:`icon.stages.chain.observe_subject`, then
    :func:`~icon.stages.chain.mesh_subject`) on ``video`` at the workflow's default
    settings, into ``subject_dir``, recorded in ``subject_dir/chain.json``.

    A folder whose record has the same video and settings, and a coloured mesh for every
    fitted frame, is reused as it is (``"reused": true``; the minutes are those of the run
    that made it): the stages' memo cannot restore them once any code of ``icon`` changed.

    Returns:
        The record: ``video``, ``settings``, ``observe`` / ``meshes`` (the jobs' records),
        ``minutes`` / ``cpu_minutes`` (wall clock and CPU, workers included), ``reused``.
    """
    root = Path(subject_dir)
    settings = chain_settings(video, frames)
    record_path = root / CHAIN_RECORD
    if not rerun and record_path.is_file():
        record = read_json(record_path)
        if (record.get("video") == str(video) and record.get("settings") == settings
                and _meshed(root)):
            return {**record, "reused": True}
    s = settings
    t0, c0 = time.perf_counter(), _cpu_seconds()
    observed = observe_subject(video, root, frames=s["frames"], segment=s["segment"],
                               fit=s["fit"], video=s["video"], params_dir=s["params_dir"],
                               memo=s["memo"])
    t1, c1 = time.perf_counter(), _cpu_seconds()
    meshed = mesh_subject(root, refine=s["refine"], reconstruct=s["reconstruct"],
                          clean=s["clean"], memo=s["memo"], workers=workers)
    t2, c2 = time.perf_counter(), _cpu_seconds()
    record = {"video": str(video), "settings": settings, "observe": observed,
              "meshes": meshed,
              "minutes": {"observe": round((t1 - t0) / 60, 2), "meshes": round((t2 - t1) / 60, 2),
                          "total": round((t2 - t0) / 60, 2)},
              "cpu_minutes": {"observe": round((c1 - c0) / 60, 2),
                              "meshes": round((c2 - c1) / 60, 2),
                              "total": round((c2 - c0) / 60, 2)},
              "workers": workers}
    write_json(record_path, record)
    return {**record, "reused": False}


def _meshed(root: Path) -> bool:
    """Every fitted frame of the subject folder has its coloured mesh."""
    try:
        fitted = read_fit_index(root / FIT)["fitted"]
    except FileNotFoundError:
        return False
    return bool(fitted) and all((root / COLOURED / f / MESH_PLY).is_file() for f in fitted)


# ---------------------------------------------------------------- the bench


def _round(value, digits: int = 4):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return round(float(value), digits)


def _mean(rows: list[dict], key: str, digits: int = 4) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None and math.isfinite(r[key])]
    return _round(np.mean(values), digits) if values else None


def find_videos(folder: Path, names: list[str] | None = None) -> list[Path]:
    """The videos of ``folder`` (sorted), or those among them named by file name or stem."""
    videos = sorted(p for p in folder.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES)
    if names:
        wanted = set(names)
        videos = [p for p in videos if p.name in wanted or p.stem in wanted]
        missing = wanted - {p.name for p in videos} - {p.stem for p in videos}
        if missing:
            raise ValueError(f"no video {sorted(missing)} in {folder}")
    return videos


def run(frames: int = DEFAULT_FRAMES, out_dir: str | Path = DEFAULT_OUT,
        shared: str | Path | None = None, videos: list[str] | None = None, workers: int = 2,
        rerun_chain: bool = False, avatar: list[str] | dict | None = None, *,
        settings=None) -> dict:
    """Run the bench (see the module docstring); returns the JSON dict.

    Args:
        frames: frames per video (at most), spread over it.
        out_dir: the subject folders, training folders and pictures.
        shared: the shared data folder (default :func:`icon.paths.shared_dir`).
        videos: file names or stems of the videos to use (default: all of them).
        workers: processes of the meshes job.
        rerun_chain: run the chain again even where ``out_dir`` has it for these settings.
        avatar: ``["KEY=VALUE", ...]`` (or a dict) of
            :class:`~icon.avatar.train.AvatarSettings` fields replacing the defaults (the
            ``--avatar`` option); an unknown key is a ValueError.
        settings: the avatar's :class:`~icon.avatar.train.AvatarSettings` (default: the
            defaults, as the workflow's); for quick checks only.
    """
    if avatar:
        from icon.avatar.train import AvatarSettings  # lazy: torch-heavy, as below

        base = dataclasses.asdict(settings or AvatarSettings())
        settings = settings_of(AvatarSettings, {**base, **fit_overrides(avatar, "--avatar")},
                               "avatar")
    folder = (Path(shared) if shared is not None else shared_dir()) / VIDEOS_SUBDIR
    found = find_videos(folder, videos) if folder.is_dir() else []
    if not found:
        reason = (f"no videos in {folder} (set $ICON_SHARED_DIR or --shared to the shared "
                  "data folder): real-video avatar bench skipped")
        print(reason, file=sys.stderr, flush=True)
        return {"bench": "avatar_real", "skipped": True, "reason": reason}
    # lazy: the body model (and through the avatar, open3d), which the skip path does without
    from icon.body import load_body_model

    body = load_body_model("anny")
    out_dir = Path(out_dir)
    per_video = {}
    for video in found:
        log.info("%s: chain, avatar, held-out frames", video.name)
        per_video[video.stem] = _video(body, video, out_dir / video.stem, frames, workers,
                                       rerun_chain, settings)
    rows = list(per_video.values())
    result: dict = {"bench": "avatar_real", "skipped": False, "videos": list(per_video),
                    "frames_requested": frames, "out_dir": str(out_dir),
                    "avatar_overrides": fit_overrides(avatar, "--avatar")}
    for key in SCORES:
        result[key] = _mean(rows, key)
    for key in ("train_minutes", "train_cpu_minutes", "chain_minutes", "eval_minutes"):
        result[key] = _mean(rows, key, 2)
    result["frames"] = sum(r["frames"] for r in rows)
    result["threads"] = torch.get_num_threads()
    result["targets"] = {"heldout_iou": f">= {TARGETS['heldout_iou']} and > nearest_frame_iou",
                         "train_minutes": f"<= {TARGETS['train_minutes']} per video"}
    result["targets_met"] = {
        "heldout_iou": all(r["heldout_iou"] >= TARGETS["heldout_iou"]
                           and r["heldout_iou"] > r["nearest_frame_iou"] for r in rows),
        "train_minutes": all(r["train_minutes"] <= TARGETS["train_minutes"] for r in rows)}
    result["per_video"] = per_video
    return result


def _video(body, video: Path, root: Path, frames: int, workers: int, rerun: bool,
           settings) -> dict:
    # lazy: the avatar's modules (open3d, the training), which the skip path does without
    from icon.avatar.animate import pose_avatar
    from icon.avatar.canonical import carry_to_shape, repose_with_body_weights
    from icon.avatar.train import AvatarSettings, silhouettes_from_masks, train_avatar
    from icon.render.raycast import render_normal_maps
    from icon.stages.avatar import AvatarStageSettings, read_avatar_frames, read_coloured_mesh
    from icon.stages.frames import read_frames_index
    from icon.stages.hps import read_fit_params

    chain = run_chain(video, root, frames, workers=workers, rerun=rerun)
    fitted = read_fit_index(root / FIT)["fitted"]
    train_pos, held_pos = split_frames(fitted)
    if not held_pos:
        raise ValueError(f"{video}: {len(fitted)} fitted frame(s), too few to hold any out")
    mesh_paths = [root / COLOURED / f / MESH_PLY for f in fitted]
    body_paths = [root / REFINE / f / REFINED_BODY for f in fitted]
    own = [read_fit_params(p, body) for p in body_paths]  # each frame's own refined body
    train = read_avatar_frames([mesh_paths[i] for i in train_pos],
                               [body_paths[i] for i in train_pos], body)

    train_dir = root / "avatar_train"
    shutil.rmtree(train_dir, ignore_errors=True)  # trained afresh: the minutes are measured
    t0, c0 = time.perf_counter(), time.process_time()
    silhouettes = silhouettes_from_masks(
        train.cameras, [read_crop(root / SEGMENT / f"{fitted[i]}.png")[1] for i in train_pos])
    avatar = train_avatar(train.meshes, train.params, train.visibility, train_dir,
                          settings or AvatarSettings(), body=body, silhouettes=silhouettes)
    t1, c1 = time.perf_counter(), time.process_time()

    times = [float(f) for f in fitted]  # frame ids are source indices
    poses = np.stack([p.body_pose[0].reshape(-1).cpu().numpy() for p, _ in own])
    resolution = AvatarStageSettings().resolution
    rows, picture = [], []
    shown = set(np.linspace(0, len(held_pos) - 1, min(PICTURE_FRAMES, len(held_pos)))
                .round().astype(int).tolist())
    for k, h in enumerate(held_pos):
        frame = fitted[h]
        params, camera = own[h]
        rgb, person = read_crop(root / SEGMENT / f"{frame}.png")
        pred_front, _ = decode_normals(read_image(root / REFINE / frame / NORMAL_FRONT))
        pred_back, _ = decode_normals(read_image(root / REFINE / frame / NORMAL_BACK))
        posed = pose_avatar(avatar, body, params, resolution)
        posed_v = carry_to_shape(body, posed.vertices, dataclasses.replace(
            params, shape=avatar.body_shape.to(params.shape.dtype)), params.shape)
        a_front, a_back = render_normal_maps(posed_v, posed.faces, camera)
        j = nearest_frame(h, train_pos, times, poses)
        src_v, src_f, _ = read_coloured_mesh(mesh_paths[j])  # as reconstructed, own shape
        reposed = repose_with_body_weights(body, src_v, own[j][0], params)[0]
        reposed = carry_to_shape(body, reposed, dataclasses.replace(params, shape=own[j][0].shape),
                                 params.shape)
        b_front, b_back = render_normal_maps(reposed, src_f, camera)
        ours = score_render(a_front, a_back, person, pred_front, pred_back)
        base = score_render(b_front, b_back, person, pred_front, pred_back)
        with torch.no_grad():  # the hands and what they hold (a ball) left out of both
            wrists = body.keypoints(body(params), "coco17")[0, WRISTS].cpu().numpy()
        keep = outside_discs(person.shape, camera.to_pixels(wrists),
                             HANDS_RADIUS_PX * person.shape[0] / 512)
        rows.append({"frame": frame, "nearest": fitted[j],
                     "heldout_iou": _round(ours["iou"]),
                     "nearest_frame_iou": _round(base["iou"]),
                     "heldout_normal_deg": _round(ours["normal_deg"], 2),
                     "nearest_frame_normal_deg": _round(base["normal_deg"], 2),
                     "heldout_normal_back_deg": _round(ours["normal_back_deg"], 2),
                     "nearest_frame_normal_back_deg": _round(base["normal_back_deg"], 2),
                     "heldout_iou_no_hands": _round(mask_iou(a_front.mask & keep,
                                                                   person & keep)),
                     "nearest_frame_iou_no_hands": _round(mask_iou(b_front.mask & keep,
                                                                         person & keep))})
        if k in shown:
            picture.append(([rgb, mask_picture(person, a_front.mask), a_front.normal_rgb(),
                             mask_picture(person, b_front.mask), b_front.normal_rgb(),
                             encode_normals(pred_front, person)],
                            [f"frame {frame}", "avatar vs mask", "avatar normals",
                             f"nearest {fitted[j]} vs mask", "nearest normals",
                             "predicted normals"]))
    contact_sheet([t for tiles, _ in picture for t in tiles], root / "heldout.png", columns=6,
                  tile_height=320, labels=[t for _, labels in picture for t in labels])
    t2 = time.perf_counter()
    decoded = len(read_frames_index(root / "frames")["frames"])
    out = {"video": video.name, "stride": chain["settings"]["frames"]["stride"],
           "frames_decoded": decoded, "frames": len(fitted), "train_frames": len(train_pos),
           "heldout_frames": len(held_pos)}
    for key in SCORES:
        out[key] = _mean(rows, key, 4 if "iou" in key else 2)
    out.update(train_minutes=round((t1 - t0) / 60, 2), train_cpu_minutes=round((c1 - c0) / 60, 2),
               chain_minutes=chain["minutes"]["total"],
               chain_cpu_minutes=chain["cpu_minutes"]["total"], chain_reused=chain["reused"],
               eval_minutes=round((t2 - t1) / 60, 2),
               canonical_kept=_round(np.mean(avatar.meta.get("kept", [float("nan")]))),
               picture=str(root / "heldout.png"), per_frame=rows)
    return out
