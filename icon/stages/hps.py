"""Stages ``landmarks`` and ``fit_body``: the body under the clothes, per kept frame.

``landmarks`` runs MediaPipe Pose on every crop the segment stage kept and writes one JSON
per subject (:func:`detect_subject_landmarks`). ``fit_body`` fits the body model to those
landmarks and the crops' person masks (:func:`fit_subject`, core in :mod:`icon.hps.fit`).

Frames and units: body parameters and meshes are in the body frame (metres, Z up, the body
faces -Y, the subject's left is +X); the camera maps the body frame to the NDC frame of the
crop, ``p_ndc = camera_scale * camera_rotation @ p_body + camera_translation`` (see
:mod:`icon.render.camera`); 2D points are crop pixels in the convention of
:mod:`icon.segment` (x right, y down; pixel (u, v) covers [u, u+1) x [v, v+1)).

Output folder of ``fit_body`` (written atomically)::

    out_dir/
      000012.npz          per fitted frame, arrays (B = 1 squeezed):
                            shape (S,) float32, phenotypes (names in shape.json)
                            global_orient (3,) float32, axis-angle, radians
                            body_pose (J, 3) float32, axis-angle per joint, radians
                            transl (3,) float32, metres, body frame
                            camera_rotation (3, 3) float64, body -> camera
                            camera_scale () float64, NDC units per metre
                            camera_translation (3,) float64, NDC
                            image_size () int64, crop side in pixels
                            keypoints_coco17 (17, 3) float32, fitted body, body frame, metres
                            keypoints_px (33, 2) float64, fitted body's MediaPipe-33
                                keypoints projected into the crop, pixels
      000012.json         the same as lists, plus frame, source ("fit" or "user"), losses
                          and median_keypoint_error_px
      000012.ply          the fitted body mesh, body frame, metres
      000012_overlay.png  the fitted body's normal map over the crop, with the detected
                          landmarks (dots) and the fitted keypoints (crosses)
      shape.json          shape_names, joint_names, the subject's shape
      index.json          see :func:`fit_subject`

Heavy imports (torch, which the body, camera and landmark modules import; OpenCV, trimesh)
happen inside the functions, so that the workflow can import this module (for the packaged
lifter and the check of ``params_dir``) when the Snakefile is parsed, at no cost.
"""

from __future__ import annotations

import contextlib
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
from icon.errors import UserError
from icon.hps.observe import REASON_NO_LANDMARKS, settings_of
from icon.io import atomic_directory, read_image, read_json, write_image, write_json
from icon.stages.segment import SegmentError, read_segment_index

if TYPE_CHECKING:
    from icon.body.model import BodyModel, BodyParams
    from icon.hps.fit import FitResult
    from icon.hps.landmarks import Landmarks
    from icon.render.camera import OrthoCamera

log = logging.getLogger(__name__)

#: The packaged landmark lifter (icon.weights).
PACKAGED_LIFTER = weights.LIFTER
#: Name of the per-subject index inside a fit folder.
FIT_INDEX = "index.json"
#: Name of the per-subject shape file inside a fit folder.
SHAPE_FILE = "shape.json"
#: Suffix of the per-frame overlay picture.
OVERLAY_SUFFIX = "_overlay.png"
#: Weight of the body's normal map over the crop's RGB in the overlay.
OVERLAY_ALPHA = 0.6
#: Per-frame parameter arrays (the ones a user file must hold) and their per-frame
#: shapes; "S" and "J" are the body model's shape and joint counts.
PARAM_SHAPES: dict[str, tuple[int | str, ...]] = {
    "shape": ("S",),
    "global_orient": (3,),
    "body_pose": ("J", 3),
    "transl": (3,),
    "camera_rotation": (3, 3),
    "camera_scale": (),
    "camera_translation": (3,),
    "image_size": (),
}
#: Arrays derived from the parameters (written, ignored when reading user files).
DERIVED_SHAPES: dict[str, tuple[int, ...]] = {"keypoints_coco17": (17, 3),
                                              "keypoints_px": (33, 2)}
#: How far a user's camera_rotation may be from a rotation (max |R^T R - I|, |det - 1|).
ROTATION_TOLERANCE = 1e-3
#: Landmarks with at least this visibility count in the keypoint error and are drawn filled.
VISIBLE = 0.5
SOURCE_FIT, SOURCE_USER = "fit", "user"
REASON_DIVERGED = "the fit diverged"

#: overlay markers: RGB by body side, outline, sizes in pixels at a 512 px crop
LEFT_COLOR, RIGHT_COLOR, CENTRE_COLOR = (60, 220, 60), (255, 150, 0), (255, 255, 255)
OUTLINE_COLOR, DOT_OUTLINE_COLOR = (0, 0, 0), (255, 255, 255)
DOT_RADIUS_PX, CROSS_HALF_PX = 3, 6
#: sub-pixel precision of OpenCV drawing (coordinates are multiplied by 2**DRAW_SHIFT)
DRAW_SHIFT = 4
OVERLAY_LEGEND = "dots: MediaPipe  crosses: fitted body  green: left  orange: right"


class FitError(UserError):
    """No frame of a subject could be fitted (no landmarks anywhere, or every fit diverged)."""


class ParamsFileError(UserError):
    """A user-supplied parameter file is unreadable or has the wrong keys or shapes."""


# ---------------------------------------------------------------- stage landmarks


def detect_subject_landmarks(segment_dir: str | os.PathLike,
                             out_json: str | os.PathLike) -> dict[str, Any]:
    """MediaPipe Pose's landmarks of every crop the segment stage kept.

    One MediaPipe Pose (still images, complexity 1) serves all frames; it sees the crop's
    RGB (the alpha is not applied). A frame without landmarks is recorded with its reason;
    a subject with none is not an error here (the fit stage reports it).

    Args:
        segment_dir: output folder of :func:`icon.stages.segment.segment_frames`.
        out_json: the JSON to write (atomically).

    Returns:
        What was written: ``size`` (crop side, px), ``pixel_convention``, ``world_frame``,
        ``names`` (the 33 landmark names), ``n_frames``, ``n_detected``, and ``frames``:
        per kept frame ``{frame, ok, reason (None if ok), landmarks}`` with ``landmarks``
        as :meth:`Landmarks.as_dict` (2D in crop pixels) or None.
    """
    # lazy: torch, not at Snakefile parse time (see the module docstring)
    from icon.body.keypoints import MEDIAPIPE33
    from icon.hps import landmarks as lm

    segment_dir = Path(segment_dir)
    index = read_segment_index(segment_dir)
    records: list[dict[str, Any]] = []
    started = time.perf_counter()
    with lm.create_pose() as pose:
        for frame in index["kept"]:
            rgb = _read_crop(segment_dir, frame)[..., :3]
            found = lm.detect_landmarks(rgb, pose)
            if found is None:
                log.info("frame %s: %s", frame, REASON_NO_LANDMARKS)
            records.append({"frame": frame, "ok": found is not None,
                            "reason": None if found is not None else REASON_NO_LANDMARKS,
                            "landmarks": None if found is None else found.as_dict()})
    result = {
        "size": int(index["size"]),
        "pixel_convention": lm.PIXEL_CONVENTION,
        "world_frame": lm.WORLD_FRAME,
        "names": list(MEDIAPIPE33),
        "n_frames": len(records),
        "n_detected": sum(r["ok"] for r in records),
        "frames": records,
    }
    write_json(out_json, result)
    log.info("%s: landmarks in %d of %d kept frames (%.3f s per frame)", segment_dir,
             result["n_detected"], len(records),
             (time.perf_counter() - started) / max(len(records), 1))
    return result


def read_landmarks(path: str | os.PathLike) -> tuple[int, dict[str, Landmarks | None]]:
    """Read a file written by :func:`detect_subject_landmarks`.

    Returns:
        ``(size, {frame: Landmarks or None})`` in the file's frame order.
    """
    from icon.hps.landmarks import Landmarks  # lazy: torch, not at Snakefile parse time

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no landmarks file; run the landmarks stage")
    data = read_json(path)
    try:
        size, frames = int(data["size"]), data["frames"]
        out = {r["frame"]: (None if r["landmarks"] is None else
                            Landmarks.from_dict(r["landmarks"],
                                                where=f"{path}, frame {r['frame']}"))
               for r in frames}
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a landmarks file ({exc!r} missing or malformed); "
                         "rerun the landmarks stage") from None
    return size, out


# ---------------------------------------------------------------- stage fit_body


def fit_subject(
    segment_dir: str | os.PathLike,
    landmarks_json: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    video: bool | None = None,
    params_dir: str | os.PathLike | None = None,
    settings: Mapping[str, Any] | None = None,
    body: BodyModel | None = None,
) -> dict[str, Any]:
    """Fit the body to every kept frame of a subject and write the fit folder.

    Frames with landmarks are fitted together by :func:`icon.hps.fit.fit_frames` (crop
    pixels, person mask = crop alpha > 127). A frame whose ``{params_dir}/{frame}.json``
    (or, without it, ``.npz``) exists takes the user's parameters instead (the same keys
    as this stage's per-frame outputs; see :data:`PARAM_SHAPES`; the derived keypoints
    are recomputed) and is not fitted. Frames without landmarks, or whose fit diverged,
    are recorded with the reason and left out of ``fitted``.

    Args:
        segment_dir: output folder of the segment stage (crops and their index).
        landmarks_json: output of :func:`detect_subject_landmarks` for the same folder.
        out_dir: the folder to create (replaced if it exists; written atomically).
        video: one shared shape and temporal smoothness over the frames. None: True when
            more than one frame is to be fitted.
        params_dir: optional folder of user parameters, one file per frame id. A user
            camera may have any ``image_size``: NDC does not depend on it, so it is
            rendered at the crop size.
        settings: fields of :class:`icon.hps.fit.FitSettings` (the workflow's ``hps``
            config section, without ``video`` and ``params_dir``).
        body: the body model (default: ``load_body_model("anny")``).

    Returns:
        The index written to ``index.json``: ``size``, ``video``, ``settings``,
        ``params_dir``, ``frames`` (per kept frame ``{frame, ok, reason, source,
        median_keypoint_error_px}``; ``source`` is "fit", "user" or None), ``fitted``
        (ids of frames with outputs), ``n_frames``, ``n_fitted``.

    Raises:
        FitError: no frame has landmarks or user parameters, or every fit diverged; no
            output folder is written.
        ParamsFileError: a user parameter file is unreadable or malformed (names it).
        ValueError: the inputs disagree (rerun the earlier stages) or a setting is unknown.
    """
    # lazy: torch, not at Snakefile parse time (see the module docstring)
    from icon.hps import fit as fit_core
    from icon.hps.landmarks import mask_from_alpha, observation_from

    segment_dir = Path(segment_dir)
    index = read_segment_index(segment_dir)
    size, landmarks = read_landmarks(landmarks_json)
    if size != int(index["size"]) or list(landmarks) != list(index["kept"]):
        raise ValueError(f"{landmarks_json} does not match {segment_dir} (crop size or kept "
                         "frames differ); rerun the landmarks stage")
    core_settings = settings_of(fit_core.FitSettings, settings)
    if params_dir is not None and not Path(params_dir).is_dir():
        raise FileNotFoundError(f"params_dir {params_dir} is not a folder")
    if body is None:
        from icon.body import load_body_model  # lazy: torch, not at Snakefile parse time

        body = load_body_model("anny")

    records = {f: {"frame": f, "ok": False, "reason": REASON_NO_LANDMARKS, "source": None,
                   "median_keypoint_error_px": None} for f in landmarks}
    chosen: dict[str, tuple[BodyParams, OrthoCamera, dict[str, Any] | None]] = {}
    to_fit: list[str] = []
    for frame, marks in landmarks.items():
        user_file = _user_params_file(params_dir, frame)
        if user_file is not None:
            params, camera = read_fit_params(user_file, body, image_size=size)
            chosen[frame] = (params, camera, None)
            records[frame].update(ok=True, reason=None, source=SOURCE_USER)
            log.info("frame %s: user parameters from %s", frame, user_file)
        elif marks is not None:
            to_fit.append(frame)
    if not to_fit and not chosen:
        raise FitError(_no_frame_message(segment_dir, len(landmarks)))

    video = len(to_fit) > 1 if video is None else bool(video)
    if to_fit:
        observations = [observation_from(landmarks[f],
                                         mask_from_alpha(_read_crop(segment_dir, f)[..., 3]))
                        for f in to_fit]
        started = time.perf_counter()
        results = fit_core.fit_frames(body, observations, video=video, settings=core_settings)
        log.info("%s: fitted %d frames (video=%s) in %.1f s", segment_dir, len(to_fit), video,
                 time.perf_counter() - started)
        if len(results) != len(to_fit):
            raise RuntimeError(f"fit_frames returned {len(results)} results for "
                               f"{len(to_fit)} observations")
        for frame, res in zip(to_fit, results, strict=True):
            _take_result(frame, res, records[frame], chosen)
    if not chosen:
        reasons = "; ".join(f"{f}: {records[f]['reason']}" for f in to_fit)
        raise FitError(f"subject folder {segment_dir.parent} ({segment_dir}): no frame could "
                       f"be fitted, every fit diverged ({reasons})")

    fitted = [f for f in landmarks if f in chosen]
    result = {
        "size": size,
        "video": video,
        "settings": dataclasses.asdict(core_settings),
        "params_dir": None if params_dir is None else str(params_dir),
        "n_frames": len(records),
        "n_fitted": len(fitted),
        "frames": list(records.values()),
        "fitted": fitted,
    }
    with atomic_directory(out_dir) as tmp:
        shapes: dict[str, list[float]] = {}
        for frame in fitted:
            params, camera, losses = chosen[frame]
            rgba = _read_crop(segment_dir, frame)
            arrays, mesh = _frame_outputs(body, params, camera)
            marks = landmarks[frame]
            if marks is not None:  # the reading the fit kept (two where they contradict)
                marks = marks.reading((losses or {}).get("landmarks_2d"))
            error = _median_error(arrays["keypoints_px"], marks)
            records[frame]["median_keypoint_error_px"] = error
            np.savez(tmp / f"{frame}.npz", **arrays)
            write_json(tmp / f"{frame}.json", {
                "frame": frame, "source": records[frame]["source"], "losses": losses,
                "median_keypoint_error_px": error,
                **{k: v.tolist() for k, v in arrays.items()}})
            _export_ply(tmp / f"{frame}.ply", *mesh)
            write_image(tmp / f"{frame}{OVERLAY_SUFFIX}",
                        fit_overlay(rgba[..., :3], *mesh, camera, marks,
                                    arrays["keypoints_px"]))
            shapes[frame] = arrays["shape"].tolist()
        write_json(tmp / SHAPE_FILE, _shape_summary(body, shapes, video))
        write_json(tmp / FIT_INDEX, result)
    failed = [r for r in records.values() if not r["ok"]]
    log.info("%s: %d of %d frames fitted%s", segment_dir, len(fitted), len(records),
             "".join(f"; {r['frame']}: {r['reason']}" for r in failed))
    return result


def write_failed_fit(out_dir: str | os.PathLike, message: str) -> dict[str, Any]:
    """The fit folder of a subject none of whose frames could be fitted: ``index.json``
    with no fitted frame and the reason (``error``: the :class:`FitError` message), so
    that the workflow keeps the stages before the fit (their sheets show why) and the
    stage after it reports the error."""
    index = {"n_frames": 0, "n_fitted": 0, "frames": [], "fitted": [], "error": message}
    with atomic_directory(out_dir) as tmp:
        write_json(tmp / FIT_INDEX, index)
    return index


def read_fit_index(fit_dir: str | os.PathLike) -> dict[str, Any]:
    """Read ``index.json`` of a folder written by :func:`fit_subject`."""
    path = Path(fit_dir) / FIT_INDEX
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {fit_dir} is not an output of the "
                                "fit_body stage")
    return read_json(path)


def read_fit_params(path: str | os.PathLike, body: BodyModel, *,
                    image_size: int | None = None) -> tuple[BodyParams, OrthoCamera]:
    """Body parameters (B = 1) and camera of one frame from a ``.json`` or ``.npz`` file
    with the keys of :data:`PARAM_SHAPES` (a fit output or a user's file).

    Args:
        path: the file.
        body: the body model (its shape and joint counts are checked).
        image_size: render the camera at this crop size (default: the file's).

    Raises:
        ParamsFileError: naming the file and the offending key.
    """
    # lazy: torch, not at Snakefile parse time (see the module docstring)
    from icon.body.model import BodyParams
    from icon.render.camera import OrthoCamera

    path = Path(path)
    checked = _checked_param_arrays(path, {"S": body.num_shape, "J": body.num_joints})
    rotation = checked["camera_rotation"]
    if (np.abs(rotation.T @ rotation - np.eye(3)).max() > ROTATION_TOLERANCE
            or abs(np.linalg.det(rotation) - 1.0) > ROTATION_TOLERANCE):
        raise ParamsFileError(f"{path}: 'camera_rotation' is not a rotation matrix")
    if checked["camera_scale"] <= 0:
        raise ParamsFileError(f"{path}: 'camera_scale' must be > 0")
    size = float(checked["image_size"])
    if size < 1 or size != int(size):
        raise ParamsFileError(f"{path}: 'image_size' must be a positive integer")
    lower, upper = (b[body.param_slices()["shape"]].cpu().numpy() for b in body.bounds())
    if np.any(checked["shape"] < lower) or np.any(checked["shape"] > upper):
        raise ParamsFileError(f"{path}: 'shape' must lie in [{lower.min()}, {upper.max()}] "
                              f"({', '.join(body.shape_names)})")
    params = BodyParams.from_numpy({k: checked[k][None] for k in
                                    ("shape", "global_orient", "body_pose", "transl")},
                                   dtype=body.dtype, device=body.device)
    camera = OrthoCamera(rotation=rotation, scale=float(checked["camera_scale"]),
                         translation=checked["camera_translation"],
                         image_size=int(size) if image_size is None else int(image_size))
    return params, camera


def fit_overlay(rgb: np.ndarray, vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera,
                landmarks: Landmarks | None, fitted_px: np.ndarray) -> np.ndarray:
    """The fitted body over its crop, to judge the alignment by eye.

    The body's front normal map (ray-cast) is blended over the crop's RGB with weight
    :data:`OVERLAY_ALPHA`; the fitted body's keypoints are crosses (black outline) and the
    detected landmarks dots drawn over them (white outline; filled if visibility >=
    :data:`VISIBLE`, rings otherwise), both coloured by side (subject's left
    :data:`LEFT_COLOR`, right :data:`RIGHT_COLOR`): a dot in the middle of its cross is a
    good fit.

    Args:
        rgb: (size, size, 3) uint8 crop.
        vertices: (V, 3) body mesh, body frame, metres; faces: (F, 3) int.
        camera: body frame -> NDC of the crop (``image_size`` may differ from size).
        landmarks: detected on the crop (crop pixels), or None.
        fitted_px: (33, 2) the fitted body's MediaPipe-33 keypoints, crop pixels.

    Returns:
        (size, size, 3) uint8 RGB.
    """
    # lazy: OpenCV and torch, not at Snakefile parse time (see the module docstring)
    import cv2

    from icon.body.keypoints import MEDIAPIPE33
    from icon.render.raycast import RayCaster

    size = rgb.shape[0]
    camera = dataclasses.replace(camera, image_size=size)
    maps = RayCaster(vertices, faces, size=size).render("front", camera)
    out = rgb.astype(np.float32)
    blend = OVERLAY_ALPHA * maps.normal_rgb() + (1.0 - OVERLAY_ALPHA) * out
    out = np.where(maps.mask[..., None], blend, out)
    out = np.ascontiguousarray(np.clip(np.rint(out), 0, 255).astype(np.uint8))
    scale = size / 512.0
    radius = max(1, round(DOT_RADIUS_PX * scale))
    half = max(2, round(CROSS_HALF_PX * scale))
    one = 1 << DRAW_SHIFT

    def at(p: np.ndarray) -> tuple[int, int]:
        # continuous pixel coordinates -> OpenCV's (pixel centres at integers), fixed point
        return (round((float(p[0]) - 0.5) * one), round((float(p[1]) - 0.5) * one))

    for i, name in enumerate(MEDIAPIPE33):
        if np.all(np.isfinite(fitted_px[i])):
            x, y = at(fitted_px[i])
            d = half * one
            for thickness, col in ((3, OUTLINE_COLOR), (1, _side_color(name))):
                cv2.line(out, (x - d, y - d), (x + d, y + d), col, thickness, cv2.LINE_AA,
                         DRAW_SHIFT)
                cv2.line(out, (x - d, y + d), (x + d, y - d), col, thickness, cv2.LINE_AA,
                         DRAW_SHIFT)
    for i, name in enumerate(MEDIAPIPE33):
        if landmarks is not None and np.all(np.isfinite(landmarks.keypoints_px[i])):
            filled = landmarks.visibility[i] >= VISIBLE
            c = at(landmarks.keypoints_px[i])
            cv2.circle(out, c, (radius + 1) * one, DOT_OUTLINE_COLOR, -1 if filled else 2,
                       cv2.LINE_AA, DRAW_SHIFT)
            cv2.circle(out, c, radius * one, _side_color(name), -1 if filled else 1,
                       cv2.LINE_AA, DRAW_SHIFT)
    text_scale = 0.35 * scale
    org = (4, size - 6)
    for col, thickness in ((OUTLINE_COLOR, 3), (CENTRE_COLOR, 1)):
        cv2.putText(out, OVERLAY_LEGEND, org, cv2.FONT_HERSHEY_SIMPLEX, text_scale, col,
                    thickness, cv2.LINE_AA)
    return out


# ---------------------------------------------------------------- helpers


def _read_crop(segment_dir: Path, frame: str) -> np.ndarray:
    """(size, size, 4) uint8 RGBA crop of a kept frame."""
    path = segment_dir / f"{frame}.png"
    try:
        rgba = read_image(path, keep_alpha=True)
    except (FileNotFoundError, ValueError) as exc:
        raise SegmentError(f"{exc}; rerun the segment stage") from exc
    return rgba


def _checked_param_arrays(path: Path, dims: Mapping[str, int] | None) -> dict[str, np.ndarray]:
    """The :data:`PARAM_SHAPES` arrays of a parameter file, keys, numbers and shapes
    checked; ``dims`` (``S``, ``J``) None checks the body-independent dimensions only."""
    arrays = _load_param_arrays(path)
    checked: dict[str, np.ndarray] = {}
    for key, spec in PARAM_SHAPES.items():
        if key not in arrays:
            raise ParamsFileError(f"{path}: missing key {key!r} (a parameter file needs "
                                  f"{', '.join(PARAM_SHAPES)})")
        try:
            value = np.asarray(arrays[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise ParamsFileError(f"{path}: {key!r} is not an array of numbers") from None
        if not np.all(np.isfinite(value)):
            raise ParamsFileError(f"{path}: {key!r} holds non-finite values")
        if dims is None:
            if value.ndim not in (len(spec), len(spec) + 1):
                raise ParamsFileError(f"{path}: {key!r} has shape {value.shape}, expected "
                                      f"{len(spec)} dimensions")
            checked[key] = value
            continue
        expected = tuple(dims.get(d, d) if isinstance(d, str) else d for d in spec)
        if value.shape != expected and value.shape != (1, *expected):  # B = 1 allowed
            raise ParamsFileError(f"{path}: {key!r} has shape {value.shape}, expected "
                                  f"{expected}")
        checked[key] = value.reshape(expected)
    return checked


def check_params_dir(folder: str | os.PathLike) -> None:
    """Check every parameter file of a subject's ``hps.params_dir`` folder (keys, numbers,
    dimensions; the body-dependent sizes are checked when the fit reads them), so that a
    bad file stops the workflow before any job runs (and before Snakemake removes the
    outputs of a fit it would redo).

    Raises:
        ParamsFileError: naming the file and the offending key.
    """
    for path in sorted(Path(folder).iterdir()):
        if path.suffix in (".json", ".npz") and not path.name.startswith("."):
            _checked_param_arrays(path, None)


def _user_params_file(params_dir: str | os.PathLike | None, frame: str) -> Path | None:
    """The user's parameter file of ``frame``: ``{frame}.json``, else ``{frame}.npz``."""
    if params_dir is None:
        return None
    for ext in (".json", ".npz"):
        path = Path(params_dir) / f"{frame}{ext}"
        if path.is_file():
            return path
    return None


def _load_param_arrays(path: Path) -> Mapping[str, Any]:
    if path.suffix == ".json":
        try:
            data = read_json(path)
        except (OSError, ValueError) as exc:
            raise ParamsFileError(f"{path}: cannot read parameters ({exc})") from None
        if not isinstance(data, dict):
            raise ParamsFileError(f"{path}: expected a JSON object of parameter arrays")
        return data
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except (OSError, ValueError) as exc:
            raise ParamsFileError(f"{path}: not a readable .npz file ({exc})") from None
    raise ParamsFileError(f"{path}: parameter files are .json or .npz")


def _no_frame_message(segment_dir: Path, n_kept: int) -> str:
    where = f"subject folder {segment_dir.parent} ({segment_dir})"
    if n_kept == 0:
        reasons: list[str] = []
        with contextlib.suppress(OSError, ValueError, KeyError):
            reasons = sorted({f["reason"] for f in read_segment_index(segment_dir)["frames"]
                              if f.get("reason")})
        why = f": {'; '.join(reasons)}" if reasons else " (no person found in any frame)"
        return (f"{where}: no frame to fit: the segment stage kept no frame{why}; see "
                f"{segment_dir.parent / 'segment_sheet.png'}")
    return (f"{where}: no frame to fit: MediaPipe found no landmarks in any of its "
            f"{n_kept} kept frames (and no user parameters were given for them)")


def _take_result(frame: str, res: FitResult, record: dict[str, Any],
                 chosen: dict[str, tuple[BodyParams, OrthoCamera, dict[str, Any] | None]]
                 ) -> None:
    losses = {k: (float(v) if isinstance(v, int | float | np.floating) and
                  not isinstance(v, bool) else v) for k, v in res.losses.items()}
    if not res.ok:
        record.update(ok=False, reason=res.reason or REASON_DIVERGED, source=SOURCE_FIT)
        log.warning("frame %s: %s", frame, record["reason"])
        return
    record.update(ok=True, reason=None, source=SOURCE_FIT)
    chosen[frame] = (res.params, res.camera, losses)


def _frame_outputs(body: BodyModel, params: BodyParams, camera: OrthoCamera
                   ) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The per-frame arrays (see the module docstring) and the mesh (vertices, faces)."""
    import torch  # lazy: not at Snakefile parse time (see the module docstring)

    with torch.no_grad():
        out = body(params)
        coco = body.keypoints(out, "coco17")[0].cpu().numpy()
        mp33 = body.keypoints(out, "mediapipe33")[0].cpu().numpy().astype(np.float64)
    arrays = {k: v[0] for k, v in params.as_numpy().items()}
    arrays.update(
        camera_rotation=np.asarray(camera.rotation, dtype=np.float64),
        camera_scale=np.float64(camera.scale),
        camera_translation=np.asarray(camera.translation, dtype=np.float64),
        image_size=np.int64(camera.image_size),
        keypoints_coco17=coco,
        keypoints_px=camera.to_pixels(mp33),
    )
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    vertices = out.vertices[0].cpu().numpy().astype(np.float64)
    return arrays, (vertices, body.faces.cpu().numpy())


def _median_error(fitted_px: np.ndarray, marks: Landmarks | None) -> float | None:
    """Median distance (px) between fitted and detected landmarks of visibility >= VISIBLE."""
    if marks is None:
        return None
    visible = marks.visibility >= VISIBLE
    if not visible.any():
        return None
    err = np.linalg.norm(fitted_px[visible] - marks.keypoints_px[visible], axis=1)
    value = float(np.median(err))
    return value if math.isfinite(value) else None


def _export_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    import trimesh  # lazy: 0.6 s to import, not at Snakefile parse time

    trimesh.Trimesh(vertices=vertices, faces=faces, process=False).export(str(path))


def _shape_summary(body: BodyModel, shapes: Mapping[str, Sequence[float]],
                   video: bool) -> dict[str, Any]:
    """``shape.json``: ``shape_names``, ``joint_names`` (``body_pose`` order), ``video``,
    ``shared`` (every frame has the same shape, as a video fit gives unless user
    parameters differ), ``shape`` (the shared shape, else the mean over the frames) and
    ``frames`` (every fitted frame's own shape)."""
    values = np.asarray(list(shapes.values()), dtype=np.float64)
    return {
        "shape_names": list(body.shape_names),
        "joint_names": list(body.joint_names),
        "video": bool(video),
        "shared": bool(np.all(values == values[0])),
        "shape": values.mean(axis=0).tolist(),
        "frames": dict(shapes),
    }


def _side_color(name: str) -> tuple[int, int, int]:
    if name.startswith("left_") or name.endswith("_left"):
        return LEFT_COLOR
    if name.startswith("right_") or name.endswith("_right"):
        return RIGHT_COLOR
    return CENTRE_COLOR
