"""Image sampling and mask resizing (icon.image)."""

from __future__ import annotations

import numpy as np

from icon.image import bilinear, resize_mask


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
