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

The ``_loose`` / ``_tight`` figures split the subjects by their clothes: loose ones wear a
garment with a leg-bridging volume (skirt, dress or coat: :func:`wears_flared`), whose
surface can lie far from the body along the camera ray, where ICON's local features say
least about it.
"""

from __future__ import annotations

import numpy as np
import torch

from icon.bench import data_settings
from icon.bench import synthetic_data_arguments as add_arguments  # noqa: F401  (the CLI's)


def wears_flared(garments: list[dict]) -> bool:
    """Whether an outfit (a subject's ``meta["garments"]``) has a skirt-like volume
    (``flare_m`` > 0: skirt, dress, coat)."""
    return any(float(g.get("flare_m", 0.0)) > 0 for g in garments)


def _mean(values) -> float | None:
    return round(float(np.mean(values)), 3) if len(values) else None


def run(subjects: int = 5, seed: int = 0, cloth: str | None = None,
        look: str | None = None) -> dict:
    from icon.body import load_body_model
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.implicit.train import load_implicit
    from icon.metrics.surface import surface_metrics
    from icon.synth.generate import SynthSettings, subject_views

    body = load_body_model("anny")
    faces = body.faces.numpy()
    settings = SynthSettings(views=1, **data_settings(cloth, look))
    from icon.implicit.train import predicted_view
    from icon.normals.predict import load_normals

    model = load_implicit()
    normals = load_normals()
    rows = {"chamfer": [], "p2s": [], "body_chamfer": [], "seconds": [], "queries": [],
            "pred_chamfer": [], "loose": []}
    per_split = {}
    for split in ("test-fp", "test-nfp"):
        split_rows = []
        for index in range(subjects):
            synthetic, = subject_views(body, split, index, seed, settings)
            subject, images = synthetic.subject, synthetic.images
            with torch.no_grad():
                verts = body(subject.params).vertices[0].numpy()
            view = View.from_encoded(synthetic.camera, images["normal_front"],
                                     images["normal_back"])
            rec = reconstruct(model, verts, faces, view)
            gt = (subject.mesh_vertices, subject.mesh_faces)
            m = surface_metrics(gt, (rec.vertices, rec.faces))
            pview = predicted_view(normals, images["rgb"], images["mask"] > 127, verts, faces,
                                   view.camera)
            prec = reconstruct(model, verts, faces, pview)
            rows["pred_chamfer"].append(surface_metrics(gt, (prec.vertices, prec.faces)).chamfer_cm)
            b = surface_metrics(gt, (verts, faces))
            rows["chamfer"].append(m.chamfer_cm)
            rows["p2s"].append(m.p2s_cm)
            rows["body_chamfer"].append(b.chamfer_cm)
            rows["seconds"].append(rec.seconds)
            rows["queries"].append(rec.queries)
            rows["loose"].append(wears_flared(subject.meta["garments"]))
            split_rows.append(m.chamfer_cm)
        per_split[split] = round(float(np.mean(split_rows)), 3)
    loose = np.asarray(rows["loose"], dtype=bool)

    def by_clothes(key: str, want: bool) -> float | None:
        return _mean(np.asarray(rows[key])[loose == want])

    return {
        "bench": "implicit", "subjects_per_split": subjects,
        "chamfer_cm_gtnormals": round(float(np.mean(rows["chamfer"])), 3),
        "p2s_cm_gtnormals": round(float(np.mean(rows["p2s"])), 3),
        "chamfer_cm_gtnormals_fp": per_split["test-fp"],
        "chamfer_cm_gtnormals_nfp": per_split["test-nfp"],
        "chamfer_cm_prednormals": round(float(np.mean(rows["pred_chamfer"])), 3),
        "chamfer_cm_body_only": round(float(np.mean(rows["body_chamfer"])), 3),
        "loose_subjects": int(loose.sum()),
        "chamfer_cm_gtnormals_loose": by_clothes("chamfer", True),
        "chamfer_cm_gtnormals_tight": by_clothes("chamfer", False),
        "chamfer_cm_body_only_loose": by_clothes("body_chamfer", True),
        "chamfer_cm_body_only_tight": by_clothes("body_chamfer", False),
        "chamfer_cm_gtnormals_per_subject": [round(float(c), 3) for c in rows["chamfer"]],
        "extract_s": round(float(np.mean(rows["seconds"])), 2),
        "queries": int(np.mean(rows["queries"])),
        "targets": {"chamfer_cm_gtnormals": 0.6, "extract_s": 8, "queries": 2.5e6},
    }
