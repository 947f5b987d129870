"""``python -m icon.bench refine_tune``: choose the refinement loop's silhouette weight on
the VALIDATION split, so that the ``frame`` benchmark (test splits) is not tuned on itself.

``subjects`` val subjects (training pose families, people never used for training: the
val stream), one 512^2 view each; the ground-truth body is perturbed at the paper's full
scale exactly as in :mod:`icon.bench.frame` (same perturbation, its own seed); for every
value of ``lambda_silhouette`` the loop (:func:`icon.refine.infer.refine_with_networks`,
default :class:`~icon.refine.loop.RefineSettings` otherwise) refines the same perturbed
bodies (``lambda_normal``: the normal terms' weight, default the settings'). Figure: mean
per-vertex body error to the ground-truth body, cm (the quantity the
loop improves; the implicit reconstruction follows the body). The last line's
``best_lambda_silhouette`` is the value with the lowest mean error.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

VALUES = (1.0, 5.0, 10.0, 20.0, 40.0)


def run(subjects: int = 8, values: tuple[float, ...] = VALUES, seed: int = 0,
        lambda_normal: float | None = None) -> dict:
    from icon.body import load_body_model
    from icon.body.perturb import perturb_params
    from icon.normals.predict import load_normals
    from icon.refine.infer import refine_with_networks
    from icon.refine.loop import RefineSettings
    from icon.synth.generate import subject_views

    body = load_body_model("anny")
    net = load_normals()
    rng = np.random.default_rng(seed + 1000)  # not the frame bench's perturbation stream
    before: list[float] = []
    after: dict[float, list[float]] = {v: [] for v in values}
    for index in range(subjects):
        view, = subject_views(body, "val", index, seed)
        camera, rgb, mask, gt = view.camera, view.rgb, view.mask, view.subject.params
        noisy = perturb_params(body, gt, rng, scale=1.0)
        with torch.no_grad():
            gt_v = body(gt).vertices[0].numpy()
            noisy_v = body(noisy).vertices[0].numpy()
        before.append(100 * float(np.linalg.norm(noisy_v - gt_v, axis=1).mean()))
        for value in values:
            loop = dataclasses.replace(RefineSettings(), lambda_silhouette=float(value))
            if lambda_normal is not None:
                loop = dataclasses.replace(loop, lambda_normal=float(lambda_normal))
            refined = refine_with_networks(body, noisy, camera, rgb, mask, net, loop)
            after[value].append(100 * float(np.linalg.norm(refined.vertices - gt_v,
                                                           axis=1).mean()))
    means = {str(v): round(float(np.mean(after[v])), 3) for v in values}
    best = min(values, key=lambda v: float(np.mean(after[v])))
    return {
        "bench": "refine_tune", "split": "val", "frames": subjects,
        "lambda_normal": RefineSettings().lambda_normal if lambda_normal is None
        else lambda_normal,
        "body_err_before_cm": round(float(np.mean(before)), 3),
        "body_err_after_cm_by_lambda_silhouette": means,
        "per_frame_after_cm": {str(v): [round(x, 2) for x in after[v]] for v in values},
        "best_lambda_silhouette": best,
        "default_lambda_silhouette": RefineSettings().lambda_silhouette,
    }
