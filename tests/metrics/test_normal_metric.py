"""The normal-image metric: zero on itself, grows with rotation, equals ICON's formula."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from icon.metrics.normals import (
    BACKGROUND_NORMAL,
    METRIC_VIEWS_DEG,
    NormalMetrics,
    metric_cameras,
    normal_error,
    normal_metrics,
    pixel_errors,
)
from icon.render.raycast import RayCaster, RenderMaps

SIZE = 128  # small images keep the tests fast; the protocol's default is 512


@pytest.fixture(scope="module")
def figure():
    """A non-symmetric closed shape, body frame (Z up), metres: a box with a ball on it."""
    box = trimesh.creation.box(extents=(0.4, 0.25, 1.2))
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.15)
    ball.apply_translation((0.15, -0.1, 0.65))
    m = trimesh.util.concatenate([box, ball])
    return np.asarray(m.vertices), np.asarray(m.faces)


def _turn(v: np.ndarray, degrees: float) -> np.ndarray:
    """Rotate about the vertical axis through the centroid (an oblique tilt added)."""
    r = Rotation.from_rotvec(math.radians(degrees) * np.array([0.2, 0.3, 1.0])
                             / np.linalg.norm([0.2, 0.3, 1.0])).as_matrix()
    c = v.mean(0)
    return (v - c) @ r.T + c


def _maps(mask: np.ndarray, normal: np.ndarray) -> RenderMaps:
    h, w = mask.shape
    return RenderMaps(side="front", mask=mask, depth=np.zeros((h, w), np.float32),
                      face_id=np.full((h, w), -1), bary=np.zeros((h, w, 3), np.float32),
                      normal=np.where(mask[..., None], normal, 0.0).astype(np.float32))


def test_pixel_errors_by_hand():
    mask_a = np.array([[True, True, False]])
    mask_b = np.array([[True, False, False]])
    up = np.broadcast_to([0.0, 0.0, 1.0], (1, 3, 3))
    side = np.broadcast_to([1.0, 0.0, 0.0], (1, 3, 3))
    e = pixel_errors(_maps(mask_a, up), _maps(mask_b, side))
    fg_vs_bg = float(((np.array([0.0, 0.0, 1.0]) - BACKGROUND_NORMAL) ** 2).sum())
    np.testing.assert_allclose(e, [[2.0, fg_vs_bg, 0.0]], atol=1e-6)
    assert fg_vs_bg == pytest.approx(2.0 + 2.0 / math.sqrt(3.0))


def test_a_mesh_against_itself_is_zero(figure):
    v, f = figure
    m = normal_metrics(v, f, v, f, size=SIZE)
    assert isinstance(m, NormalMetrics)
    assert m.error == 0.0 and m.masked == 0.0
    assert m.per_view == (0.0,) * 4 and m.views == METRIC_VIEWS_DEG


def test_error_grows_with_rotation(figure):
    v, f = figure
    errors = [normal_error(v, f, _turn(v, deg), f, size=SIZE) for deg in (2.0, 8.0, 25.0)]
    assert 0.0 < errors[0] < errors[1] < errors[2]


def test_matches_icons_formula_on_the_view_grid(figure):
    """Reference: ICON's evaluator, step by step, on (n + 1)/2 images with black background."""
    v, f = figure
    rec_v = _turn(v, 10.0) * 1.02
    m = normal_metrics(v, f, rec_v, f, size=SIZE)

    def grid(vertices):
        caster = RayCaster(vertices, f, size=SIZE)
        images = []
        for cam in metric_cameras(v, METRIC_VIEWS_DEG, SIZE):
            maps = caster.render("front", cam)
            images.append(np.where(maps.mask[..., None], (maps.normal + 1.0) / 2.0, 0.0))
        n = np.concatenate(images, axis=1) * 2.0 - 1.0  # decode: black -> (-1, -1, -1)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        return (n + 1.0) * 0.5

    official = float(((grid(v) - grid(rec_v)) ** 2).sum(-1).mean() * 4.0)
    assert m.error == pytest.approx(official, rel=1e-5)
    assert 0.0 < m.error < m.masked


def test_per_view_values_and_the_masked_companion(figure):
    v, f = figure
    rec_v = v + np.array([0.03, 0.0, 0.0])  # shifted sideways: seen in views 0 and 180 only
    m = normal_metrics(v, f, rec_v, f, size=SIZE)
    front, side, back, other_side = m.per_view
    assert front > 0 and back > 0
    assert side < 0.1 * front and other_side < 0.1 * front
    assert m.error == pytest.approx(np.mean(m.per_view))
    # per view, error = masked * (union pixels / all pixels)
    cams = metric_cameras(v, METRIC_VIEWS_DEG, SIZE)
    gt, rec = RayCaster(v, f, size=SIZE), RayCaster(rec_v, f, size=SIZE)
    union = (gt.render("front", cams[0]).mask | rec.render("front", cams[0]).mask).mean()
    assert front == pytest.approx(m.masked_per_view[0] * union)


def test_one_camera_per_view_is_fitted_to_the_ground_truth(figure):
    v, f = figure
    big = (v - v.mean(0)) * 1.5 + v.mean(0)  # the reconstruction is too big
    assert normal_error(v, f, big, f, size=SIZE) > 0.05
    cams = metric_cameras(v, (0.0, 90.0), 512)
    assert [c.image_size for c in cams] == [512, 512]
    for cam in cams:  # the ground truth fills the image with a 10 % margin
        ndc = cam.to_ndc(v)
        assert np.abs(ndc[:, :2]).max() == pytest.approx(0.9)


def test_default_protocol_is_four_views_at_512(figure):
    v, f = figure
    m = normal_metrics(v, f, _turn(v, 5.0), f)
    assert m.views == (0.0, 90.0, 180.0, 270.0) and len(m.per_view) == 4
    assert m.error > 0
