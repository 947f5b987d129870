"""Reconstruction plumbing: features -> field -> surface, in the body frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from icon.geometry.query import MeshQuery
from icon.geometry.surface import extract_surface
from icon.implicit.features import SDF_SCALE, View
from icon.implicit.reconstruct import depth_bounds, reconstruct, thin_sheet_filter
from icon.metrics.surface import surface_metrics
from icon.render.camera import OrthoCamera, pixel_to_ndc


class SdfOnly(torch.nn.Module):
    """Occupancy from the signed-distance channel alone, offset by ``offset_m`` outwards:
    a stand-in whose answer is known (the body grown by ``offset_m``)."""

    def __init__(self, offset_m: float = 0.0):
        super().__init__()
        self.offset = offset_m
        self.dummy = torch.nn.Parameter(torch.zeros(1))

    def forward(self, f):
        return torch.sigmoid(-(f[:, 0] / SDF_SCALE - self.offset) * 400.0)


def _grown_body_view(body, size: int = 128):
    """The default body (V, 3), faces, and a view whose normal maps are the body grown by
    1.5 cm, so the person's mask covers a 1 cm offset surface."""
    from icon.geometry.mesh import vertex_normals_np
    from icon.render.raycast import RayCaster

    with torch.no_grad():
        v = body(body.default_params(1)).vertices[0].numpy()
    f = body.faces.numpy()
    cam = OrthoCamera.fit(v, image_size=size, margin=0.2)
    front, back = RayCaster(v + 0.015 * vertex_normals_np(v, f), f, size=size).render_pair(cam)
    return v, f, View(cam, front.normal, back.normal)


def test_sdf_only_model_gives_back_the_body(body):
    v, f, view = _grown_body_view(body)
    res = reconstruct(SdfOnly(0.01), v, f, view, resolution=128, margin_m=0.05)
    mesh = trimesh.Trimesh(res.vertices, res.faces, process=False)
    assert mesh.is_watertight
    m = surface_metrics((v, f), (res.vertices, res.faces), n=5000)
    assert 0.7 < m.p2s_cm < 1.4  # the body grown by 1 cm, at ~1.4 cm voxels
    assert res.queries < 0.25 * 129**3


class SdfOnlyReadingSilhouettes(SdfOnly):
    """The same answer, from a function that asks for the 9-d feature."""

    silhouette = True

    def forward(self, f):
        assert f.shape[1] == 9
        assert (f[:, 7] >= f[:, 8] - 0.2).float().mean() > 0.95  # clothes cover the body
        return super().forward(f)


def test_a_silhouette_model_gets_its_channels(body):
    v, f, view = _grown_body_view(body)
    plain = reconstruct(SdfOnly(0.01), v, f, view, resolution=64, margin_m=0.05)
    res = reconstruct(SdfOnlyReadingSilhouettes(0.01), v, f, view, resolution=64,
                      margin_m=0.05)
    assert len(res.faces) == len(plain.faces) and (res.vertices == plain.vertices).all()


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


def test_domain_points_are_where_reconstruction_asks(body):
    """Training's extra samples cover the region the field is queried in, and only it."""
    import numpy as np

    from icon.implicit.features import BodyFeatures
    from icon.implicit.reconstruct import extraction_box, in_domain
    from icon.implicit.train import domain_points

    v, f, view = _grown_body_view(body)
    features = BodyFeatures(v, f)
    points, cp = domain_points(features, view, 3000, np.random.default_rng(0), margin_m=0.05)
    assert points.shape == (3000, 3) and points.dtype == np.float32
    assert in_domain(points, view, cp.signed_distance, 0.05).all()
    np.testing.assert_allclose(cp.points, features.query.closest(points).points, atol=1e-6)
    lo, hi = extraction_box(v, 0.05)
    assert (points >= lo).all() and (points <= hi).all()
    # uniform over the band: inside the body, near it and out at the margin alike
    d = cp.signed_distance
    assert (d < 0).mean() > 0.2 and (d > 0.03).mean() > 0.1


def test_blocked_network_evaluation_is_the_whole_batch():
    """The network is run MLP_ROWS rows at a time; the answers are those of one call."""
    from icon.implicit.model import ImplicitMLP
    from icon.implicit.reconstruct import MLP_ROWS, _occupancy

    torch.manual_seed(0)
    model = ImplicitMLP(in_dim=9).eval()
    features = torch.randn(2 * MLP_ROWS + 17, 9)
    with torch.no_grad():
        whole = model(features).numpy()
    blocked = _occupancy(model, features.numpy(), torch.device("cpu"))
    assert blocked.dtype == whole.dtype and blocked.shape == whole.shape
    assert abs(blocked - whole).max() < 1e-6


def test_thin_sheets_far_from_the_body_are_removed_and_the_rest_kept():
    """A 1 cm plate sticking 20 cm out of a body (a sphere grown by 2 cm) is cut back to
    where it is at most ``body_m`` outside the body; the grown body itself, a bulk, and
    the meshes of fields without thin parts are untouched."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    body = MeshQuery(np.asarray(sphere.vertices, np.float32), np.asarray(sphere.faces))
    lo, hi = np.full(3, -0.6), np.full(3, 0.6)

    def grown(p):
        return np.linalg.norm(p, axis=1) - 0.32

    def with_plate(p):
        q = np.abs(p - [0.45, 0.0, 0.0]) - [0.15, 0.1, 0.005]
        plate = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
        return np.minimum(grown(p), plate)

    kw = dict(resolution=128, coarse_resolution=16, level=0.0, inside="below")
    keep = thin_sheet_filter(body, 0.016, 0.03)
    plain = extract_surface(with_plate, lo, hi, **kw)
    cut = extract_surface(with_plate, lo, hi, grid_filter=keep, **kw)
    assert plain.vertices[:, 0].max() > 0.59
    assert 0.32 < cut.vertices[:, 0].max() < 0.34 + 0.01  # body_m outside, one cell more
    ball = extract_surface(grown, lo, hi, **kw)
    same = extract_surface(grown, lo, hi, grid_filter=keep, **kw)
    assert len(same.faces) == len(ball.faces) and (same.vertices == ball.vertices).all()
    assert thin_sheet_filter(body, 0.0, 0.03) is None
    with pytest.raises(ValueError):
        thin_sheet_filter(body, -0.01, 0.03)


def test_the_depth_carve_keeps_the_clothes_and_cuts_what_lies_beyond_them(body):
    """A function that fills everything within 12 cm of the body (a wide silhouette read
    as deep clothes): with the depth carve the mesh ends near the clothed surfaces the
    normal maps show (the body grown by 1.5 cm), in front and behind; points between them
    are kept. The integrated surfaces keep the body's depth where the body is (the
    normals give the relief, not the offset), so the tolerance covers the clothes' offset,
    and grows with how far the clothed silhouette reaches beyond the body's."""
    from icon.geometry.mesh import vertex_normals_np
    from icon.render.raycast import RayCaster

    size = 256
    v, f, view = _grown_body_view(body, size=size)
    cam = view.camera
    front, back = RayCaster(v + 0.015 * vertex_normals_np(v, f), f,
                            size=size).render_pair(cam)
    tolerance = 0.03
    may_be_inside = depth_bounds(view, v, f, tolerance)
    # a column of pixels through the torso, and points along their rays
    rows, cols = np.arange(80, 120), np.full(40, size // 2)
    assert front.mask[rows, cols].all()
    xy = pixel_to_ndc(np.stack([cols + 0.5, rows + 0.5], -1), size)

    def at(depth_m):  # body-frame points at the pixels' centres, NDC z = depth (metres)
        return cam.from_ndc(np.concatenate([xy, depth_m[:, None] * cam.scale], -1))

    zf, zb = front.depth[rows, cols] / cam.scale, back.depth[rows, cols] / cam.scale
    assert may_be_inside(at((zf + zb) / 2)).all()
    assert may_be_inside(at(zf - 0.005)).all() and may_be_inside(at(zb + 0.005)).all()
    assert may_be_inside(at(zf + 0.01)).all() and may_be_inside(at(zb - 0.01)).all()
    assert not may_be_inside(at(zf + 0.12)).any()
    assert not may_be_inside(at(zb - 0.12)).any()

    deep = SdfOnly(0.12)
    plain = reconstruct(deep, v, f, view, resolution=128, margin_m=0.15, depth_carve_m=0.0)
    carved = reconstruct(deep, v, f, view, resolution=128, margin_m=0.15,
                         depth_carve_m=tolerance)
    plain_d = surface_metrics((v, f), (plain.vertices, plain.faces), n=5000).rec_to_gt_cm
    carved_d = surface_metrics((v, f), (carved.vertices, carved.faces), n=5000).rec_to_gt_cm
    assert plain_d > 7.0  # the 12 cm filled in depth (the silhouette bounds the sides)
    assert carved_d < plain_d - 1.5  # cut to tolerance + 2 x reach (~1.5 cm + a pixel)
    assert len(carved.faces) and trimesh.Trimesh(carved.vertices, carved.faces).is_watertight
