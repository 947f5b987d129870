"""``python -m icon.bench real``: the whole per-frame chain on a real clothed-human scan.

The scan (``<shared>/real/scans/rp_dennis_posed_004/``, a RenderPeople photogrammetry
scan of a man in a dark suit, with 8 PIFu renders at yaw 0, 45, ..., 315 degrees and their
exact cameras; ``<shared>`` is ``$ICON_SHARED_DIR``, default ``<repository>/../shared``,
or the ``--shared`` option) is for MEASURING only: nothing is trained or tuned on it, and
nothing read from it is written into the repository (the pictures go to
``results/bench_real/``, git-ignored). Without the folder the bench prints why and its JSON
line says ``"skipped": true``.

Protocol, per view (every view counted; a view the chain cannot handle is recorded with
its reason and left out of the means):

1. **Our chain, from the render as from a photo** (the workflow's default settings,
   :func:`icon.config.validate_config` of an empty config): the person crop of the
   ``segment`` stage (:func:`icon.segment.segment_image`: MediaPipe's mask, the
   largest component, the square crop with the stage's margin, 512^2); MediaPipe's
   landmarks on the crop (:func:`icon.hps.landmarks.detect_landmarks`); the anny fit
   (:func:`icon.hps.fit.fit_frames`, one frame); the refinement loop
   (:func:`icon.refine.infer.refine_with_networks`, default
   :class:`~icon.refine.loop.RefineSettings`), whose final ``cloth_front`` /
   ``cloth_back`` the implicit function reads (:func:`icon.implicit.reconstruct.reconstruct`);
   cleaning (:func:`icon.post.clean.clean_mesh`).
2. **Frames and units.** The scan (cm, Y up, facing +Z) is converted once into our body
   frame (metres, Z up, facing -Y, the subject's left +X: :func:`icon.eval.scan.scan_to_body`).
   PIFu's camera of the view becomes an :class:`~icon.render.camera.OrthoCamera`
   (:func:`icon.eval.scan.pifu_camera`) and, composed with the crop
   (:func:`icon.segment.crop_camera`), the exact camera of the crop.
3. **Alignment** of our meshes (they live in our fit's frame) to the scan: a similarity
   started from the camera geometry, ``exact_camera^-1 o fit_camera`` (both see the crop:
   :func:`icon.metrics.align.through_image`), with the unobservable depth offset set so
   that the area-weighted centroids agree along the viewing axis, then two-way similarity
   ICP (:func:`icon.metrics.align.icp_align` with ``symmetric=True``: reconstruction ->
   scan surface and scan -> reconstruction surface in one Umeyama fit per step), so that
   the scale cannot shrink the mesh onto the scan's inside. The clothed reconstruction,
   the refined body and the fitted body (before the loop) are each aligned this way from
   the same start. The one-way ICP's scale (``icp_scale_oneway``) is recorded beside the
   two-way one (``icp_scale``) for the clothed mesh.
4. **Surface metrics** (cm) on the aligned meshes against the scan:
   :func:`icon.metrics.surface.surface_metrics` (Chamfer, P2S; point samples and
   point-to-surface distances only: the scan is not watertight) and the paper's normal
   error (:func:`icon.metrics.normals.normal_error`, 4 views fitted to the scan).
5. **Normal maps**: the scan's own normals ray-cast with the exact crop camera
   (:meth:`icon.render.raycast.RayCaster.render_pair`: front, and back pixel-aligned with
   it in the front camera frame) against the loop's final ``cloth_front`` / ``cloth_back``
   and against copying the refined body's own maps (where the body does not cover a
   pixel, the normal facing that side's camera: :func:`icon.normals.train.copy_body`);
   mean angle in degrees (:func:`icon.normals.losses.angular_error_deg`) over the pixels
   where the scan is seen AND the pipeline's (MediaPipe's) person mask is on, both arms
   on the same pixels. ``mask_iou``: that mask against the scan's.
6. **Ground-truth body** (the paper's "ground-truth body" rows): anny fitted to the scan
   in 3D (:func:`icon.hps.scan_fit.fit_body_to_scan`; started from our fits of the
   :data:`SCAN_FIT_STARTS` views nearest the front, each carried into the scan's frame
   through the cameras, keeping the result of lowest scan-fit loss (one start made the
   figure as chaotic as that one image fit: 1.59 or 1.72 cm from float rounding), guided by
   MediaPipe's landmarks of the front-half views (yaw within 90 degrees of the front)
   triangulated with the exact cameras (:func:`icon.hps.scan_fit.triangulate`; with a
   single such view, that fit's own keypoints carried through the cameras); its
   Chamfer distance to the scan is ``scan_fit_chamfer_cm``). Per view the networks
   predict the clothed normals from the same crop and that body seen by the exact
   camera, inside the scan's own mask (the crop of ``mask_YYY.png``); reconstruction and
   cleaning as in 1; scored WITHOUT any alignment (the body is in the scan's frame).
7. **Joints** (:func:`joint_errors`, mm): the 3D landmarks (MediaPipe's, and the
   landmark lifter's when ``hps.lifter`` is set) and our fitted body's joints against the
   ground-truth body of 6, after a similarity alignment: ``real_landmarks_pa_mpjpe_mm``,
   ``real_lifted_pa_mpjpe_mm``, ``real_fit_pa_mpjpe_mm`` and their ``*_depth_mm``. What
   ``python -m icon.bench hps`` measures on synthetic people, on a real one.

Figures (last line, JSON): ``per_view`` (by yaw), and their means: ``real_chamfer_cm``,
``real_p2s_cm``, ``real_normal_err`` (clothed, ours), ``real_body_chamfer_cm`` /
``real_body_p2s_cm`` (the refined body alone), ``real_fit_chamfer_cm`` (the fitted body
before the loop), ``real_clothing_gain_cm`` (= real_body_chamfer_cm - real_chamfer_cm),
``real_normal_front_deg`` / ``real_normal_back_deg`` and ``body_copy_front_deg`` /
``body_copy_back_deg``, ``loop_target_front_deg`` / ``loop_target_back_deg`` (the same
error of the refinement loop's last targets, upsampled from the loop's resolution: with
``refine.loop_normals`` noprior, the image-only networks), ``real_fit_chamfer_cm_gtshape``
/ ``real_fit_chamfer_cm_gtpose`` (the fitted body with the phenotypes, or the joint
angles, of the body fitted to the scan in 6, aligned and scored as the fitted body: what
the fit's error is made of; per view also ``fit_shape`` and ``refined_shape``, the
phenotypes), ``real_chamfer_cm_gtbody``,
``real_p2s_cm_gtbody``, ``real_normal_err_gtbody``, ``real_normal_front_deg_gtbody``,
``real_normal_back_deg_gtbody``, ``real_pattern_leak_front_deg`` /
``real_pattern_leak_back_deg`` (how far G's maps from the ground-truth body move when an
albedo pattern is painted over the person, :func:`icon.bench.normals.pattern_leak_deg`:
prints read as folds), ``scan_fit_chamfer_cm``, ``seconds``, and ``targets``.

Heavy imports (MediaPipe, open3d, the networks) happen inside the functions, so that the
skip path and ``--help`` cost nothing.

Pictures, per view, in the output folder: ``view_YYY_normals.png`` (top: the crop, the
predicted front normals, the refinement loop's last targets (at the loop's resolution;
the image-only networks' answer when ``refine.loop_normals`` is noprior), the scan's, the
refined body's, the ground-truth-body prediction; bottom: the masks (green both, red
MediaPipe only, blue the scan only) and the same for the back) and ``view_YYY_side.png``
(our cleaned mesh from the view's camera (before alignment), then, after alignment, our
mesh, the scan and the ground-truth-body reconstruction from one camera turned 90 degrees
about the vertical from the view's).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.config import validate_config
from icon.hps.lifter import COCO_SUBSET, lift, lifter_of
from icon.hps.observe import fit_overrides, settings_of
from icon.normals.losses import angular_error_deg
from icon.paths import shared_dir
from icon.render.camera import OrthoCamera, encode_normals
from icon.segment import create_segmenter, crop_camera, crop_mask
from icon.stages.reconstruct import ReconstructSettings
from icon.stages.refine import refine_settings
from icon.tiles import contact_sheet

log = logging.getLogger(__name__)

#: the scan, inside the shared folder
SCAN_SUBDIR = Path("real") / "scans" / "rp_dennis_posed_004"
#: default output folder (git-ignored)
DEFAULT_OUT = Path("results") / "bench_real"
#: views whose yaw is within this of the front feed the triangulated landmarks
FRONT_HALF_DEG = 90.0
#: starts of the scan fit (the front-half views nearest the front, each its own image fit)
SCAN_FIT_STARTS = 3
#: ICP settings: points per direction and steps
ICP_POINTS = 5_000
ICP_STEPS = 30
#: points sampled to match the centroids' depth of the initial alignment
CENTROID_SAMPLES = 20_000
#: MediaPipe visibility below this does not count for triangulation
MIN_VISIBILITY = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's options (``python -m icon.bench real --help``)."""
    parser.add_argument("--views", type=int, nargs="+", default=None,
                        help="yaws (degrees) to measure (default: all 8)")
    parser.add_argument("--normals", dest="normals_checkpoint", default=None,
                        help="normal-network checkpoint (default: the packaged one)")
    parser.add_argument("--implicit", dest="implicit_checkpoint", default=None,
                        help="implicit-function checkpoint (default: the packaged one)")
    parser.add_argument("--loop-normals-checkpoint", dest="loop_checkpoint", default=None,
                        help="the image-only pair whose maps are the loop's targets with "
                             "refine.loop_normals noprior (default: the packaged "
                             "normals_noprior.pt)")
    parser.add_argument("--out", dest="out_dir", default=str(DEFAULT_OUT),
                        help=f"output folder of the pictures (default {DEFAULT_OUT})")
    parser.add_argument("--lifter", default=None,
                        help="the fit's landmark lifter: packaged, a lifter.pt, or none "
                             "(MediaPipe's world landmarks); default: the workflow's")
    parser.add_argument("--fit", dest="fit", nargs="+", default=None, metavar="KEY=VALUE",
                        help="fit settings in place of the workflow's (keys of its hps "
                             "section, e.g. silhouette_inside_weight=0.5)")
    parser.add_argument("--reconstruct", dest="reconstruct", nargs="+", default=None,
                        metavar="KEY=VALUE",
                        help="reconstruction settings in place of the workflow's (keys of "
                             "its reconstruct section, e.g. thin_radius_m=0.016)")
    parser.add_argument("--refine", dest="refine", nargs="+", default=None,
                        metavar="KEY=VALUE",
                        help="refinement-loop settings in place of the workflow's (keys of "
                             "its refine section, e.g. lambda_normal=12)")
    parser.add_argument("--no-mirror", dest="mirror", action="store_false",
                        help="predict the normal maps without the mirror average "
                             "(refine.mirror_normals false)")
    parser.add_argument("--shared", dest="shared", default=None,
                        help="the shared data folder (default $ICON_SHARED_DIR or ../shared)")


def _round(value: float, digits: int = 3) -> float:
    return round(float(value), digits)


def _mean(rows: list[dict], key: str, digits: int = 3) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return _round(np.mean(values), digits) if values else None


@dataclasses.dataclass
class _Front:
    """What the first half of the chain gives for one view."""

    yaw: int
    rgb: np.ndarray  # (S, S, 3) uint8 crop
    mask: np.ndarray  # (S, S) bool MediaPipe's person mask of the crop
    scan_mask: np.ndarray  # (S, S) bool the scan's mask, cropped
    camera: object  # the exact camera of the crop
    landmarks: object
    fit: object  # FitResult
    seconds: dict


def run(views: list[int] | None = None, normals_checkpoint: str | None = None,
        implicit_checkpoint: str | None = None, out_dir: str | Path = DEFAULT_OUT,
        shared: str | Path | None = None, *, resolution: int | None = None,
        scan_fit_iterations: int | None = None, lifter: str | None = None,
        mirror: bool = True, fit: list[str] | dict | None = None,
        reconstruct: list[str] | dict | None = None,
        refine: list[str] | dict | None = None, loop_checkpoint: str | None = None) -> dict:
    """Run the bench (see the module docstring); returns the JSON dict.

    Args:
        views: yaws (degrees) to measure (default: every view of the scan).
        normals_checkpoint, implicit_checkpoint: the networks (default: the packaged ones).
        out_dir: where the pictures go.
        shared: the shared data folder (default :func:`icon.paths.shared_dir`).
        resolution: the reconstruction grid (default: the workflow's, 256); for quick
            checks only.
        scan_fit_iterations: the scan fit's iterations (default
            :class:`~icon.hps.scan_fit.ScanFitSettings`'); for quick checks only.
        lifter: the fit's ``hps.lifter`` ("none": MediaPipe's world landmarks; default:
            the workflow's).
        mirror: ``refine.mirror_normals`` (every normal map the mirror average, as the
            workflow's default; False: the networks' single answer).
        fit: settings of the workflow's ``hps`` section in place of its defaults
            (``["KEY=VALUE", ...]`` or a dict: :func:`icon.hps.observe.fit_overrides`).
        reconstruct, refine: the same for the ``reconstruct`` and ``refine`` sections (an
            unknown key is a ValueError).
        loop_checkpoint: the image-only pair of the loop's targets (``refine.loop_normals``
            noprior; default: the packaged one).
    """
    started = time.perf_counter()
    folder = (Path(shared) if shared is not None else shared_dir()) / SCAN_SUBDIR
    if not folder.is_dir():
        reason = (f"no scan at {folder} (set $ICON_SHARED_DIR or --shared to the shared "
                  "data folder): real-data bench skipped")
        print(reason, file=sys.stderr, flush=True)
        return {"bench": "real", "skipped": True, "reason": reason}
    return _run(folder, views, normals_checkpoint, implicit_checkpoint, Path(out_dir), started,
                resolution, scan_fit_iterations, lifter, mirror, fit, reconstruct, refine,
                loop_checkpoint)


def _run(folder: Path, views, normals_checkpoint, implicit_checkpoint, out_dir: Path,
         started: float, resolution: int | None, scan_fit_iterations: int | None,
         lifter: str | None = None, mirror: bool = True,
         fit: list[str] | dict | None = None,
         reconstruct: list[str] | dict | None = None,
         refine: list[str] | dict | None = None, loop_checkpoint: str | None = None) -> dict:
    # lazy: open3d, MediaPipe and the networks, which the skip path and --help do without
    # (see the module docstring)
    from icon.eval.scan import read_scan
    from icon.implicit.train import load_implicit
    from icon.metrics.surface import surface_metrics
    from icon.normals.predict import load_normals

    scan = read_scan(folder, yaws=views)
    body = load_body_model("anny")
    net, implicit = load_normals(normals_checkpoint), load_implicit(implicit_checkpoint)
    loop_net = load_normals(loop_checkpoint, variant="noprior") if loop_checkpoint else None
    cfg = validate_config({})
    if resolution is not None:
        cfg["reconstruct"]["resolution"] = int(resolution)
    if lifter is not None:
        cfg["hps"]["lifter"] = None if lifter.lower() == "none" else lifter
    cfg["refine"]["mirror_normals"] = bool(mirror)
    overrides = fit_overrides(fit)
    cfg["hps"].update(overrides)
    rec_overrides = fit_overrides(reconstruct)
    settings_of(ReconstructSettings, rec_overrides)  # unknown keys and bad values fail here
    cfg["reconstruct"].update(rec_overrides)
    refine_overrides = fit_overrides(refine)
    cfg["refine"].update(refine_overrides)
    refine_settings(cfg["refine"])  # unknown keys and bad values fail here
    out_dir.mkdir(parents=True, exist_ok=True)
    gt = (scan.vertices, scan.faces)

    fronts, failed = _front_half(body, scan, cfg)
    t0 = time.perf_counter()
    gt_body = _scan_body(body, scan, fronts, scan_fit_iterations)
    faces = body.faces.numpy()
    scan_fit_seconds = time.perf_counter() - t0
    scan_fit_chamfer = surface_metrics(gt, (gt_body.vertices, faces)).chamfer_cm

    rows = {}
    for yaw, front in fronts.items():
        log.info("view %d: refine, reconstruct, align, score", yaw)
        try:
            rows[yaw] = _score_view(body, scan, front, gt_body, net, implicit, cfg, out_dir,
                                    loop_net)
        except _ViewFailed as exc:
            failed[yaw] = str(exc)
            continue
        rows[yaw].update(joint_errors(body, front, gt_body.params, cfg["hps"]["lifter"]))
    per_view = [rows[y] for y in sorted(rows)]
    result = {"bench": "real", "skipped": False, "scan": scan.name,
              "resolution": cfg["reconstruct"]["resolution"],
              "views": sorted(scan.views), "views_scored": sorted(rows),
              "failed_views": {str(k): v for k, v in sorted(failed.items())},
              "normals_checkpoint": normals_checkpoint or "packaged",
              "implicit_checkpoint": implicit_checkpoint or "packaged",
              "loop_normals_checkpoint": loop_checkpoint or "packaged",
              "loop_normals": cfg["refine"]["loop_normals"], "lifter": cfg["hps"]["lifter"],
              "w_bones": cfg["hps"]["w_bones"],
              "fit_overrides": overrides, "reconstruct_overrides": rec_overrides,
              "refine_overrides": refine_overrides,
              "lambda_normal": cfg["refine"]["lambda_normal"],
              "mirror_normals": cfg["refine"]["mirror_normals"],
              "out_dir": str(out_dir)}
    keys = ("real_chamfer_cm", "real_p2s_cm", "real_body_chamfer_cm", "real_body_p2s_cm",
            "real_fit_chamfer_cm", "real_fit_p2s_cm", "real_fit_chamfer_cm_gtshape",
            "real_fit_chamfer_cm_gtpose", "real_normal_front_deg",
            "real_normal_back_deg", "body_copy_front_deg", "body_copy_back_deg",
            "real_chamfer_cm_gtbody", "real_p2s_cm_gtbody", "real_normal_front_deg_gtbody",
            "real_normal_back_deg_gtbody", "body_copy_front_deg_gtbody",
            "body_copy_back_deg_gtbody", "loop_target_front_deg", "loop_target_back_deg",
            "real_pattern_leak_front_deg", "real_pattern_leak_back_deg",
            "mask_iou", "icp_scale", "icp_scale_oneway", *JOINT_KEYS)
    for key in keys:
        result[key] = _mean(per_view, key)
    for key in ("real_normal_err", "real_body_normal_err", "real_fit_normal_err",
                "real_normal_err_gtbody"):
        result[key] = _mean(per_view, key, 4)
    if result["real_chamfer_cm"] is not None:
        result["real_clothing_gain_cm"] = _round(result["real_body_chamfer_cm"]
                                                 - result["real_chamfer_cm"])
    else:
        result["real_clothing_gain_cm"] = None
    result["scan_fit_chamfer_cm"] = _round(scan_fit_chamfer)
    result["scan_fit_outside_fraction"] = _round(gt_body.outside_fraction)
    result["scan_fit_seconds"] = _round(scan_fit_seconds, 1)
    result["per_view"] = {str(r["yaw"]): r for r in per_view}
    result["seconds"] = _round(time.perf_counter() - started, 1)
    result["targets"] = {
        "real_normal_front_deg": "<= 0.8 x body_copy_front_deg",
        "real_normal_back_deg": "<= 0.85 x body_copy_back_deg",
        "real_chamfer_cm_gtbody": "<= 1.0", "real_clothing_gain_cm": ">= 0.4",
        "real_chamfer_cm": "<= 1.5", "real_body_chamfer_cm": "<= 1.7"}
    result["targets_met"] = _targets_met(result)
    return result


def _targets_met(r: dict) -> dict:
    def ok(value, test) -> bool | None:
        return None if value is None else bool(test(value))

    def ratio(a, b) -> float | None:
        return None if a is None or b is None else a / b

    return {
        "real_normal_front_deg": ok(ratio(r["real_normal_front_deg"],
                                          r["body_copy_front_deg"]), lambda x: x <= 0.8),
        "real_normal_back_deg": ok(ratio(r["real_normal_back_deg"], r["body_copy_back_deg"]),
                                   lambda x: x <= 0.85),
        "real_chamfer_cm_gtbody": ok(r["real_chamfer_cm_gtbody"], lambda x: x <= 1.0),
        "real_clothing_gain_cm": ok(r["real_clothing_gain_cm"], lambda x: x >= 0.4),
        "real_chamfer_cm": ok(r["real_chamfer_cm"], lambda x: x <= 1.5),
        "real_body_chamfer_cm": ok(r["real_body_chamfer_cm"], lambda x: x <= 1.7),
    }


#: per-view joint figures of :func:`joint_errors` (mm)
JOINT_KEYS = ("real_landmarks_pa_mpjpe_mm", "real_landmarks_depth_mm",
              "real_lifted_pa_mpjpe_mm", "real_lifted_depth_mm",
              "real_fit_pa_mpjpe_mm", "real_fit_depth_mm")


def joint_errors(body, front: _Front, scan_params: BodyParams, lifter: str | None
                 ) -> dict[str, float | None]:
    """The 3D landmarks and the fitted body's joints of one view against the body fitted
    to the scan, mm: what :func:`icon.bench.hps` measures on synthetic people, here on a
    real one (the scan-fitted body standing in for the truth).

    COCO-17 joints in the crop's camera frame after a similarity alignment to the
    scan body's (``*_pa_mpjpe_mm``: mean distance; ``*_depth_mm``: mean absolute residual
    along the viewing axis): ``real_landmarks_*`` MediaPipe's world landmarks against the
    scan body's MediaPipe-convention keypoints; ``real_lifted_*`` the same for the
    landmark lifter's keypoints (None without ``lifter``); ``real_fit_*`` our fitted
    body's COCO-17 joints (each body seen through its own camera) against the scan body's.
    """
    # lazy: the fit module and the alignment's (open3d), as in _run
    from icon.hps.fit import MP_WORLD_TO_CAMERA
    from icon.metrics.align import similarity_align

    def errors(points: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
        residual = similarity_align(points, truth).apply(points) - truth
        return (_round(np.linalg.norm(residual, axis=1).mean() * 1e3, 1),
                _round(np.abs(residual[:, 2]).mean() * 1e3, 1))

    idx = COCO_SUBSET
    rot = np.asarray(front.camera.rotation, np.float64)
    with torch.no_grad():
        scan_out = body(scan_params)
        truth_mp = body.keypoints(scan_out, "mediapipe33")[0].double().numpy()[idx] @ rot.T
        truth = body.keypoints(scan_out, "coco17")[0].double().numpy() @ rot.T
        fitted = body.keypoints(body(front.fit.params), "coco17")[0].double().numpy()
    fitted = fitted @ np.asarray(front.fit.camera.rotation, np.float64).T
    marks = front.landmarks
    out: dict[str, float | None] = dict.fromkeys(JOINT_KEYS)
    if marks.world is not None:
        world = np.asarray(marks.world, np.float64)
        out["real_landmarks_pa_mpjpe_mm"], out["real_landmarks_depth_mm"] = errors(
            world[idx] @ MP_WORLD_TO_CAMERA.T, truth_mp)
        net = lifter_of(lifter)
        if net is not None:
            lifted = lift(net, marks.keypoints_px, marks.visibility, world, front.mask.shape[0])
            out["real_lifted_pa_mpjpe_mm"], out["real_lifted_depth_mm"] = errors(
                lifted[idx] @ MP_WORLD_TO_CAMERA.T, truth_mp)
    out["real_fit_pa_mpjpe_mm"], out["real_fit_depth_mm"] = errors(fitted, truth)
    return out


class _ViewFailed(RuntimeError):
    """The chain could not handle a view (the reason is the message)."""


# ---------------------------------------------------------------- the chain's first half


def _front_half(body, scan, cfg) -> tuple[dict[int, _Front], dict[int, str]]:
    """Segmentation, landmarks and the body fit of every view, as the stages do them."""
    # lazy: as in _run
    from icon.hps.fit import fit_frames
    from icon.hps.landmarks import create_pose, observation_from
    from icon.hps.observe import fit_settings as hps_fit_settings
    from icon.hps.observe import observe_frame

    seg = dict(cfg["segment"])
    fit_settings = hps_fit_settings(cfg["hps"])
    fronts, failed = {}, {}
    with create_segmenter() as seg_pose, create_pose() as lm_pose:
        for yaw, view in scan.views.items():
            t0 = time.perf_counter()
            seen = observe_frame(seg_pose, lm_pose, view.rgb, seg)
            if not seen.ok:
                failed[yaw] = seen.reason
                continue
            rgb, mask, marks, record = seen.rgb, seen.mask, seen.landmarks, seen.record
            scan_mask = crop_mask(view.mask, record["crop"], seg["size"])
            camera = crop_camera(view.camera, record["crop"], seg["size"])
            t1 = time.perf_counter()
            fit, = fit_frames(body, [observation_from(marks, mask)], video=False,
                              settings=fit_settings)
            t2 = time.perf_counter()
            if not fit.ok:
                failed[yaw] = f"fit: {fit.reason}"
                continue
            fronts[yaw] = _Front(yaw, rgb, mask, scan_mask, camera, marks, fit,
                                 {"segment_landmarks": t1 - t0, "fit": t2 - t1})
    return fronts, failed


# ---------------------------------------------------------------- the ground-truth body


def _yaw_offset(yaw: int) -> float:
    return abs((yaw + 180.0) % 360.0 - 180.0)


def _scan_body(body, scan, fronts: dict[int, _Front], iterations: int | None = None):
    """anny fitted to the scan (see the module docstring, 6)."""
    from icon.hps.scan_fit import ScanFitSettings, fit_body_to_scan, triangulate  # lazy: open3d

    front_views = [f for f in fronts.values() if _yaw_offset(f.yaw) <= FRONT_HALF_DEG]
    if not front_views:
        raise RuntimeError("no front-facing view was fitted: cannot start the scan fit")
    front_views.sort(key=lambda f: _yaw_offset(f.yaw))
    first = front_views[0]
    if len(front_views) >= 2:
        px = np.stack([f.landmarks.keypoints_px for f in front_views])
        vis = np.stack([np.where(f.landmarks.visibility >= MIN_VISIBILITY,
                                 f.landmarks.visibility, 0.0) for f in front_views])
        keypoints, support = triangulate([f.camera for f in front_views], px, vis)
        weights = (support > 0).astype(np.float64)
    else:  # one view: the fitted body's own keypoints, carried at the image's scale
        with torch.no_grad():
            kp = body.keypoints(body(first.fit.params), "mediapipe33")[0].double().numpy()
        keypoints = _initial_alignment(body, first.fit, first.camera, scan).apply(kp)
        weights = (first.landmarks.visibility >= MIN_VISIBILITY).astype(np.float64)
    settings = ScanFitSettings() if iterations is None else ScanFitSettings(
        iterations=int(iterations))
    results = []
    for start in front_views[:SCAN_FIT_STARTS]:
        init = _carry_params(body, start.fit.params,
                             _initial_alignment(body, start.fit, start.camera, scan))
        results.append(fit_body_to_scan(body, scan.vertices, scan.faces, init,
                                        keypoints=keypoints, keypoint_weights=weights,
                                        settings=settings))
    return min(results, key=lambda r: sum(r.losses.values()))


def _carry_params(body, params, transform):
    """Body parameters whose body is ``transform`` (a similarity) of ``params``' body, up
    to its scale: the orientation is turned, the translation moves the centroid."""
    import roma  # lazy: roma takes 1.2 s to import (torch._dynamo)

    with torch.no_grad():
        v = body(params).vertices[0].double().numpy()
        r_go = roma.rotvec_to_rotmat(params.global_orient[0].double()).numpy()
        orient = roma.rotmat_to_rotvec(torch.as_tensor(transform.rotation @ r_go)).float()
        turned = BodyParams(shape=params.shape.clone(), global_orient=orient[None].to(
            params.shape.dtype), body_pose=params.body_pose.clone(),
            transl=torch.zeros_like(params.transl))
        v0 = body(turned).vertices[0].double().numpy()
    transl = transform.apply(v.mean(0)) - v0.mean(0)
    turned.transl = torch.as_tensor(transl[None], dtype=params.transl.dtype)
    return turned


def _initial_alignment(body, fit, exact_camera, scan):
    """The similarity from the fit's frame to the scan's (module docstring, 3), from the
    fitted body's surface."""
    with torch.no_grad():
        v = body(fit.params).vertices[0].double().numpy()
    return _camera_alignment(v, body.faces.numpy(), fit.camera, exact_camera, scan)


def _swapped_bodies(body, fit_params, gt_params) -> dict[str, np.ndarray]:
    """The fitted body with one part of its parameters taken from the body fitted to the
    scan: its phenotypes (``gtshape``) or its joint angles (``gtpose``: ``body_pose``;
    the global orientation stays the fit's, the alignment takes it out). (V, 3) float64
    vertices in the fit's frame, to be aligned and scored as the fitted body is: which of
    shape and pose the fit's error is made of."""
    out = {}
    for name, field in (("gtshape", "shape"), ("gtpose", "body_pose")):
        params = fit_params.detach().clone()
        setattr(params, field, getattr(gt_params, field).detach().to(
            getattr(params, field).dtype).clone())
        with torch.no_grad():
            out[name] = body(params).vertices[0].double().numpy()
    return out


def _camera_alignment(vertices, faces, fit_camera, exact_camera, scan):
    """``exact^-1 o fit`` with the depth offset matching area-weighted centroids."""
    # lazy: open3d (icon.geometry.query), as in _run
    from icon.metrics.align import SimilarityTransform, through_image
    from icon.metrics.surface import sample_surface

    transform = through_image(fit_camera, exact_camera)
    rng = np.random.default_rng(0)
    ours = transform.apply(sample_surface(vertices, faces, CENTROID_SAMPLES, rng)).mean(0)
    theirs = sample_surface(scan.vertices, scan.faces, CENTROID_SAMPLES, rng).mean(0)
    axis = np.asarray(exact_camera.rotation)[2]  # the viewing axis in the body frame
    shift = SimilarityTransform(1.0, np.eye(3), axis * float(axis @ (theirs - ours)))
    return shift.compose(transform)


# ---------------------------------------------------------------- one view


def _chw(image: np.ndarray) -> torch.Tensor:
    """(S, S, C) array -> (1, C, S, S) float32 tensor."""
    return torch.from_numpy(np.ascontiguousarray(np.moveaxis(image, -1, 0), np.float32))[None]


def _normal_errors(pred_front, pred_back, scan_front, scan_back, pixels) -> tuple[float, float]:
    """Mean angles (degrees) of (S, S, 3) maps against the scan's over ``pixels``."""
    m = _chw(pixels[..., None])
    return (float(angular_error_deg(_chw(pred_front), _chw(scan_front), m)),
            float(angular_error_deg(_chw(pred_back), _chw(scan_back), m)))


def _at_size(target: torch.Tensor, size: int) -> np.ndarray:
    """(3, h, w) loop-resolution normals -> (size, size, 3) unit normals (bilinear,
    renormalised; zeros stay zeros)."""
    n = np.moveaxis(target.detach().cpu().numpy(), 0, -1).astype(np.float32)
    up = cv2.resize(n, (size, size), interpolation=cv2.INTER_LINEAR)
    norm = np.linalg.norm(up, axis=-1, keepdims=True)
    return np.where(norm > 1e-6, up / np.maximum(norm, 1e-6), 0.0).astype(np.float32)


def _copy_errors(body_front, body_back, scan_front, scan_back, pixels) -> tuple[float, float]:
    """:func:`_normal_errors` of copying the body's maps (facing normals off the body)."""
    from icon.normals.train import copy_body  # lazy: the networks' modules, as in _run

    f = copy_body(_chw(body_front), "front")[0].permute(1, 2, 0).numpy()
    b = copy_body(_chw(body_back), "back")[0].permute(1, 2, 0).numpy()
    return _normal_errors(f, b, scan_front, scan_back, pixels)


def _score_view(body, scan, front: _Front, gt_body, net, implicit, cfg, out_dir: Path,
                loop_net=None) -> dict:
    # lazy: as in _run
    from icon.bench.normals import pattern_leak_deg
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.metrics.align import icp_align
    from icon.metrics.normals import normal_error
    from icon.metrics.surface import surface_metrics
    from icon.normals.predict import predict_from_body
    from icon.post.clean import CleanSettings, clean_mesh
    from icon.refine.infer import refine_with_networks
    from icon.render.raycast import RayCaster

    faces = body.faces.numpy()
    rec_cfg = {k: v for k, v in cfg["reconstruct"].items() if k != "checkpoint"}
    clean_settings = CleanSettings(**cfg["clean"])
    gt = (scan.vertices, scan.faces)
    fit, rgb, mask, camera = front.fit, front.rgb, front.mask, front.camera
    seconds = dict(front.seconds)

    def mesh_of(vertices, view):
        t0 = time.perf_counter()
        surface = reconstruct(implicit, vertices, faces, view, **rec_cfg)
        t1 = time.perf_counter()
        if len(surface.faces) == 0:
            raise _ViewFailed("reconstruct: the implicit function found no surface")
        cleaned = clean_mesh(surface.vertices, surface.faces, clean_settings)
        return cleaned, t1 - t0, time.perf_counter() - t1

    # ---- our chain: refine, reconstruct, clean
    t0 = time.perf_counter()
    loop, _ = refine_settings(cfg["refine"])  # the workflow's refine section
    refined = refine_with_networks(body, fit.params, fit.camera, rgb, mask, net, loop,
                                   loop_net=loop_net)
    seconds["refine"] = time.perf_counter() - t0
    ours, seconds["reconstruct"], seconds["clean"] = mesh_of(
        refined.vertices, View(fit.camera, refined.cloth_front, refined.cloth_back))
    with torch.no_grad():
        fitted_v = body(fit.params).vertices[0].double().numpy()

    # ---- alignment (two-way similarity ICP from the cameras) and surface metrics
    t0 = time.perf_counter()
    init = _camera_alignment(ours.vertices, ours.faces, fit.camera, camera, scan)
    row: dict = {"yaw": front.yaw}

    def aligned(vertices, f):
        v, transform = icp_align(vertices, *gt, iterations=ICP_STEPS, init=init,
                                 max_points=ICP_POINTS, symmetric=True, rec_f=f)
        return v, transform

    ours_v, transform = aligned(ours.vertices, ours.faces)
    _, oneway = icp_align(ours.vertices, *gt, iterations=ICP_STEPS, init=init,
                          max_points=ICP_POINTS)
    row["icp_scale"] = _round(transform.scale / init.scale, 4)
    row["icp_scale_oneway"] = _round(oneway.scale / init.scale, 4)
    refined_v, _ = aligned(refined.vertices, faces)
    fitted_aligned, _ = aligned(fitted_v, faces)
    swapped = {name: aligned(v, faces)[0]
               for name, v in _swapped_bodies(body, fit.params, gt_body.params).items()}
    seconds["align"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for prefix, (v, f) in (("real", (ours_v, ours.faces)), ("real_body", (refined_v, faces)),
                           ("real_fit", (fitted_aligned, faces))):
        m = surface_metrics(gt, (v, f))
        row[f"{prefix}_chamfer_cm"] = _round(m.chamfer_cm)
        row[f"{prefix}_p2s_cm"] = _round(m.p2s_cm)
        row[f"{prefix}_normal_err"] = _round(normal_error(*gt, v, f), 4)
    for name, v in swapped.items():
        row[f"real_fit_chamfer_cm_{name}"] = _round(surface_metrics(gt, (v, faces)).chamfer_cm)
    row["fit_shape"] = [_round(x, 3) for x in fit.params.shape[0].tolist()]
    row["refined_shape"] = [_round(x, 3) for x in refined.result.params.shape[0].tolist()]

    # ---- normal maps against the scan's, in the crop's pixels
    scan_front, scan_back = RayCaster(*gt, size=rgb.shape[0]).render_pair(camera)
    body_front, body_back = RayCaster(refined.vertices, faces,
                                      size=rgb.shape[0]).render_pair(fit.camera)
    pixels = scan_front.mask & mask
    row["mask_iou"] = _round((scan_front.mask & mask).sum() / max(
        (scan_front.mask | mask).sum(), 1), 4)
    row["real_normal_front_deg"], row["real_normal_back_deg"] = (_round(e, 2) for e in
        _normal_errors(refined.cloth_front, refined.cloth_back, scan_front.normal,
                       scan_back.normal, pixels))
    row["body_copy_front_deg"], row["body_copy_back_deg"] = (_round(e, 2) for e in
        _copy_errors(body_front.normal, body_back.normal, scan_front.normal, scan_back.normal,
                     pixels))
    row["loop_target_front_deg"], row["loop_target_back_deg"] = (_round(e, 2) for e in
        _normal_errors(*(_at_size(t, rgb.shape[0]) for t in (refined.result.cloth_front,
                                                             refined.result.cloth_back)),
                       scan_front.normal, scan_back.normal, pixels))

    # ---- the ground-truth body: exact camera, scan's mask, no alignment
    gt_front, gt_back = predict_from_body(net, rgb, front.scan_mask, gt_body.vertices, faces,
                                          camera, mirror=loop.mirror_normals)
    gt_mesh, seconds["reconstruct_gtbody"], _ = mesh_of(
        gt_body.vertices, View(camera, gt_front, gt_back))
    m = surface_metrics(gt, (gt_mesh.vertices, gt_mesh.faces))
    row["real_chamfer_cm_gtbody"] = _round(m.chamfer_cm)
    row["real_p2s_cm_gtbody"] = _round(m.p2s_cm)
    row["real_normal_err_gtbody"] = _round(normal_error(*gt, gt_mesh.vertices, gt_mesh.faces), 4)
    gt_pixels = scan_front.mask & front.scan_mask
    row["real_normal_front_deg_gtbody"], row["real_normal_back_deg_gtbody"] = (
        _round(e, 2) for e in _normal_errors(gt_front, gt_back, scan_front.normal,
                                             scan_back.normal, gt_pixels))
    gtb_front, gtb_back = RayCaster(gt_body.vertices, faces,
                                    size=rgb.shape[0]).render_pair(camera)
    row["body_copy_front_deg_gtbody"], row["body_copy_back_deg_gtbody"] = (
        _round(e, 2) for e in _copy_errors(gtb_front.normal, gtb_back.normal,
                                           scan_front.normal, scan_back.normal, gt_pixels))
    # ---- a print painted over the person: how far G's maps move (0 if read as albedo)
    leak = pattern_leak_deg(net, _chw(rgb.astype(np.float32) / 255.0),
                            _chw(front.scan_mask[..., None]), _chw(gtb_front.normal),
                            _chw(gtb_back.normal), seed=front.yaw // 45)
    row["real_pattern_leak_front_deg"], row["real_pattern_leak_back_deg"] = (
        _round(e, 2) for e in leak)
    seconds["metrics"] = time.perf_counter() - t0 - seconds["reconstruct_gtbody"]

    # ---- pictures
    t0 = time.perf_counter()
    _pictures(out_dir, front, refined, scan_front, scan_back, body_front, body_back,
              gt_front, gt_back, (ours_v, ours.faces), (ours.vertices, ours.faces), gt,
              (gt_mesh.vertices, gt_mesh.faces), scan.views[front.yaw].camera)
    seconds["pictures"] = time.perf_counter() - t0
    row["iterations"] = int(refined.result.iterations)
    row["seconds"] = {k: _round(v, 2) for k, v in seconds.items()}
    return row


# ---------------------------------------------------------------- pictures


def _mask_picture(ours: np.ndarray, theirs: np.ndarray) -> np.ndarray:
    """Green where both masks are on, red ours (MediaPipe) only, blue the scan's only."""
    out = np.zeros(ours.shape + (3,), dtype=np.uint8)
    out[ours & theirs] = (60, 200, 60)
    out[ours & ~theirs] = (230, 40, 40)
    out[~ours & theirs] = (40, 90, 240)
    return out


def _side_camera(view_camera, scan_vertices, size: int):
    """A camera turned 90 degrees about the vertical from the view's, framing the scan."""
    from icon.eval.scan import SCAN_TO_BODY  # lazy: trimesh, as in _run

    # the view's rotation is R_yaw @ SCAN_TO_BODY^T; turn the scan a further 90 degrees
    r_view = np.asarray(view_camera.rotation) @ SCAN_TO_BODY
    turn = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # 90 deg about Y
    rotation = turn @ r_view @ SCAN_TO_BODY.T
    return OrthoCamera.fit(scan_vertices, rotation=rotation, image_size=size, margin=0.05)


def _shaded(mesh, camera) -> np.ndarray:
    # lazy: open3d, as in _run
    from icon.post.views import LIGHT_DIR, MESH_GREY, TURNTABLE_BACKGROUND
    from icon.render.raycast import RayCaster, albedo_from_vertex_colors, shade

    v, f = mesh
    maps = RayCaster(v, f, size=camera.image_size).render("front", camera)
    return shade(maps, albedo_from_vertex_colors(maps, f, None, MESH_GREY),
                 light_dir=LIGHT_DIR, background=TURNTABLE_BACKGROUND)


def _pictures(out_dir: Path, front: _Front, refined, scan_front, scan_back, body_front,
              body_back, gt_front, gt_back, ours_aligned, ours_own, gt, gt_mesh,
              view_camera) -> None:
    def enc(n, m=None):
        return encode_normals(n, m)

    def target(t):  # the loop's last targets, (3, h, w) at the loop's resolution
        n = np.moveaxis(t.detach().cpu().numpy(), 0, -1)
        return enc(n, np.abs(n).sum(-1) > 0)

    tiles = [front.rgb, enc(refined.cloth_front, front.mask),
             target(refined.result.cloth_front), scan_front.normal_rgb(),
             body_front.normal_rgb(), enc(gt_front, front.scan_mask),
             _mask_picture(front.mask, scan_front.mask), enc(refined.cloth_back, front.mask),
             target(refined.result.cloth_back), scan_back.normal_rgb(), body_back.normal_rgb(),
             enc(gt_back, front.scan_mask)]
    labels = [f"crop yaw {front.yaw}", "ours front", "loop target front", "scan front",
              "body front", "gt-body front", "masks", "ours back", "loop target back",
              "scan back", "body back", "gt-body back"]
    contact_sheet(tiles, out_dir / f"view_{front.yaw:03d}_normals.png", columns=6,
                  tile_height=384, labels=labels)
    size = 512
    side = _side_camera(view_camera, gt[0], size)
    own = _shaded(ours_own, _own_camera(front, size))
    contact_sheet([own, _shaded(ours_aligned, side), _shaded(gt, side), _shaded(gt_mesh, side)],
                  out_dir / f"view_{front.yaw:03d}_side.png", columns=4, tile_height=384,
                  labels=["ours (view)", "ours (side)", "scan (side)", "gt-body (side)"])


def _own_camera(front: _Front, size: int):
    """The fit's camera of the view, rendering ``size`` pixels."""
    return dataclasses.replace(front.fit.camera, image_size=size)
