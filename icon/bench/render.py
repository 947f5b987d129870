"""``python -m icon.bench render``: renderer speed and agreement on a posed anny body at 512^2.

Figures (last line, JSON):
- ``raycast_ms``: front + back normal maps by ray casting, per view, scene built once per
  mesh (as data synthesis renders many views of one mesh); ``raycast_build_ms`` is the
  per-mesh scene construction, measured directly: the caster made and its BVH built (by
  one ray, open3d building it at the first query).
- ``diff_fwd_bwd_ms``: differentiable front + back normal maps and silhouette, forward and
  backward (through a scalar loss on all three) for one mesh.
- ``mask_iou``: differentiable silhouette (> 0.5) vs ray-cast mask.
- ``normal_err_deg``: mean angle between the two renderers' normals (front and back).
Medians over ``repeats`` runs after a warm-up.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import open3d as o3d
import torch

from icon.body import load_body_model
from icon.body.anny_body import example_params
from icon.render.camera import OrthoCamera
from icon.render.diff import DiffRenderer
from icon.render.raycast import RayCaster


def _posed_body():
    body = load_body_model("anny")
    p = example_params(body)
    with torch.no_grad():
        out = body(p)
    return out.vertices[0].numpy(), body.faces.numpy()


def _built(caster) -> None:
    """Make open3d build the caster's BVH (it does so lazily, at the first query): cast
    one ray, whose own cost is negligible."""
    caster.scene.cast_rays(o3d.core.Tensor(np.array([[0, 0, -10, 0, 0, 1]], np.float32)))


def _median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)


def run(size: int = 512, repeats: int = 15) -> dict:
    verts, faces = _posed_body()
    cam = OrthoCamera.fit(verts, image_size=size)
    caster = RayCaster(verts, faces, size=size)
    raycast_ms = _median_ms(lambda: caster.render_pair(cam), repeats)
    build_ms = _median_ms(lambda: _built(RayCaster(verts, faces, size=size)), repeats)
    front, back = caster.render_pair(cam)

    renderer = DiffRenderer(torch.from_numpy(faces), size=size)
    v_ndc = cam.to_ndc(torch.from_numpy(verts)).float().requires_grad_(True)

    def fwd_bwd():
        maps = renderer.render(v_ndc)
        loss = maps.normal_front.abs().sum() + maps.normal_back.abs().sum() + \
            maps.silhouette.sum()
        loss.backward()
        return maps

    diff_ms = _median_ms(fwd_bwd, repeats)
    maps = renderer.render(v_ndc.detach())
    sil = maps.silhouette.numpy() > 0.5
    iou = float((sil & front.mask).sum() / (sil | front.mask).sum())
    errs = []
    for ours, ref in ((maps.normal_front.numpy(), front), (maps.normal_back.numpy(), back)):
        both = maps.mask.numpy() & ref.mask
        cos = np.clip((ours[both] * ref.normal[both]).sum(-1), -1.0, 1.0)
        errs.append(np.degrees(np.arccos(cos)))
    return {
        "bench": "render", "size": size, "threads": torch.get_num_threads(),
        "raycast_ms": round(raycast_ms, 2), "raycast_build_ms": round(build_ms, 2),
        "diff_fwd_bwd_ms": round(diff_ms, 2), "mask_iou": round(iou, 5),
        "normal_err_deg": round(float(np.concatenate(errs).mean()), 4),
        "vertices": int(len(verts)), "faces": int(len(faces)),
        "targets": {"raycast_ms": 40, "diff_fwd_bwd_ms": 120},
    }
