"""``python -m icon.bench hps``: body fitting on synthetic clothed renders with known bodies.

For each of the test splits (test-fp: poses like the training families; test-nfp: held-out
families), ``subjects`` subjects are generated and rendered from ``views`` yaw angles at
512^2. Each render is treated as a user's frame: it goes through the pipeline's own
``segment`` and ``landmarks`` stages (:func:`icon.hps.observe.observe_frame`: MediaPipe's
person mask and crop, landmarks on the crop) and the body fit with the workflow's default
settings, on MediaPipe's mask (never the true one), frames fitted independently as one
batch; the 3D landmarks as the workflow's ``hps.lifter`` says (``--lifter packaged``:
the landmark lifter's, ``none``: MediaPipe's). Ground truth is the subject's own body,
seen through the crop's exact camera (:func:`icon.segment.crop_camera`).

Every frame is counted. A frame the segmenter skips, where MediaPipe finds no landmarks or
whose fit fails is a *failure*: it is listed (split, subject, yaw, reason) and lowers
``detect_rate``; it has no joint error, so ``pa_mpjpe_*`` average the fitted frames and
``frames_*`` / ``failures_*`` say how many there were.

``--splits val`` fits the val split instead (figures suffixed ``_val``): the split the
fit's settings are chosen on (``--lifter``, ``--w-bones``, or any setting of the
workflow's ``hps`` section with ``--fit KEY=VALUE``).

Figures (last line, JSON):
- ``pa_mpjpe_mm_fp`` / ``pa_mpjpe_mm_nfp``: mean COCO-17 joint error after a similarity
  (Procrustes) alignment of the fitted joints to the true ones, in the camera frame, mm;
- ``pa_depth_mm_*`` / ``pa_plane_mm_*``: the same aligned residuals split into the camera's
  depth axis (mean absolute) and its image plane (mean length), mm;
- ``pa_v2v_mm_*``: mean vertex error after a similarity alignment of the fitted body's
  vertices to the true body's (same topology), mm: pose AND shape, where the joint error
  does not see a body too fat or too thin;
- ``shape_v2v_mm_*``: the same for the two bodies' shapes alone, both in the rest pose:
  how far the fitted phenotype is from the true one, mm;
- ``lean_deg_*`` / ``lean_abs_deg_*``: the torso's lean towards (+) or away from the
  camera, fitted minus true, signed mean and mean absolute, degrees: the angle, in the
  camera's vertical plane, of the hips-to-shoulders line (COCO-17 midpoints), each body
  through its own camera (no alignment); ``landmarks_lean_deg_*``: the same for the 3D
  landmarks the frames gave the fit (MediaPipe's world landmarks);
- ``torso_yaw_abs_deg_*``: how far the fitted torso is turned about the camera's vertical
  axis from the true one, mean absolute, degrees (:func:`torso_yaw_deg`, no alignment);
  per frame ``torso_yaw_err_deg`` and ``landmarks_torso_yaw_err_deg`` (MediaPipe's world
  landmarks), signed;
- ``reproj_px``: mean 2D distance between the fitted and the true COCO-17 joints in the
  crop, pixels at 512;
- ``mask_iou``: the fitted body's silhouette vs the true person (clothed) mask in the crop;
  ``segment_iou``: MediaPipe's mask (what the fit sees) vs the true mask;
- ``sec_per_frame``: segmentation, landmark detection and fitting, per frame;
- ``detect_rate``: frames fitted / frames (over both splits); ``failures``: the list;
- ``per_frame``: every fitted frame (split, subject, pose family, yaw), its PA-MPJPE and
  where its 3D landmarks came from (``landmarks_3d``: lifted, mediapipe or none), which
  reading of MediaPipe's the fit kept (``landmarks_2d``: direct or mirrored; ``readings``:
  each one's ``1 - IoU`` where there were two, :func:`icon.hps.fit.fit_frames`), and the
  fitted and true phenotypes (``shape``, ``shape_true``: anny's gender, age, muscle,
  weight, height, proportions).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.body.keypoints import COCO17, MEDIAPIPE33
from icon.config import validate_config
from icon.hps.fit import MP_WORLD_TO_CAMERA, fit_frames
from icon.hps.landmarks import create_pose, observation_from
from icon.hps.observe import fit_overrides, observe_frame
from icon.hps.observe import fit_settings as hps_fit_settings
from icon.image import mask_iou
from icon.metrics.align import similarity_align
from icon.render.camera import OrthoCamera
from icon.render.raycast import RayCaster
from icon.segment import create_segmenter, crop_camera, crop_mask
from icon.synth.generate import (
    SynthSettings,
    data_settings,
    subject_views,
    synthetic_data_arguments,
)


def procrustes_align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a`` (N, 3) aligned to ``b`` (N, 3) by the best similarity transform (Umeyama:
    :func:`icon.metrics.align.similarity_align`)."""
    return similarity_align(a, b).apply(a)


_HIPS = [COCO17.index("left_hip"), COCO17.index("right_hip")]
_SHOULDERS = [COCO17.index("left_shoulder"), COCO17.index("right_shoulder")]
_MP_HIPS = [MEDIAPIPE33.index("left_hip"), MEDIAPIPE33.index("right_hip")]
_MP_SHOULDERS = [MEDIAPIPE33.index("left_shoulder"), MEDIAPIPE33.index("right_shoulder")]


def _torso_indices(keypoints: str) -> tuple[list[int], list[int]]:
    """The (left, right) hip and shoulder indices of the keypoint set ``keypoints``."""
    return (_HIPS, _SHOULDERS) if keypoints == "coco17" else (_MP_HIPS, _MP_SHOULDERS)


def torso_lean_deg(points_cam: np.ndarray, keypoints: str = "coco17") -> float:
    """Lean of the torso towards the camera, degrees (0 upright, + the shoulders nearer the
    camera than the hips): the angle of the hips-to-shoulders midpoint line in the camera
    frame's y-z plane (y up, z towards the viewer). ``points_cam``: (K, 3) keypoints of
    the set ``keypoints`` ("coco17" or "mediapipe33") in the camera frame."""
    hips, shoulders = _torso_indices(keypoints)
    up = points_cam[shoulders].mean(0) - points_cam[hips].mean(0)
    return float(np.degrees(np.arctan2(up[2], up[1])))


def torso_yaw_deg(points_cam: np.ndarray, keypoints: str = "coco17") -> float:
    """Which way the torso faces about the camera's vertical axis, degrees (0: towards the
    camera, +90: towards the camera's +x, 180: away): the direction of ``up x across`` in
    the camera frame's x-z plane, where ``up`` is the hips-to-shoulders midpoint line and
    ``across`` the person's right-to-left line, shoulders and hips together. Arguments as
    :func:`torso_lean_deg`."""
    hips, shoulders = _torso_indices(keypoints)
    up = points_cam[shoulders].mean(0) - points_cam[hips].mean(0)
    across = (points_cam[shoulders[0]] - points_cam[shoulders[1]]
              + points_cam[hips[0]] - points_cam[hips[1]])
    facing = np.cross(across, up)
    return float(np.degrees(np.arctan2(facing[0], facing[2])))


def angle_difference_deg(a: float, b: float) -> float:
    """``a - b`` wrapped into [-180, 180)."""
    return float((a - b + 180.0) % 360.0 - 180.0)


def add_arguments(parser) -> None:
    parser.add_argument("--subjects", type=int, default=6, help="subjects per test split")
    parser.add_argument("--views", type=int, default=2, help="yaws per subject")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--splits", nargs="+", default=["test-fp", "test-nfp"],
                        help="splits to fit (val: for choosing settings; its figures are "
                             "suffixed _val)")
    parser.add_argument("--lifter", default=None,
                        help="the fit's landmark lifter: packaged, a lifter.pt, or none "
                             "(MediaPipe's world landmarks); default: the workflow's")
    parser.add_argument("--w-bones", type=float, default=None,
                        help="weight of the fit's 3D bones term (default: the workflow's)")
    parser.add_argument("--fit", dest="fit", nargs="+", default=None, metavar="KEY=VALUE",
                        help="fit settings in place of the workflow's (keys of its hps "
                             "section, e.g. silhouette_inside_weight=0.5)")
    synthetic_data_arguments(parser)


def run(subjects: int = 6, views: int = 2, seed: int = 0, size: int = 512,
        cloth: str | None = None, look: str | None = None, lifter: str | None = None,
        splits: tuple[str, ...] | list[str] = ("test-fp", "test-nfp"),
        w_bones: float | None = None, fit: list[str] | dict | None = None) -> dict:
    cfg = validate_config({})
    seg = dict(cfg["segment"])
    overrides = fit_overrides(fit)
    fit_settings = hps_fit_settings({**cfg["hps"], **overrides})
    if w_bones is not None:
        fit_settings = dataclasses.replace(fit_settings, w_bones=w_bones)
    if lifter is not None:
        fit_settings = dataclasses.replace(
            fit_settings, lifter=None if lifter.lower() == "none" else lifter)
    crop_size = int(seg["size"])
    body = load_body_model("anny")
    faces = body.faces.numpy()
    settings = SynthSettings(size=size, views=views, resolution=128,
                             **data_settings(cloth, look))
    out: dict = {"bench": "hps", "subjects_per_split": subjects, "views": views,
                 "cloth": settings.cloth, "look": settings.look, "mask": "mediapipe",
                 "lifter": fit_settings.lifter, "w_bones": fit_settings.w_bones,
                 "fit_settings": dataclasses.asdict(fit_settings)}
    ious, seg_ious, reproj, failures, per_frame = [], [], [], [], []
    seconds, frames = 0.0, 0
    with create_segmenter() as seg_pose, create_pose() as lm_pose:
        for split in splits:
            key = split.removeprefix("test-")
            obs, truth = [], []
            for index in range(subjects):
                for view in subject_views(body, split, index, seed, settings):
                    frames += 1
                    where = {"split": split, "subject": index,
                             "family": view.subject.meta["pose_family"],
                             "yaw_deg": round(math.degrees(view.meta["yaw"]), 1)}
                    t0 = time.perf_counter()
                    seen = observe_frame(seg_pose, lm_pose, view.images["rgb"], seg)
                    seconds += time.perf_counter() - t0
                    if not seen.ok:
                        failures.append({**where, "reason": seen.reason})
                        continue
                    crop = seen.record["crop"]
                    camera = crop_camera(OrthoCamera.from_dict(view.meta["camera"]), crop,
                                         crop_size)
                    true_mask = crop_mask(view.images["mask"] > 0, crop, crop_size)
                    obs.append(observation_from(seen.landmarks, seen.mask))
                    truth.append((view.subject, camera, true_mask, seen.mask, where))
            t0 = time.perf_counter()
            results = fit_frames(body, obs, video=False, settings=fit_settings) if obs else []
            seconds += time.perf_counter() - t0
            errors, depth, plane, v2v, shape_v2v, lean, lean_3d, yaw = ([] for _ in range(8))
            for res, o, (subject, camera, true_mask, seen_mask, where) in zip(
                    results, obs, truth, strict=True):
                if not res.ok:
                    failures.append({**where, "reason": f"fit: {res.reason}"})
                    continue
                gt = BodyParams.from_numpy(subject.meta["body_params"])
                with torch.no_grad():
                    gt_out = body(gt)
                    gt_kp = body.keypoints(gt_out, "coco17")[0].numpy()
                    fit_out = body(res.params)
                    fit_kp = body.keypoints(fit_out, "coco17")[0].numpy()
                g3 = gt_kp @ camera.rotation.T
                f3 = fit_kp @ res.camera.rotation.T
                residual = procrustes_align(f3, g3) - g3  # camera frame: z towards the viewer
                true_lean, true_yaw = torso_lean_deg(g3), torso_yaw_deg(g3)
                lean.append(torso_lean_deg(f3) - true_lean)
                yaw_err = angle_difference_deg(torso_yaw_deg(f3), true_yaw)
                yaw.append(yaw_err)
                world_yaw_err = None
                if o.world is not None:
                    world_cam = o.world @ MP_WORLD_TO_CAMERA.T
                    lean_3d.append(torso_lean_deg(world_cam, "mediapipe33") - true_lean)
                    world_yaw_err = round(angle_difference_deg(
                        torso_yaw_deg(world_cam, "mediapipe33"), true_yaw), 1)
                errors.append(np.linalg.norm(residual, axis=1).mean() * 1e3)
                per_frame.append({**where, "pa_mpjpe_mm": round(float(errors[-1]), 1),
                                  "torso_yaw_err_deg": round(yaw_err, 1),
                                  "landmarks_torso_yaw_err_deg": world_yaw_err,
                                  "landmarks_3d": res.losses.get("landmarks_3d"),
                                  "landmarks_2d": res.losses.get("landmarks_2d"),
                                  "readings": res.losses.get("readings"),
                                  "fit_losses": {k: round(float(v), 5)
                                                 for k, v in res.losses.items()
                                                 if isinstance(v, (int, float))
                                                 and not isinstance(v, bool)},
                                  "shape": _rounded(res.params.shape[0]),
                                  "shape_true": _rounded(gt.shape[0])})
                depth.append(np.abs(residual[:, 2]).mean() * 1e3)
                plane.append(np.linalg.norm(residual[:, :2], axis=1).mean() * 1e3)
                gv = gt_out.vertices[0].numpy() @ camera.rotation.T
                fv = fit_out.vertices[0].numpy() @ res.camera.rotation.T
                v2v.append(np.linalg.norm(procrustes_align(fv, gv) - gv, axis=1).mean() * 1e3)
                with torch.no_grad():
                    rest = body.default_params(2)
                    rest.shape = torch.cat([gt.shape, res.params.shape]).to(rest.shape.dtype)
                    gr, fr = body(rest).vertices.numpy()
                shape_v2v.append(np.linalg.norm(procrustes_align(fr, gr) - gr,
                                                axis=1).mean() * 1e3)
                reproj.append(np.linalg.norm(res.camera.to_pixels(fit_kp)
                                             - camera.to_pixels(gt_kp), axis=1).mean())
                sil = RayCaster(fit_out.vertices[0].numpy(), faces,
                                size=crop_size).render("front", res.camera).mask
                ious.append(mask_iou(sil, true_mask))
                seg_ious.append(mask_iou(seen_mask, true_mask))
            out[f"pa_mpjpe_mm_{key}"] = round(float(np.mean(errors)), 2) if errors else None
            out[f"pa_depth_mm_{key}"] = round(float(np.mean(depth)), 2) if depth else None
            out[f"pa_plane_mm_{key}"] = round(float(np.mean(plane)), 2) if plane else None
            out[f"pa_v2v_mm_{key}"] = round(float(np.mean(v2v)), 2) if v2v else None
            out[f"shape_v2v_mm_{key}"] = (round(float(np.mean(shape_v2v)), 2) if shape_v2v
                                          else None)
            out[f"lean_deg_{key}"] = round(float(np.mean(lean)), 2) if lean else None
            out[f"lean_abs_deg_{key}"] = (round(float(np.mean(np.abs(lean))), 2) if lean
                                          else None)
            out[f"torso_yaw_abs_deg_{key}"] = (round(float(np.mean(np.abs(yaw))), 2) if yaw
                                               else None)
            out[f"landmarks_lean_deg_{key}"] = (round(float(np.mean(lean_3d)), 2) if lean_3d
                                                else None)
            out[f"frames_{key}"] = subjects * views
            out[f"failures_{key}"] = subjects * views - len(errors)
    fitted = frames - len(failures)
    out.update({
        "reproj_px": round(float(np.mean(reproj)), 2) if reproj else None,
        "mask_iou": round(float(np.mean(ious)), 4) if ious else None,
        "segment_iou": round(float(np.mean(seg_ious)), 4) if seg_ious else None,
        "sec_per_frame": round(seconds / max(frames, 1), 3),
        "detect_rate": round(fitted / max(frames, 1), 4),
        "failures": failures,
        "per_frame": per_frame,
        "targets": {"pa_mpjpe_mm_fp": 45, "pa_mpjpe_mm_nfp": 60, "detect_rate": 0.95,
                    "sec_per_frame": 3},
    })
    return out


def _rounded(shape: torch.Tensor) -> list[float]:
    """(6,) phenotypes as a JSON list (3 decimals)."""
    return [round(float(v), 3) for v in shape.detach().cpu().numpy()]
