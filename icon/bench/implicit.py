"""``python -m icon.bench implicit``: the implicit reconstruction on held-out synthetic people.

``subjects`` subjects of each test split (test-fp and test-nfp), one view each at 512^2,
reconstructed from the ground-truth body and the ground-truth clothed normal maps with the
packaged implicit function, meshed at 256 coarse-to-fine, and compared with the
ground-truth clothed mesh (:mod:`icon.metrics`: Chamfer and P2S in cm, 20,000 points per
surface). ``chamfer_cm_body_only`` scores the naked body itself as the answer.
``chamfer_cm_prednormals``: the same with the clothed normals predicted by the packaged
normal networks from the image and the ground-truth body.
``extract_s`` and ``queries`` are for one mesh at 256 (mean).
"""

from __future__ import annotations

import numpy as np
import torch


def run(subjects: int = 3, seed: int = 0) -> dict:
    from icon.body import load_body_model
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.implicit.train import load_implicit
    from icon.metrics.surface import surface_metrics
    from icon.synth.generate import subject_views

    body = load_body_model("anny")
    faces = body.faces.numpy()
    from icon.implicit.train import predicted_view
    from icon.normals.predict import load_normals

    model = load_implicit()
    normals = load_normals()
    rows = {"chamfer": [], "p2s": [], "body_chamfer": [], "seconds": [], "queries": [],
            "pred_chamfer": []}
    per_split = {}
    for split in ("test-fp", "test-nfp"):
        split_rows = []
        for index in range(subjects):
            synthetic, = subject_views(body, split, index, seed)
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
            split_rows.append(m.chamfer_cm)
        per_split[split] = round(float(np.mean(split_rows)), 3)
    return {
        "bench": "implicit", "subjects_per_split": subjects,
        "chamfer_cm_gtnormals": round(float(np.mean(rows["chamfer"])), 3),
        "p2s_cm_gtnormals": round(float(np.mean(rows["p2s"])), 3),
        "chamfer_cm_gtnormals_fp": per_split["test-fp"],
        "chamfer_cm_gtnormals_nfp": per_split["test-nfp"],
        "chamfer_cm_prednormals": round(float(np.mean(rows["pred_chamfer"])), 3),
        "chamfer_cm_body_only": round(float(np.mean(rows["body_chamfer"])), 3),
        "extract_s": round(float(np.mean(rows["seconds"])), 2),
        "queries": int(np.mean(rows["queries"])),
        "targets": {"chamfer_cm_gtnormals": 0.6, "extract_s": 8, "queries": 2.5e6},
    }
