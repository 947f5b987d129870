"""Reconstruction plumbing: features -> field -> surface, in the body frame."""

from __future__ import annotations

import torch
import trimesh

from icon.implicit.features import SDF_SCALE, View
from icon.implicit.reconstruct import reconstruct
from icon.metrics.surface import surface_metrics
from icon.render.camera import OrthoCamera


class SdfOnly(torch.nn.Module):
    """Occupancy from the signed-distance channel alone, offset by ``offset_m`` outwards:
    a stand-in whose answer is known (the body grown by ``offset_m``)."""

    def __init__(self, offset_m: float = 0.0):
        super().__init__()
        self.offset = offset_m
        self.dummy = torch.nn.Parameter(torch.zeros(1))

    def forward(self, f):
        return torch.sigmoid(-(f[:, 0] / SDF_SCALE - self.offset) * 400.0)


def test_sdf_only_model_gives_back_the_body(body):
    with torch.no_grad():
        v = body(body.default_params(1)).vertices[0].numpy()
    f = body.faces.numpy()
    from icon.render.raycast import RayCaster

    cam = OrthoCamera.fit(v, image_size=128, margin=0.2)
    # normal maps of the body grown a little, so the person's mask covers the 1 cm offset
    from icon.geometry.mesh import vertex_normals_np

    grown = v + 0.015 * vertex_normals_np(v, f)
    front, back = RayCaster(grown, f, size=128).render_pair(cam)
    view = View(cam, front.normal, back.normal)
    res = reconstruct(SdfOnly(0.01), v, f, view, resolution=128, margin_m=0.05)
    mesh = trimesh.Trimesh(res.vertices, res.faces, process=False)
    assert mesh.is_watertight
    m = surface_metrics((v, f), (res.vertices, res.faces), n=5000)
    assert 0.7 < m.p2s_cm < 1.4  # the body grown by 1 cm, at ~1.4 cm voxels
    assert res.queries < 0.25 * 129**3


def test_points_outside_the_mask_or_far_from_the_body_are_outside(body):
    """The visual hull and the margin bound the field, whatever the network says."""
    from icon.render.raycast import RayCaster

    with torch.no_grad():
        v = body(body.default_params(1)).vertices[0].numpy()
    f = body.faces.numpy()
    cam = OrthoCamera.fit(v, image_size=128, margin=0.2)
    front, back = RayCaster(v, f, size=128).render_pair(cam)
    # a mask that covers only the upper half of the image: the legs must disappear
    nf = front.normal.copy()
    nf[64:] = 0
    res = reconstruct(SdfOnly(0.01), v, f, View(cam, nf, back.normal), resolution=128,
                      margin_m=0.05)
    knee_z = v[:, 2].min() + 0.45
    assert res.vertices[:, 2].min() > knee_z - 0.1
