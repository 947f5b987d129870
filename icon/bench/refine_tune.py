"""``python -m icon.bench refine_tune``: choose the refinement loop's weights and its target
networks on the VALIDATION split, so that the ``frame`` benchmark (test splits) is not tuned
on itself.

``subjects`` val subjects (training pose families, people never used for training: the
val stream), one 512^2 view each; the ground-truth body is perturbed at the paper's full
scale exactly as in :mod:`icon.bench.frame` (same perturbation, its own seed). For every
value of ``lambda_silhouette`` the loop (:func:`icon.refine.infer.refine_with_networks`,
default :class:`~icon.refine.loop.RefineSettings` otherwise) refines the same perturbed
bodies with the normal terms at every weight of ``lambda_normals`` (default the settings')
and without them (``lambda_normal`` 0: the silhouette alone). ``loop_normals`` picks the
networks whose predictions are the loop's targets: ``prior`` (G_front / G_back, which
read the body they are given) or ``noprior`` (the image-only pair, predicted once).
Figure: mean per-vertex body error to the ground-truth body, cm (the quantity the loop
improves; the implicit reconstruction follows the body).

``--iterations 10 20 30 40 50`` also scores the body after each of those numbers of loop
iterations (``body_err_by_iterations_cm``, per pair of weights), from one run of the
largest: the loop has no schedule that depends on its length, so the body after k
iterations of a longer run is the body a k-iteration run returns (its snapshots,
:attr:`~icon.refine.loop.RefineSettings.snapshot_every`).

``--first N`` starts at val frame N: frames N.. get the same perturbations as in a run
from 0, so a further batch extends an earlier one.

``--clothed`` (with ``--iterations``) also reconstructs the clothed surface from the body
after each of those lengths, at the default weights (final normals predicted from that
body as :func:`~icon.refine.infer.refine_with_networks` does, the packaged implicit
function, default reconstruction and cleaning) and scores its Chamfer distance to the
ground-truth clothed mesh (``chamfer_cm_by_iterations``): what the user gets, which the
body's vertex error does not measure (a body that swells into the clothed silhouette is
further from the true body but can be a better scaffold for the clothes).

Last line: ``body_err_normals_cm`` / ``body_err_no_normals_cm`` at the default weights
(``lambda_normal`` the default's when it is among ``lambda_normals``, else the first), the
error of every pair of weights (``body_err_cm``), and the best pair with normals
(``best_lambda_silhouette``, ``best_lambda_normal``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

VALUES = (40.0, 160.0)


def add_arguments(parser) -> None:
    parser.add_argument("--subjects", type=int, default=8, help="val frames")
    parser.add_argument("--first", type=int, default=0,
                        help="index of the first val frame (a further batch of frames)")
    parser.add_argument("--values", type=float, nargs="+", default=list(VALUES),
                        help="lambda_silhouette values to try")
    parser.add_argument("--lambda-normals", dest="lambda_normals", type=float, nargs="+",
                        default=None, help="weights of the normal terms to try (default: "
                        "RefineSettings')")
    parser.add_argument("--loop-normals", dest="loop_normals", choices=("prior", "noprior"),
                        default=None, help="the loop's target networks (default: the "
                        "workflow's refine.loop_normals)")
    parser.add_argument("--loop-checkpoint", dest="loop_checkpoint", default=None,
                        help="the image-only pair for --loop-normals noprior (default: the "
                        "packaged normals_noprior.pt)")
    parser.add_argument("--uncovered", type=float, nargs="+", default=None,
                        help="uncovered_weight values to try (default: RefineSettings')")
    parser.add_argument("--iterations", type=int, nargs="+", default=None,
                        help="also score the body after these numbers of loop iterations")
    parser.add_argument("--clothed", action="store_true",
                        help="with --iterations: also score the clothed reconstruction")
    parser.add_argument("--seed", type=int, default=0)


def run(subjects: int = 8, values: tuple[float, ...] = VALUES, seed: int = 0,
        lambda_normals: tuple[float, ...] | None = None, loop_normals: str | None = None,
        loop_checkpoint: str | None = None,
        iterations: tuple[int, ...] | None = None, clothed: bool = False,
        uncovered: tuple[float, ...] | None = None, first: int = 0) -> dict:
    # lazy: `python -m icon.bench` imports every bench for its --help; only a run needs these
    from icon.body import load_body_model
    from icon.body.anny_body import example_params
    from icon.body.perturb import perturb_params
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.implicit.train import load_implicit
    from icon.metrics.surface import surface_metrics
    from icon.normals.predict import load_normals, predict_from_body
    from icon.post.clean import clean_mesh
    from icon.refine.infer import refine_with_networks
    from icon.refine.loop import RefineSettings
    from icon.synth.generate import subject_views

    defaults = RefineSettings()
    loop_normals = loop_normals or defaults.loop_normals
    values = tuple(float(v) for v in values)
    if defaults.lambda_silhouette not in values:
        values = (*values, defaults.lambda_silhouette)
    lambda_normals = tuple(float(v) for v in (lambda_normals or (defaults.lambda_normal,)))
    weights = (*lambda_normals, 0.0)
    uncovered = tuple(float(u) for u in (uncovered or (defaults.uncovered_weight,)))
    main_uncovered = defaults.uncovered_weight if defaults.uncovered_weight in uncovered \
        else uncovered[0]
    lengths = {}
    if iterations:
        counts = sorted({int(k) for k in iterations})
        if counts[0] < 1:
            raise ValueError(f"--iterations must be >= 1, got {counts[0]}")
        lengths = {"iterations": counts[-1], "snapshot_every": int(np.gcd.reduce(counts))}
    by_length: dict[tuple[float, float, float], dict[int, list[float]]] = {}
    if clothed and not lengths:
        raise ValueError("--clothed scores the lengths of --iterations: give them")
    implicit = load_implicit() if clothed else None
    chamfer: dict[tuple[float, int], list[float]] = {}  # (uncovered, length)
    body = load_body_model("anny")
    faces = body.faces.numpy()
    net = load_normals()
    loop_net = load_normals(loop_checkpoint) if loop_checkpoint and loop_normals == "noprior" \
        else None  # None: refine_with_networks picks by loop_normals
    rng = np.random.default_rng(seed + 1000)  # not the frame bench's perturbation stream
    before: list[float] = []
    after: dict[tuple[float, float, float], list[float]] = {}
    if first < 0:
        raise ValueError(f"--first must be >= 0, got {first}")
    for _ in range(first):  # the skipped frames' draws (their count depends on shapes only)
        perturb_params(body, example_params(body), rng, scale=1.0)
    for index in range(first, first + subjects):
        view, = subject_views(body, "val", index, seed)
        camera, rgb, mask, gt = view.camera, view.rgb, view.mask, view.subject.params
        noisy = perturb_params(body, gt, rng, scale=1.0)
        with torch.no_grad():
            gt_v = body(gt).vertices[0].numpy()
            noisy_v = body(noisy).vertices[0].numpy()
        before.append(100 * float(np.linalg.norm(noisy_v - gt_v, axis=1).mean()))
        for value, normal, unc in ((v, n, u) for v in values for n in weights
                                   for u in uncovered):
            loop = dataclasses.replace(defaults, lambda_silhouette=value,
                                       lambda_normal=normal, uncovered_weight=unc,
                                       loop_normals=loop_normals, **lengths)
            refined = refine_with_networks(body, noisy, camera, rgb, mask, net, loop,
                                           loop_net=loop_net)
            after.setdefault((value, normal, unc), []).append(
                100 * float(np.linalg.norm(refined.vertices - gt_v, axis=1).mean()))
            if lengths:
                res = refined.result
                taken = dict(zip(res.snapshot_iterations, res.snapshots, strict=True))
                for k in counts:  # a run stopped early returns its last body
                    v = taken.get(k, res.snapshots[-1])
                    by_length.setdefault((value, normal, unc), {}).setdefault(k, []).append(
                        100 * float(np.linalg.norm(v - gt_v, axis=1).mean()))
                    if clothed and value == defaults.lambda_silhouette and \
                            normal == defaults.lambda_normal:
                        v = v.astype(np.float64)
                        maps = predict_from_body(net, rgb, mask, v, faces, camera,
                                                 mirror=loop.mirror_normals)
                        rec = reconstruct(implicit, v, faces, View(camera, *maps))
                        cleaned = clean_mesh(rec.vertices, rec.faces)
                        chamfer.setdefault((unc, k), []).append(surface_metrics(
                            (view.subject.mesh_vertices, view.subject.mesh_faces),
                            (cleaned.vertices, cleaned.faces)).chamfer_cm)
        print(f"val frame {index}: before {before[-1]:.2f} cm, after " + ", ".join(
            f"{'/'.join(f'{x:g}' for x in k)} {v[-1]:.2f}" for k, v in after.items()),
            flush=True)

    def mean(value: float, normal: float, unc: float = main_uncovered) -> float:
        return round(float(np.mean(after[(value, normal, unc)])), 3)

    def label(key: tuple[float, float, float]) -> str:
        text = f"silhouette {key[0]:g}, normal {key[1]:g}"
        return text if uncovered == (defaults.uncovered_weight,) else \
            f"{text}, uncovered {key[2]:g}"

    def clothed_label(key: tuple[float, int]) -> str:
        return str(key[1]) if uncovered == (defaults.uncovered_weight,) else \
            f"uncovered {key[0]:g}, {key[1]}"

    best = min(((v, n, u) for v in values for n in lambda_normals for u in uncovered),
               key=lambda k: mean(*k))
    default = defaults.lambda_silhouette
    main = defaults.lambda_normal if defaults.lambda_normal in lambda_normals \
        else lambda_normals[0]
    return {
        "bench": "refine_tune", "split": "val", "frames": subjects, "first_frame": first,
        "loop_normals": loop_normals, "loop_checkpoint": loop_checkpoint or "packaged",
        "lambda_normal": main,
        "body_err_before_cm": round(float(np.mean(before)), 3),
        "body_err_normals_cm": mean(default, main),
        "body_err_no_normals_cm": mean(default, 0.0),
        "uncovered_weight": main_uncovered,
        "body_err_cm": {label(k): mean(*k) for k in after},
        "per_frame_after_cm": {label(k): [round(x, 2) for x in v] for k, v in after.items()},
        "body_err_by_iterations_cm": {
            label(k): {str(n): round(float(np.mean(e)), 3) for n, e in d.items()}
            for k, d in by_length.items()},
        "chamfer_cm_by_iterations": {clothed_label(k): round(float(np.mean(e)), 3)
                                     for k, e in chamfer.items()},
        "per_frame_chamfer_cm": {clothed_label(k): [round(float(x), 2) for x in e]
                                 for k, e in chamfer.items()},
        "best_lambda_silhouette": best[0], "best_lambda_normal": best[1],
        "best_uncovered_weight": best[2],
        "default_lambda_silhouette": default, "default_lambda_normal": defaults.lambda_normal,
        "targets": {"body_err_normals_cm": "<= 0.9 x body_err_no_normals_cm and <= 7"},
    }
