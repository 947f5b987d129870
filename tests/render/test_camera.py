"""Camera and image conventions: named once, checked here."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.render.camera import (
    FRONT_VIEW,
    NORMAL_BACKGROUND,
    OrthoCamera,
    decode_normals,
    encode_normals,
    ndc_to_pixel,
    pixel_centers_ndc,
    pixel_to_ndc,
    yaw_view,
)


def test_pixel_ndc_round_trip_and_corners():
    size = 8
    uv = np.array([[0.0, 0.0], [8.0, 8.0], [4.0, 4.0], [0.5, 0.5]])
    xy = pixel_to_ndc(uv, size)
    np.testing.assert_allclose(xy[0], [-1, 1])  # top-left corner of the image
    np.testing.assert_allclose(xy[1], [1, -1])  # bottom-right
    np.testing.assert_allclose(xy[2], [0, 0])
    np.testing.assert_allclose(ndc_to_pixel(xy, size), uv)
    centres = pixel_centers_ndc(size)
    np.testing.assert_allclose(centres[0, 0], xy[3])  # [row, column]
    assert centres[0, 1, 0] > centres[0, 0, 0] and centres[1, 0, 1] < centres[0, 0, 1]
    t = torch.tensor(uv)
    assert torch.allclose(ndc_to_pixel(pixel_to_ndc(t, size), size), t)


def test_front_view_axes():
    # subject's left (+X) -> image right (+x); up (+Z) -> image top (+y);
    # the body's front (-Y) -> towards the viewer (+z)
    np.testing.assert_allclose(FRONT_VIEW @ [1, 0, 0], [1, 0, 0])
    np.testing.assert_allclose(FRONT_VIEW @ [0, 0, 1], [0, 1, 0])
    np.testing.assert_allclose(FRONT_VIEW @ [0, -1, 0], [0, 0, 1])
    assert np.isclose(np.linalg.det(FRONT_VIEW), 1.0)
    np.testing.assert_allclose(yaw_view(0.0), FRONT_VIEW)
    # camera orbited to the subject's left looks at the +X side: +X comes towards the viewer
    np.testing.assert_allclose(yaw_view(np.pi / 2) @ [1, 0, 0], [0, 0, 1], atol=1e-12)


def test_fit_and_round_trip():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * [0.3, 0.2, 0.8] + [0.1, -0.2, 0.3]
    cam = OrthoCamera.fit(pts, margin=0.1, image_size=256)
    ndc = cam.to_ndc(pts)
    assert np.isclose(max(np.ptp(ndc[:, 0]), np.ptp(ndc[:, 1])), 1.8)
    assert np.all(np.abs(ndc[:, :2]) <= 0.9 + 1e-9)
    np.testing.assert_allclose(cam.from_ndc(ndc), pts, atol=1e-12)
    t = torch.tensor(pts)
    np.testing.assert_allclose(cam.to_ndc(t).numpy(), ndc)
    again = OrthoCamera.from_dict(cam.as_dict())
    np.testing.assert_allclose(again.to_ndc(pts), ndc)


def test_normal_encoding():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(16, 16, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    mask = rng.random((16, 16)) > 0.3
    rgb = encode_normals(n, mask)
    assert rgb.dtype == np.uint8
    assert np.all(rgb[~mask] == NORMAL_BACKGROUND)
    back, m2 = decode_normals(rgb)
    np.testing.assert_array_equal(m2, mask)
    cos = (back[mask] * n[mask]).sum(-1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.8  # 8-bit quantisation
    facing = encode_normals(np.array([[[0.0, 0.0, 1.0]]]))
    assert facing.tolist() == [[[128, 128, 255]]]


@pytest.mark.parametrize("size", [64, 512])
def test_pixel_centres_shape(size):
    assert pixel_centers_ndc(size).shape == (size, size, 2)
