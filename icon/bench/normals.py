"""``python -m icon.bench normals``: the normal networks on held-out synthetic people.

``subjects`` subjects of each test split (test-fp: training pose families; test-nfp: held-out
families), ``views`` views each (3: 120 degrees apart, so that no view's back is another
view's front), rendered at 512^2 by the synthetic-data generator (the
same subjects as the test shards of seed 0). Mean angle (degrees) between predicted and
ground-truth clothed normals inside the ground-truth mask, averaged over images:

- ``err_*``: the packaged G_front / G_back given the ground-truth body's normal maps;
- ``baseline_*``: copying the body's normals (where the body does not cover a pixel of
  the person, the normal facing that side's camera: :func:`icon.normals.train.copy_body`);
- ``noprior_*``: the same design trained without the body input (ICON_N-dagger);
- ``*_perturbed``: the same with the body perturbed at the paper's full scale
  (:func:`icon.body.perturb.perturb_params`), as a fit would give;
- ``*_filled``: that perturbed body also fattened into its clothes
  (:func:`icon.body.perturb.fill_clothes` at fraction 1): a fit to the clothed silhouette
  fills loose clothes, which the body under them does not;
- ``mirror_*`` (with ``--mirror``): the same predictions averaged with those of the
  mirrored inputs (:func:`icon.normals.predict.predict_normals_torch`, ``mirror``), and
  ``infer_ms_mirror`` their time;
- ``pattern_leak_front_deg`` / ``_back_deg`` (``noprior_pattern_leak_*`` for the image-only
  pair): the mean angle inside the mask between the prediction from the image (true body)
  and from the same image with an albedo pattern painted over the person
  (:func:`pattern_leak_deg`): 0 for networks that read prints as prints, not as folds;
- ``infer_ms``: G_front + G_back on one 512^2 image (median of ``repeats``), float32;
  ``infer_ms_bf16`` with bfloat16 autocast where the CPU supports it (else null).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.body.perturb import clothes_gap, fill_clothes, perturb_params
from icon.device import bf16_supported
from icon.normals.data import PATTERN_KINDS, decode_maps, paint_pattern
from icon.normals.losses import angular_error_deg
from icon.normals.predict import load_normals, predict_normals_torch
from icon.normals.train import copy_body
from icon.render.raycast import RayCaster
from icon.synth.generate import (
    SynthSettings,
    data_settings,
    subject_views,
    synthetic_data_arguments,
)


def add_arguments(parser) -> None:
    synthetic_data_arguments(parser)
    parser.add_argument("--normals", dest="normals_checkpoint", default=None,
                        help="G_front / G_back checkpoint (default: the packaged one)")
    parser.add_argument("--noprior", dest="noprior_checkpoint", default=None,
                        help="the image-only pair's checkpoint (default: the packaged one)")
    parser.add_argument("--subjects", type=int, default=4, help="subjects per split")
    parser.add_argument("--splits", nargs="+", default=["test-fp", "test-nfp"],
                        help="splits to measure (val: for choosing settings)")
    parser.add_argument("--mirror", action="store_true",
                        help="also score the mirror-averaged predictions (mirror_* figures)")


def pattern_leak_deg(net, rgb: torch.Tensor, mask: torch.Tensor, body_front: torch.Tensor | None,
                     body_back: torch.Tensor | None, seed: int) -> tuple[float, float]:
    """How much an albedo pattern painted over the person moves the predicted normals.

    Args:
        net: a :class:`~icon.normals.model.NormalPair`.
        rgb: (1, 3, H, W) in [0, 1]; mask: (1, 1, H, W); body maps (1, 3, H, W) or None.
        seed: the pattern (:func:`icon.normals.data.paint_pattern`, kind
            ``PATTERN_KINDS[seed % 4]``, drawn from ``default_rng(seed)``).

    Returns:
        mean angles (degrees) inside the mask between the two predictions, front and back.
    """
    image = np.moveaxis(rgb[0].numpy(), 0, -1)
    painted = paint_pattern(image, mask[0, 0].numpy() > 0.5, np.random.default_rng(seed),
                            kind=PATTERN_KINDS[seed % len(PATTERN_KINDS)])
    painted_t = torch.from_numpy(np.moveaxis(painted, -1, 0).copy())[None]
    plain = predict_normals_torch(net, rgb, mask, body_front, body_back)
    other = predict_normals_torch(net, painted_t, mask, body_front, body_back)
    return tuple(float(angular_error_deg(a, b, mask)) for a, b in zip(plain, other, strict=True))


def run(subjects: int = 4, views: int = 3, seed: int = 0, repeats: int = 15,
        cloth: str | None = None, look: str | None = None,
        normals_checkpoint: str | None = None, noprior_checkpoint: str | None = None,
        splits: tuple[str, ...] | list[str] = ("test-fp", "test-nfp"),
        mirror: bool = False) -> dict:
    body = load_body_model("anny")
    faces = body.faces.numpy()
    nets = {"prior": load_normals(normals_checkpoint, variant="prior"),
            "noprior": load_normals(noprior_checkpoint, variant="noprior")}
    settings = SynthSettings(views=views, **data_settings(cloth, look))
    rng = np.random.default_rng(seed)
    errs: dict[str, list[float]] = {}
    per_split: dict[str, dict[str, list[float]]] = {}
    example = None

    def add(key: str, split: str, value: float) -> None:
        errs.setdefault(key, []).append(value)
        per_split.setdefault(split, {}).setdefault(key, []).append(value)

    for split in splits:
        for index in range(subjects):
            rendered = subject_views(body, split, index, seed, settings)
            params = BodyParams.from_numpy(rendered[0].subject.meta["body_params"])
            noisy = perturb_params(body, params, rng, scale=1.0)
            with torch.no_grad():
                noisy_verts = body(noisy).vertices[0].numpy()
            subject = rendered[0].subject
            filled_verts = fill_clothes(noisy_verts, faces, clothes_gap(
                subject.body_vertices, faces, subject.mesh_vertices, subject.mesh_faces), 1.0)
            for view in rendered:
                images, camera = view.images, view.camera
                nf, nb = RayCaster(noisy_verts, faces, size=camera.image_size).render_pair(camera)
                ff, fb = RayCaster(filled_verts, faces, size=camera.image_size).render_pair(camera)
                t = torch.from_numpy
                rgb = t(np.moveaxis(images["rgb"].astype(np.float32) / 255.0, -1, 0))[None]
                mask = t((images["mask"] > 127).astype(np.float32))[None, None]
                target = {s: t(decode_maps(images[f"normal_{s}"]))[None] for s in ("front", "back")}
                bodies = {"": {s: t(decode_maps(images[f"body_normal_{s}"]))[None]
                               for s in ("front", "back")},
                          "_perturbed": {"front": t(decode_maps(nf.normal_rgb()))[None],
                                         "back": t(decode_maps(nb.normal_rgb()))[None]},
                          "_filled": {"front": t(decode_maps(ff.normal_rgb()))[None],
                                      "back": t(decode_maps(fb.normal_rgb()))[None]}}
                for suffix, b in bodies.items():
                    for side in ("front", "back"):
                        add(f"baseline_{side}_deg{suffix}", split, float(angular_error_deg(
                            copy_body(b[side], side), target[side], mask)))
                    for name, net in nets.items():
                        if name == "noprior" and suffix:
                            continue  # no body input: perturbing it changes nothing
                        prefix = "err" if name == "prior" else "noprior"
                        for mirrored in (False, True)[:1 + mirror]:
                            front, back = predict_normals_torch(net, rgb, mask, b["front"],
                                                                b["back"], mirror=mirrored)
                            for side, pred in (("front", front), ("back", back)):
                                add(f"{'mirror_' * mirrored}{prefix}_{side}_deg{suffix}", split,
                                    float(angular_error_deg(pred, target[side], mask)))
                seed = len(errs["err_front_deg"])
                for name, net in nets.items():
                    leak = pattern_leak_deg(net, rgb, mask, bodies[""]["front"],
                                            bodies[""]["back"], seed)
                    for side, value in zip(("front", "back"), leak, strict=True):
                        add(f"{'noprior_' * (name == 'noprior')}pattern_leak_{side}_deg",
                            split, value)
                if example is None:
                    example = (rgb, mask, bodies[""]["front"], bodies[""]["back"])

    net = nets["prior"]
    infer = {}
    for precision, mirrored in (("fp32", False), ("bf16", False), ("fp32", True))[:2 + mirror]:
        key = precision + "_mirror" * mirrored
        if precision == "bf16" and not bf16_supported("cpu"):
            infer[key] = None
            continue
        predict_normals_torch(net, *example, precision=precision, mirror=mirrored)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            predict_normals_torch(net, *example, precision=precision, mirror=mirrored)
            times.append(time.perf_counter() - t0)
        infer[key] = round(1000 * float(np.median(times)), 1)

    out = {"bench": "normals", "subjects_per_split": subjects, "views": views,
           "images": len(errs["err_front_deg"])}
    for key, values in errs.items():
        out[key] = round(float(np.mean(values)), 2)
    for split, d in per_split.items():
        for key in ("err_front_deg", "err_back_deg", "baseline_front_deg", "baseline_back_deg"):
            out[f"{key}_{split.split('-')[-1]}"] = round(float(np.mean(d[key])), 2)
    for prefix in ("", "mirror_")[:1 + mirror]:
        for suffix in ("", "_perturbed", "_filled"):
            for side in ("front", "back"):
                out[f"{prefix}ratio_{side}{suffix}"] = round(
                    out[f"{prefix}err_{side}_deg{suffix}"]
                    / out[f"baseline_{side}_deg{suffix}"], 3)
    out["normals_checkpoint"] = normals_checkpoint or "packaged"
    out["noprior_checkpoint"] = noprior_checkpoint or "packaged"
    out["infer_ms"] = infer["fp32"]
    out["infer_ms_bf16"] = infer["bf16"]
    if mirror:
        out["infer_ms_mirror"] = infer["fp32_mirror"]
    out["splits"] = list(splits)
    out["targets"] = {"ratio_front": 0.7, "ratio_back": 0.8, "infer_ms": 500}
    return out
