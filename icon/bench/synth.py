"""``python -m icon.bench synth``: speed, validity and domain gap of the synthetic data.

Writes ``subjects`` subjects (half test-fp, half test-nfp, ``views`` views each, 512^2) as
shards in a temporary folder, timing the whole generation (mesh extraction, rendering,
occupancy samples, PNG encoding), then reads every sample back and runs the project's
person detector on its RGB render (MediaPipe Pose, complexity 1, with segmentation).

Figures (last line, JSON): ``samples_per_min`` (complete samples, each subject's mesh
amortised over its views), ``watertight_frac`` (ground-truth meshes), ``garment_types``
(distinct garment types in the run), ``detect_rate`` (MediaPipe found a person),
``mask_iou`` (MediaPipe's mask > 0.5 vs the ground-truth mask, mean over detected
samples), ``sec_per_subject``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from icon.body import load_body_model
from icon.segment import create_segmenter
from icon.synth.generate import SynthSettings, generate_shard
from icon.synth.shards import Shard


def run(subjects: int = 6, views: int = 12, seed: int = 0) -> dict:
    body = load_body_model("anny")
    settings = SynthSettings(views=views)
    halves = {"test-fp": (subjects + 1) // 2, "test-nfp": subjects // 2}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = [generate_shard(Path(tmp) / f"{split}.zip", split=split, shard=0,
                                subjects_per_shard=n, seed=seed, settings=settings, body=body)
                 for split, n in halves.items() if n > 0]
        seconds = time.perf_counter() - t0
        n_samples, watertight, kinds = 0, [], set()
        detected, ious = 0, []
        pose = create_segmenter()
        for path in paths:
            shard = Shard(path)
            for s, meta in enumerate(shard.manifest["subjects"]):
                sub = shard.subject(s)
                mesh = trimesh.Trimesh(sub["mesh_vertices"], sub["mesh_faces"], process=False)
                watertight.append(bool(mesh.is_watertight))
                kinds |= {g["kind"] for g in meta["garments"]}
            for i in range(len(shard)):
                sample = shard.sample(i)
                n_samples += 1
                result = pose.process(sample["rgb"])
                if result.pose_landmarks is None:
                    continue
                detected += 1
                if result.segmentation_mask is not None:
                    pred = result.segmentation_mask > 0.5
                    gt = sample["mask"]
                    ious.append(float((pred & gt).sum() / max((pred | gt).sum(), 1)))
            shard.close()
        pose.close()
    return {
        "bench": "synth", "subjects": subjects, "views": views, "samples": n_samples,
        "samples_per_min": round(n_samples / seconds * 60.0, 2),
        "sec_per_subject": round(seconds / subjects, 2),
        "watertight_frac": round(float(np.mean(watertight)), 4),
        "garment_types": len(kinds), "garment_type_names": sorted(kinds),
        "detect_rate": round(detected / max(n_samples, 1), 4),
        "mask_iou": round(float(np.mean(ious)) if ious else 0.0, 4),
        "targets": {"samples_per_min": 60, "watertight_frac": 1.0, "detect_rate": 0.95,
                    "mask_iou": 0.85},
    }
