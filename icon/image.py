"""Small image operations on numpy arrays, shared by the packages that sample or resize
images and masks.

Pixel convention: an (H, W, ...) array; continuous pixel coordinates (u, v) with u right,
v down, pixel (i, j) covering [j, j + 1) x [i, i + 1), so pixel centres sit at +0.5.
"""

from __future__ import annotations

import cv2
import numpy as np


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded colour values -> linear light (IEC 61966-2-1 transfer function).

    Args:
        c: (...) sRGB-encoded values in [0, 1] (any shape; channels are independent).

    Returns:
        (...) float64 linear values in [0, 1]: ``c / 12.92`` up to 0.04045, else
        ``((c + 0.055) / 1.055) ** 2.4``.
    """
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear light -> sRGB-encoded values (inverse of :func:`srgb_to_linear`).

    Args:
        c: (...) linear values; clipped to [0, 1] first.

    Returns:
        (...) float64 sRGB-encoded values in [0, 1]: ``12.92 c`` up to 0.0031308, else
        ``1.055 c ** (1 / 2.4) - 0.055``.
    """
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample (H, W, C) at continuous pixel coordinates uv (N, 2) (u right, v down; pixel
    centres at +0.5), clamping at the border.

    Returns:
        (N, C) float32, bilinearly interpolated between the four nearest pixel centres.
    """
    h, w = image.shape[:2]
    x = np.clip(uv[:, 0] - 0.5, 0.0, w - 1.0)
    y = np.clip(uv[:, 1] - 0.5, 0.0, h - 1.0)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


def masked_bilinear(image: np.ndarray, weight: np.ndarray,
                    uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear sample of ``image`` (H, W, C) over the pixels where ``weight`` (H, W) is
    1 (a mask; bool or float in [0, 1]): the sampled value is renormalised by the sampled
    weight, so a point on a mask's edge takes the colour of the masked pixels only.
    ``uv``: (N, 2) continuous pixel coordinates (see :func:`bilinear`); points off the
    image get weight 0. Returns ((N, C) float32 values, (N,) float32 weights)."""
    h, w = weight.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= w) & (uv[:, 1] >= 0) & (uv[:, 1] <= h)
    wgt = weight.astype(np.float32)[..., None]
    num = bilinear(image.astype(np.float32) * wgt, uv)
    den = bilinear(wgt, uv)[:, 0] * inside
    values = num / np.maximum(den, 1e-6)[:, None]
    return values, den


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (H, W) bool masks (1.0 when both are empty)."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"masks of different sizes: {a.shape} and {b.shape}")
    union = int((a | b).sum())
    return 1.0 if union == 0 else float((a & b).sum() / union)


def resize_mask(mask: np.ndarray, size: int) -> np.ndarray:
    """(H, W) bool or float mask -> (size, size) float32, area-averaged (OpenCV
    ``INTER_AREA``): the fraction of each output pixel that the mask covers."""
    m = np.asarray(mask, dtype=np.float32)
    return cv2.resize(m, (size, size), interpolation=cv2.INTER_AREA)


def resize_square(image: np.ndarray, size: int) -> np.ndarray:
    """Square image -> (size, size, ...): area when shrinking, bilinear when growing."""
    if image.shape[0] == size and image.shape[1] == size:
        return image
    interp = cv2.INTER_AREA if image.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=interp)
