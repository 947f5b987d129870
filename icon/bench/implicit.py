"""``python -m icon.bench implicit``: the implicit reconstruction on held-out synthetic people.

``subjects`` subjects (5) of each test split (test-fp and test-nfp), one view each at 512^2,
reconstructed from the ground-truth body and the ground-truth clothed normal maps with the
packaged implicit function (ICON's feature plus the silhouette channels), meshed at 256
coarse-to-fine, and compared with the ground-truth clothed mesh (:mod:`icon.metrics`:
Chamfer and P2S in cm, 20,000 points per surface). ``chamfer_cm_body_only`` scores the
naked body itself as the answer.
``chamfer_cm_prednormals``: the same with the clothed normals predicted by the packaged
normal networks from the image and the ground-truth body.
``extract_s`` and ``queries`` are for one mesh at 256 (mean).

``chamfer_cm_fitted``: what a user gets, from the body the pipeline itself fits to the
render (:func:`icon.normals.fitted.fit_views`: MediaPipe's mask and landmarks, the anny fit;
no refinement loop), carried into the subject's frame through the cameras with the
centroid depth of the true body (an orthographic image does not see it; no ICP), and the
normals predicted from it; ``chamfer_cm_fitted_body`` is that body alone and
``clothing_gain_cm_fitted`` the difference (body minus clothed: what the clothes add, the
synthetic analogue of ``python -m icon.bench real``'s ``real_clothing_gain_cm``). Subjects
the fit fails on are counted in ``fit_failures`` and left out of these means.

``--splits val`` measures on the validation split (where choices are made); ``--implicit``
scores another checkpoint than the packaged one; ``--reconstruct KEY=VALUE ...`` replaces
settings of the workflow's ``reconstruct`` section (:class:`~icon.stages.reconstruct.
ReconstructSettings`) for every mesh.

The ``_loose`` / ``_tight`` figures split the subjects by their clothes: loose ones wear a
garment with a leg-bridging volume (skirt, dress or coat: :func:`wears_flared`), whose
surface can lie far from the body along the camera ray, where ICON's local features say
least about it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from icon.body import load_body_model
from icon.hps.observe import fit_overrides, settings_of
from icon.implicit.features import View
from icon.implicit.reconstruct import reconstruct
from icon.implicit.train import load_implicit, predicted_view
from icon.metrics.surface import surface_metrics
from icon.normals.fitted import fit_views
from icon.normals.predict import load_normals
from icon.stages.reconstruct import ReconstructSettings
from icon.synth.generate import (
    SynthSettings,
    data_settings,
    subject_views,
    synthetic_data_arguments,
)

SPLITS = ("test-fp", "test-nfp")


def add_arguments(parser) -> None:
    synthetic_data_arguments(parser)
    parser.add_argument("--subjects", type=int, default=5, help="subjects per split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--splits", type=lambda t: tuple(t.split(",")), default=SPLITS,
                        help="comma-separated synth splits (default test-fp,test-nfp)")
    parser.add_argument("--implicit", default=None,
                        help="an implicit.pt to score (default: the packaged one)")
    parser.add_argument("--reconstruct", dest="reconstruct_settings", nargs="+", default=None,
                        metavar="KEY=VALUE",
                        help="reconstruction settings in place of the workflow's (keys of "
                             "its reconstruct section, e.g. depth_carve_m=0.04)")


def wears_flared(garments: list[dict]) -> bool:
    """Whether an outfit (a subject's ``meta["garments"]``) has a skirt-like volume
    (``flare_m`` > 0: skirt, dress, coat)."""
    return any(float(g.get("flare_m", 0.0)) > 0 for g in garments)


def _mean(values) -> float | None:
    return round(float(np.mean(values)), 3) if len(values) else None


def run(subjects: int = 5, seed: int = 0, cloth: str | None = None,
        look: str | None = None, splits: tuple[str, ...] = SPLITS,
        implicit: str | None = None,
        reconstruct_settings: list[str] | dict | None = None) -> dict:
    overrides = fit_overrides(reconstruct_settings)
    rec_kw = dataclasses.asdict(settings_of(ReconstructSettings, overrides))
    body = load_body_model("anny")
    faces = body.faces.numpy()
    settings = SynthSettings(views=1, **data_settings(cloth, look))
    model = load_implicit(implicit)
    normals = load_normals()
    rows = {"chamfer": [], "p2s": [], "body_chamfer": [], "seconds": [], "queries": [],
            "pred_chamfer": [], "loose": []}
    per_split, seen = {}, []
    for split in splits:
        split_rows = []
        for index in range(subjects):
            synthetic, = subject_views(body, split, index, seed, settings)
            subject, images = synthetic.subject, synthetic.images
            with torch.no_grad():
                verts = body(subject.params).vertices[0].numpy()
            view = View.from_encoded(synthetic.camera, images["normal_front"],
                                     images["normal_back"])
            rec = reconstruct(model, verts, faces, view, **rec_kw)
            gt = (subject.mesh_vertices, subject.mesh_faces)
            m = surface_metrics(gt, (rec.vertices, rec.faces))
            pview = predicted_view(normals, images["rgb"], images["mask"] > 127, verts, faces,
                                   view.camera)
            prec = reconstruct(model, verts, faces, pview, **rec_kw)
            rows["pred_chamfer"].append(surface_metrics(gt, (prec.vertices, prec.faces)).chamfer_cm)
            b = surface_metrics(gt, (verts, faces))
            rows["chamfer"].append(m.chamfer_cm)
            rows["p2s"].append(m.p2s_cm)
            rows["body_chamfer"].append(b.chamfer_cm)
            rows["seconds"].append(rec.seconds)
            rows["queries"].append(rec.queries)
            rows["loose"].append(wears_flared(subject.meta["garments"]))
            split_rows.append(m.chamfer_cm)
            seen.append((images["rgb"], images["mask"] > 127, view.camera, verts, gt))
        per_split[split] = round(float(np.mean(split_rows)), 3)
    loose = np.asarray(rows["loose"], dtype=bool)
    fitted = {"chamfer": [], "body": [], "loose": []}
    fits = fit_views([x[0] for x in seen], [x[2] for x in seen], [x[3] for x in seen],
                     body=body)
    for (rgb, mask, camera, _, gt), (fit, _), is_loose in zip(seen, fits, loose, strict=True):
        if fit is None:
            continue
        fview = predicted_view(normals, rgb, mask, fit, faces, camera)
        frec = reconstruct(model, fit, faces, fview, **rec_kw)
        fitted["chamfer"].append(surface_metrics(gt, (frec.vertices, frec.faces)).chamfer_cm)
        fitted["body"].append(surface_metrics(gt, (fit, faces)).chamfer_cm)
        fitted["loose"].append(is_loose)

    def by_clothes(key: str, want: bool) -> float | None:
        return _mean(np.asarray(rows[key])[loose == want])

    fit_loose = np.asarray(fitted["loose"], dtype=bool)
    fit_gain = np.asarray(fitted["body"]) - np.asarray(fitted["chamfer"])
    return {
        "bench": "implicit", "subjects_per_split": subjects, "splits": list(splits),
        "implicit_checkpoint": implicit or "packaged", "reconstruct_overrides": overrides,
        "chamfer_cm_gtnormals": round(float(np.mean(rows["chamfer"])), 3),
        "p2s_cm_gtnormals": round(float(np.mean(rows["p2s"])), 3),
        **({"chamfer_cm_gtnormals_fp": per_split["test-fp"],
            "chamfer_cm_gtnormals_nfp": per_split["test-nfp"]} if tuple(splits) == SPLITS
           else {f"chamfer_cm_gtnormals_{k}": v for k, v in per_split.items()}),
        "chamfer_cm_prednormals": round(float(np.mean(rows["pred_chamfer"])), 3),
        "chamfer_cm_body_only": round(float(np.mean(rows["body_chamfer"])), 3),
        "loose_subjects": int(loose.sum()),
        "chamfer_cm_gtnormals_loose": by_clothes("chamfer", True),
        "chamfer_cm_gtnormals_tight": by_clothes("chamfer", False),
        "chamfer_cm_body_only_loose": by_clothes("body_chamfer", True),
        "chamfer_cm_body_only_tight": by_clothes("body_chamfer", False),
        "chamfer_cm_gtnormals_per_subject": [round(float(c), 3) for c in rows["chamfer"]],
        "chamfer_cm_fitted": _mean(fitted["chamfer"]),
        "chamfer_cm_fitted_body": _mean(fitted["body"]),
        "clothing_gain_cm_fitted": _mean(fit_gain),
        "clothing_gain_cm_fitted_loose": _mean(fit_gain[fit_loose]),
        "clothing_gain_cm_fitted_tight": _mean(fit_gain[~fit_loose]),
        "chamfer_cm_fitted_per_subject": [round(float(c), 3) for c in fitted["chamfer"]],
        "fit_failures": len(seen) - len(fitted["chamfer"]),
        "extract_s": round(float(np.mean(rows["seconds"])), 2),
        "queries": int(np.mean(rows["queries"])),
        "targets": {"chamfer_cm_gtnormals": 0.6, "extract_s": 8, "queries": 2.5e6},
    }
