"""Image sampling, mask resizing and the sRGB transfer function (icon.image)."""

from __future__ import annotations

import numpy as np
import pytest

from icon.image import bilinear, linear_to_srgb, mask_iou, resize_mask, srgb_to_linear


def test_bilinear_on_a_ramp():
    img = np.arange(16, dtype=np.float32).reshape(4, 4, 1)  # value = 4 * row + column
    uv = np.array([[0.5, 0.5], [1.5, 0.5], [1.0, 0.5], [1.0, 1.0], [9.0, 9.0]])
    np.testing.assert_allclose(bilinear(img, uv)[:, 0], [0, 1, 0.5, 2.5, 15])


def test_resize_mask_averages_the_covered_area():
    mask = np.zeros((4, 4), dtype=bool)
    mask[:2, :2] = True  # the top-left quarter
    small = resize_mask(mask, 2)
    assert small.dtype == np.float32 and small.shape == (2, 2)
    np.testing.assert_array_equal(small, [[1, 0], [0, 0]])
    np.testing.assert_allclose(resize_mask(mask, 1), [[0.25]])


def test_srgb_to_linear_known_values():
    # IEC 61966-2-1: 0.5 -> 0.2140, sRGB 128/255 -> 0.2159, the knee 0.04045 -> 0.0031308
    c = np.array([0.0, 0.04045, 0.5, 128 / 255, 1.0])
    expected = [0.0, 0.04045 / 12.92, 0.21404114048223255, 0.21586050011389926, 1.0]
    lin = srgb_to_linear(c)
    assert lin.dtype == np.float64
    np.testing.assert_allclose(lin, expected, rtol=1e-12, atol=0)
    # middle grey: linear 0.18 is sRGB 0.4614; values outside [0, 1] clip
    np.testing.assert_allclose(linear_to_srgb(np.array([0.18, -0.5, 2.0])),
                               [0.4613561295004, 0.0, 1.0], rtol=1e-12)


def test_srgb_round_trip():
    c = np.random.default_rng(0).random((64, 3))
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(c)), c, atol=1e-12)


def _disc(size: int, cx: float, cy: float, r: float) -> np.ndarray:
    v, u = np.mgrid[:size, :size]
    return (u - cx) ** 2 + (v - cy) ** 2 <= r * r


def test_mask_iou_of_identical_disjoint_and_half_overlapping_masks() -> None:
    a = _disc(64, 20, 32, 10)
    assert mask_iou(a, a) == 1.0
    assert mask_iou(a, _disc(64, 50, 32, 8)) == 0.0
    left = np.zeros((8, 8), bool)
    left[:, :4] = True
    middle = np.zeros((8, 8), bool)
    middle[:, 2:6] = True
    assert mask_iou(left, middle) == pytest.approx(16 / 48)  # 2 of 6 columns shared
    assert mask_iou(np.zeros((4, 4), bool), np.zeros((4, 4), bool)) == 1.0
    with pytest.raises(ValueError, match="different sizes"):
        mask_iou(a, a[:10])
