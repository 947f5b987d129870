"""``python -m icon.bench hps``: body fitting on synthetic clothed renders with known bodies.

For each of the test splits (test-fp: poses like the training families; test-nfp: held-out
families), ``subjects`` subjects are generated and rendered from ``views`` yaw angles at
512^2; each render goes through the project's landmark detector and the body fit
(independent frames, fitted as one batch). Ground truth is the subject's own body.

Figures (last line, JSON):
- ``pa_mpjpe_mm_fp`` / ``pa_mpjpe_mm_nfp``: mean COCO-17 joint error after a similarity
  (Procrustes) alignment of the fitted joints to the true ones, in the camera frame, mm;
- ``reproj_px``: mean 2D distance between the fitted and the true COCO-17 joints in the
  image, pixels at 512;
- ``mask_iou``: the fitted body's silhouette vs the person (clothed) mask;
- ``sec_per_frame``: landmark detection plus fitting, per frame;
- ``detect_rate``: frames where the detector found a person.
"""

from __future__ import annotations

import time

import numpy as np
import torch


def procrustes_align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a`` (N, 3) aligned to ``b`` (N, 3) by the best similarity transform (Umeyama)."""
    ma, mb = a.mean(0), b.mean(0)
    a0, b0 = a - ma, b - mb
    u, sing, vt = np.linalg.svd(a0.T @ b0)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = (u @ d @ vt).T
    scale = (sing * np.diag(d)).sum() / max((a0**2).sum(), 1e-12)
    return scale * a0 @ r.T + mb


def run(subjects: int = 6, views: int = 2, seed: int = 0, size: int = 512) -> dict:
    import mediapipe as mp

    from icon.body import BodyParams, load_body_model
    from icon.hps.fit import fit_frames
    from icon.hps.landmarks import detect_landmarks, observation_from
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster
    from icon.synth.generate import SynthSettings, subject_views

    body = load_body_model("anny")
    faces = body.faces.numpy()
    settings = SynthSettings(size=size, views=views, resolution=128)
    pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1,
                                  enable_segmentation=False)
    out: dict = {"bench": "hps", "subjects_per_split": subjects, "views": views}
    ious, reproj, seconds, frames, detected = [], [], 0.0, 0, 0
    for split, key in (("test-fp", "fp"), ("test-nfp", "nfp")):
        obs, truth = [], []
        for index in range(subjects):
            for view in subject_views(body, split, index, seed, settings):
                subject, images, meta = view.subject, view.images, view.meta
                frames += 1
                t0 = time.perf_counter()
                lm = detect_landmarks(images["rgb"], pose=pose)
                seconds += time.perf_counter() - t0
                if lm is None:
                    continue
                detected += 1
                obs.append(observation_from(lm, images["mask"] > 0))
                truth.append((subject, meta, images["mask"] > 0))
        t0 = time.perf_counter()
        results = fit_frames(body, obs, video=False)
        seconds += time.perf_counter() - t0
        errors = []
        for res, (subject, meta, mask) in zip(results, truth, strict=True):
            gt = BodyParams.from_numpy({k: np.asarray(v) for k, v in
                                        subject.meta["body_params"].items()})
            with torch.no_grad():
                gt_kp = body.keypoints(body(gt), "coco17")[0].numpy()
                fit_out = body(res.params)
                fit_kp = body.keypoints(fit_out, "coco17")[0].numpy()
            camera = OrthoCamera.from_dict(meta["camera"])
            g3 = gt_kp @ camera.rotation.T
            f3 = fit_kp @ res.camera.rotation.T
            errors.append(np.linalg.norm(procrustes_align(f3, g3) - g3, axis=1).mean() * 1000)
            reproj.append(np.linalg.norm(res.camera.to_pixels(fit_kp) - camera.to_pixels(gt_kp),
                                         axis=1).mean())
            sil = RayCaster(fit_out.vertices[0].numpy(), faces, size=size).render("front",
                                                                                 res.camera).mask
            ious.append(float((sil & mask).sum() / max((sil | mask).sum(), 1)))
        out[f"pa_mpjpe_mm_{key}"] = round(float(np.mean(errors)), 2) if errors else None
        out[f"frames_{key}"] = len(errors)
    pose.close()
    out.update({
        "reproj_px": round(float(np.mean(reproj)), 2), "mask_iou": round(float(np.mean(ious)), 4),
        "sec_per_frame": round(seconds / max(detected, 1), 3),
        "detect_rate": round(detected / max(frames, 1), 4),
        "targets": {"pa_mpjpe_mm_fp": 60, "pa_mpjpe_mm_nfp": 90, "mask_iou": 0.8,
                    "sec_per_frame": 3},
    })
    return out
