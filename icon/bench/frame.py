"""``python -m icon.bench frame``: the per-frame chain on held-out synthetic people, from
perturbed bodies, with and without the refinement loop.

``subjects`` subjects of each test split (test-fp, test-nfp), one 512^2 view each. The
ground-truth body is perturbed at the paper's full scale
(:func:`icon.body.perturb.perturb_params`: pose += 0.15 mu rad, anny shape += 0.125 mu);
then:

- no loop: the packaged normal networks predict the clothed normals from the image and the
  perturbed body; the packaged implicit function reconstructs from that body and those
  normals;
- loop: :func:`icon.refine.infer.refine_with_networks` (default
  :class:`~icon.refine.loop.RefineSettings`: 20 iterations at 256^2, front and back terms,
  the targets and their weight as ``loop_normals`` / ``lambda_normal`` say) refines the
  body first; final normals at 512^2; reconstruction; then
  cleaning (:func:`icon.post.clean.clean_mesh`, default settings) and vertex colours.

Figures (last line, JSON): ``body_err_before_cm`` / ``body_err_after_cm``: mean per-vertex
distance of the body mesh to the ground-truth body (same topology), cm;
``chamfer_cm_noloop`` / ``chamfer_cm_loop`` / ``p2s_cm_loop`` of the cleaned meshes
(both the same way) against the ground-truth clothed mesh
(:func:`icon.metrics.surface.surface_metrics`); ``normal_err_loop``: the paper's normal
error (:func:`icon.metrics.normals.normal_error`, 4 views at 512^2);
``sec_per_frame``: segmentation (MediaPipe on the render) + landmarks and body fit (one
frame) + refinement + reconstruction + cleaning + colours, i.e. the whole chain's
compute (the fit's result is timed only: the loop starts from the perturbed body so that
its starting error is controlled).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch

from icon.body import load_body_model
from icon.body.perturb import perturb_params
from icon.hps.fit import fit_frames
from icon.hps.landmarks import create_pose, detect_landmarks, observation_from
from icon.implicit.features import View
from icon.implicit.reconstruct import reconstruct
from icon.implicit.train import load_implicit
from icon.metrics.normals import normal_error
from icon.metrics.surface import surface_metrics
from icon.normals.predict import load_normals
from icon.post.clean import clean_mesh
from icon.post.colour import vertex_colours
from icon.refine.infer import refine_with_networks
from icon.refine.loop import RefineSettings
from icon.segment import create_segmenter
from icon.synth.generate import subject_views


def add_arguments(parser) -> None:
    parser.add_argument("--subjects", type=int, default=3, help="subjects per test split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loop-normals", dest="loop_normals", choices=("prior", "noprior"),
                        default=None, help="the loop's target networks (default: "
                        "RefineSettings')")
    parser.add_argument("--lambda-normal", dest="lambda_normal", type=float, default=None,
                        help="weight of the normal terms (default: RefineSettings')")
    parser.add_argument("--iterations", type=int, default=None,
                        help="the loop's iterations (default: RefineSettings')")


def run(subjects: int = 3, seed: int = 0, loop_normals: str | None = None,
        lambda_normal: float | None = None, iterations: int | None = None) -> dict:
    body = load_body_model("anny")
    faces = body.faces.numpy()
    net, implicit = load_normals(), load_implicit()
    loop_settings = RefineSettings()
    if loop_normals is not None:
        loop_settings = dataclasses.replace(loop_settings, loop_normals=loop_normals)
    if lambda_normal is not None:
        loop_settings = dataclasses.replace(loop_settings, lambda_normal=float(lambda_normal))
    if iterations is not None:
        loop_settings = dataclasses.replace(loop_settings, iterations=int(iterations))
    noloop_settings = RefineSettings(iterations=1, optimize=(), patience=None)
    rng = np.random.default_rng(seed)
    pose = create_segmenter()
    lm_pose = create_pose()
    rows: dict[str, list[float]] = {}

    def add(key: str, value: float) -> None:
        rows.setdefault(key, []).append(float(value))

    for split in ("test-fp", "test-nfp"):
        for index in range(subjects):
            view, = subject_views(body, split, index, seed)
            subject, camera, rgb, mask = view.subject, view.camera, view.rgb, view.mask
            gt = subject.params
            noisy = perturb_params(body, gt, rng, scale=1.0)
            with torch.no_grad():
                gt_v = body(gt).vertices[0].numpy()
                noisy_v = body(noisy).vertices[0].numpy()
            gt_mesh = (subject.mesh_vertices, subject.mesh_faces)

            t0 = time.perf_counter()
            pose.process(rgb)  # segmentation (the segment stage's model call)
            t_seg = time.perf_counter() - t0
            t0 = time.perf_counter()
            lm = detect_landmarks(rgb, pose=lm_pose)
            if lm is not None:
                fit_frames(body, [observation_from(lm, mask)], video=False)
            t_fit = time.perf_counter() - t0

            plain = refine_with_networks(body, noisy, camera, rgb, mask, net, noloop_settings)
            rec0 = reconstruct(implicit, plain.vertices, faces,
                               View(camera, plain.cloth_front, plain.cloth_back))
            clean0 = clean_mesh(rec0.vertices, rec0.faces)  # scored as the loop's: cleaned
            add("chamfer_noloop",
                surface_metrics(gt_mesh, (clean0.vertices, clean0.faces)).chamfer_cm)

            t0 = time.perf_counter()
            refined = refine_with_networks(body, noisy, camera, rgb, mask, net, loop_settings)
            t_refine = time.perf_counter() - t0
            t0 = time.perf_counter()
            rec = reconstruct(implicit, refined.vertices, faces,
                              View(camera, refined.cloth_front, refined.cloth_back))
            t_rec = time.perf_counter() - t0
            t0 = time.perf_counter()
            clean = clean_mesh(rec.vertices, rec.faces)
            t_clean = time.perf_counter() - t0
            t0 = time.perf_counter()
            vertex_colours(clean.vertices, clean.faces, rgb, camera, mask)
            t_colour = time.perf_counter() - t0

            m = surface_metrics(gt_mesh, (clean.vertices, clean.faces))
            add("chamfer_loop", m.chamfer_cm)
            add("p2s_loop", m.p2s_cm)
            add("normal_err_loop", normal_error(*gt_mesh, clean.vertices, clean.faces))
            add("body_before", 100 * np.linalg.norm(noisy_v - gt_v, axis=1).mean())
            add("body_after", 100 * np.linalg.norm(refined.vertices - gt_v, axis=1).mean())
            add("iterations", refined.result.iterations)
            add("sec", t_seg + t_fit + t_refine + t_rec + t_clean + t_colour)
            for key, value in (("seg", t_seg), ("fit", t_fit), ("refine", t_refine),
                               ("reconstruct", t_rec), ("clean", t_clean),
                               ("colour", t_colour)):
                add(f"sec_{key}", value)
    pose.close()
    lm_pose.close()

    def mean(key: str, digits: int = 3) -> float:
        return round(float(np.mean(rows[key])), digits)

    return {
        "bench": "frame", "subjects_per_split": subjects, "frames": len(rows["sec"]),
        "loop_normals": loop_settings.loop_normals, "lambda_normal": loop_settings.lambda_normal,
        "body_err_before_cm": mean("body_before"), "body_err_after_cm": mean("body_after"),
        "chamfer_cm_noloop": mean("chamfer_noloop"), "chamfer_cm_loop": mean("chamfer_loop"),
        "p2s_cm_loop": mean("p2s_loop"), "normal_err_loop": mean("normal_err_loop", 4),
        "iterations": mean("iterations", 1),
        "sec_per_frame": mean("sec", 2),
        "sec_breakdown": {k[4:]: mean(k, 2) for k in rows if k.startswith("sec_")},
        "targets": {"body_err_after_cm": "<= 0.75 x body_err_before_cm",
                    "chamfer_cm_loop": "<= 0.9 x chamfer_cm_noloop", "sec_per_frame": 6},
    }
