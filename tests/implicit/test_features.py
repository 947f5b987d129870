"""ICON features against brute force, the front/back switch, and the ablation switch."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.geometry.mesh import vertex_normals_np
from icon.implicit.features import (
    SDF_SCALE,
    SILHOUETTE_CLIP_M,
    BodyFeatures,
    View,
    feature_names,
    signed_mask_distance,
)
from icon.render.camera import OrthoCamera

SIZE = 64


@pytest.fixture(scope="module")
def ball():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.4)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _camera():
    return OrthoCamera(rotation=np.eye(3), scale=1.0, translation=np.zeros(3), image_size=SIZE)


def _constant_view(front, back):
    f = np.broadcast_to(np.asarray(front, np.float32), (SIZE, SIZE, 3)).copy()
    b = np.broadcast_to(np.asarray(back, np.float32), (SIZE, SIZE, 3)).copy()
    return View(_camera(), f, b)


def test_against_brute_force(ball):
    v, f = ball
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.6, 0.6, size=(300, 3))
    feats = BodyFeatures(v, f)(pts, _constant_view((0, 0, 1), (0, 0, -1)))
    # brute force: dense barycentric samples of every triangle
    k = 60
    a, b = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    keep = a + b <= 1
    w = np.stack([1 - a[keep] - b[keep], a[keep], b[keep]], 1)  # (S, 3)
    samples = np.einsum("sk,fkc->fsc", w, v[f]).reshape(-1, 3)
    vn = vertex_normals_np(v, f)
    normals = np.einsum("sk,fkc->fsc", w, vn[f]).reshape(-1, 3)
    d = np.linalg.norm(pts[:, None] - samples[None], axis=2)
    j = d.argmin(1)
    inside = np.linalg.norm(pts, axis=1) < 0.4 * 0.99  # a sphere (inside the polyhedron)
    outside = np.linalg.norm(pts, axis=1) > 0.4 * 1.01
    dist = d.min(1)
    sdf = np.where(inside, -dist, dist) * SDF_SCALE
    sure = inside | outside
    np.testing.assert_allclose(feats[sure, 0], sdf[sure], atol=0.004 * SDF_SCALE)
    ref = normals[j] / np.linalg.norm(normals[j], axis=1, keepdims=True)
    cos = (feats[:, 1:4] * ref).sum(1)
    assert np.median(cos) > 0.999 and cos.min() > 0.98


def test_front_or_back_map_by_visibility(ball):
    v, f = ball
    view = _constant_view((0.0, 0.0, 1.0), (0.0, 0.0, -1.0))
    extractor = BodyFeatures(v, f)
    front_point = np.array([[0.05, 0.1, 0.5]])  # in front of the ball: P^b faces the camera
    back_point = np.array([[0.05, 0.1, -0.5]])  # behind it: P^b is hidden
    fa, vis_a = extractor(front_point, view, return_visibility=True)
    fb, vis_b = extractor(back_point, view, return_visibility=True)
    assert vis_a[0] and not vis_b[0]
    np.testing.assert_allclose(fa[0, 4:], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(fb[0, 4:], [0, 0, -1], atol=1e-6)
    # both project to the same pixel: only visibility tells the maps apart
    assert np.allclose(_camera().to_pixels(front_point), _camera().to_pixels(back_point))


def test_without_body_normal(ball):
    v, f = ball
    pts = np.array([[0.0, 0.0, 0.45], [0.3, 0.0, 0.0]])
    full = BodyFeatures(v, f)(pts, _constant_view((0, 0, 1), (0, 0, -1)))
    ablated = BodyFeatures(v, f)(pts, _constant_view((0, 0, 1), (0, 0, -1)),
                                 use_body_normal=False)
    assert np.abs(full[:, 1:4]).sum() > 0
    np.testing.assert_array_equal(ablated[:, 1:4], 0)
    np.testing.assert_array_equal(ablated[:, [0, 4, 5, 6]], full[:, [0, 4, 5, 6]])


def test_signed_mask_distance_against_brute_force():
    rng = np.random.default_rng(1)
    mask = np.zeros((24, 30), dtype=bool)
    mask[5:17, 8:20] = True
    mask[rng.integers(0, 24, 20), rng.integers(0, 30, 20)] = True
    d = signed_mask_distance(mask)
    yy, xx = np.mgrid[:24, :30]
    for r, c in [(0, 0), (10, 12), (5, 8), (16, 25), (23, 29), (11, 19)]:
        other = mask != mask[r, c]
        nearest = np.sqrt((yy[other] - r) ** 2 + (xx[other] - c) ** 2).min()
        want = nearest - 0.5 if mask[r, c] else 0.5 - nearest
        assert d[r, c] == pytest.approx(want, abs=1e-5)
    assert (d[mask] > 0).all() and (d[~mask] < 0).all()
    np.testing.assert_array_equal(signed_mask_distance(np.zeros((4, 4), bool)), 0)


def test_silhouette_channels(ball):
    """A 0.4 m ball in a view whose clothed silhouette is a 0.6 m disc: on the axis the
    point is 0.6 m inside the clothed silhouette (clipped) and 0.4 m inside the body's;
    at x = 0.5 it is 0.1 m inside the clothes and 0.1 m outside the body."""
    v, f = ball
    yy, xx = (np.mgrid[:SIZE, :SIZE] + 0.5) * (2.0 / SIZE) - 1.0
    disc = (xx ** 2 + yy ** 2 < 0.6 ** 2)[..., None]
    view = View(_camera(), np.where(disc, [0, 0, 1], 0).astype(np.float32),
                np.where(disc, [0, 0, -1], 0).astype(np.float32))
    extractor = BodyFeatures(v, f)
    pts = np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.0], [0.0, -0.7, 0.0]])
    plain = extractor(pts, view)
    full = extractor(pts, view, silhouette=True)
    assert full.shape == (3, len(feature_names(silhouette=True))) == (3, 9)
    np.testing.assert_array_equal(full[:, :7], plain)
    px = 2.0 / SIZE  # one pixel in metres (scale 1)
    clip = SILHOUETTE_CLIP_M * SDF_SCALE
    assert full[0, 7] == pytest.approx(clip) and full[0, 8] == pytest.approx(clip)
    np.testing.assert_allclose(full[1, 7:] / SDF_SCALE, [0.1, -0.1], atol=1.5 * px)
    np.testing.assert_allclose(full[2, 7:] / SDF_SCALE, [-0.1, -0.3], atol=1.5 * px)
