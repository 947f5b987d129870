"""Find the person in one frame and cut a square crop around it (MediaPipe Pose with
segmentation); the crop's geometry and camera.

Pixel convention (used by every coordinate in this module and in the segment stage's
``index.json``):
continuous image coordinates, x to the right and y down, in pixels; pixel ``(u, v)``
(column u, row v) covers ``[u, u+1) x [v, v+1)`` and its centre is ``(u + 0.5, v + 0.5)``.
So the top-left corner of an image is ``(0, 0)`` and its bottom-right corner is
``(W, H)``. A bounding box ``(x0, y0, x1, y1)`` covers ``[x0, x1) x [y0, y1)``.

A crop is an integer-aligned square ``[x0, x0 + side) x [y0, y0 + side)`` of the source
frame (it may extend past the frame; that part is black and transparent), resampled to
``size x size`` pixels. The two are related by::

    crop_px = (frame_px - (x0, y0)) * size / side      # frame_to_crop
    frame_px = crop_px * side / size + (x0, y0)        # crop_to_frame

The workflow's ``segment`` stage (:mod:`icon.stages.segment`) runs
:func:`segment_image` over a subject's frames.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from icon.render.camera import OrthoCamera

log = logging.getLogger(__name__)

#: MediaPipe Pose model complexity; 1 is the only model bundled with the wheel (0 and 2
#: are downloaded at run time, which fails offline).
POSE_MODEL_COMPLEXITY = 1
#: Connectivity of the mask's connected components (8: diagonal neighbours touch).
MASK_CONNECTIVITY = 8
#: Alpha value of the person in the written crops.
ALPHA_PERSON = 255
#: Resampled alpha at or above this value (0..255) counts as person (keeps alpha binary).
ALPHA_CUT = 128
#: Human-readable statement of the pixel convention, copied into the stage's
#: ``index.json``.
PIXEL_CONVENTION = ("x right, y down, pixels; pixel (u, v) covers [u, u+1) x [v, v+1), "
                    "centre (u+0.5, v+0.5); frame_px = crop_px * side / size + (x0, y0)")

#: margin of a person crop on each side, a fraction of the longer bbox side
#: (:func:`square_crop`): the segment stage's default and the synthetic views'
CROP_MARGIN = 0.1

REASON_NO_PERSON = ("no person detected (MediaPipe Pose found no landmarks; a person "
                    "smaller than about a third of the frame's longer side is often "
                    "missed: crop the frame closer)")


@dataclass(frozen=True)
class Crop:
    """An integer-aligned square region of a source frame.

    Attributes:
        x0, y0: top-left corner, source-frame pixels (may be negative).
        side: side length, source-frame pixels (>= 1).
    """

    x0: int
    y0: int
    side: int

    def scale(self, size: int) -> float:
        """Crop pixels per source pixel when the crop is resampled to ``size`` pixels."""
        return size / self.side

    def to_dict(self) -> dict[str, int]:
        """``{"x0", "y0", "side"}`` as stored in ``index.json``."""
        return {"x0": self.x0, "y0": self.y0, "side": self.side}

    @classmethod
    def from_any(cls, crop: Crop | Mapping[str, Any]) -> Crop:
        """Accept a :class:`Crop` or its ``index.json`` dict."""
        if isinstance(crop, Crop):
            return crop
        return cls(x0=int(crop["x0"]), y0=int(crop["y0"]), side=int(crop["side"]))


def _round_half_up(value: float) -> int:
    return math.floor(value + 0.5)


def square_crop(bbox: tuple[float, float, float, float], margin: float) -> Crop:
    """The square crop centred on ``bbox`` with side ``longer bbox side * (1 + 2 margin)``.

    Args:
        bbox: ``(x0, y0, x1, y1)``, source-frame pixels, covering ``[x0, x1) x [y0, y1)``.
        margin: fraction of the longer bbox side added on each side (>= 0).

    Returns:
        The crop, side rounded to the nearest integer (at least 1) and corner rounded to
        the nearest integer, so its centre is within half a pixel of the bbox centre.
    """
    x0, y0, x1, y1 = (float(v) for v in bbox)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"empty bbox {bbox}")
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    side = max(1, _round_half_up(max(x1 - x0, y1 - y0) * (1.0 + 2.0 * margin)))
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    return Crop(x0=_round_half_up(cx - side / 2.0), y0=_round_half_up(cy - side / 2.0),
                side=side)


def crop_margin_ndc(margin: float) -> float:
    """The NDC margin (:meth:`~icon.render.camera.OrthoCamera.fit` ``margin``) of a camera
    that frames a box as a crop with ``margin`` (:func:`square_crop`) frames its bbox: the
    box spans ``1 / (1 + 2 margin)`` of the image side."""
    return 1.0 - 1.0 / (1.0 + 2.0 * margin)


#: :data:`CROP_MARGIN` as an NDC margin of a camera (1 - 1 / 1.2): the framing of the
#: synthetic views and of the avatar's frame cameras and pictures
CROP_MARGIN_NDC = crop_margin_ndc(CROP_MARGIN)


def _as_points(points_px: Any) -> np.ndarray:
    points = np.asarray(points_px, dtype=np.float64)
    if points.ndim == 0 or points.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., 2), got {points.shape}")
    return points


def frame_to_crop(points_px: Any, crop: Crop | Mapping[str, Any], size: int) -> np.ndarray:
    """Map points from source-frame pixels to crop pixels.

    Args:
        points_px: (..., 2) x, y in source-frame pixels (module pixel convention).
        crop: the crop (a :class:`Crop` or its ``index.json`` dict).
        size: side of the resampled crop, pixels.

    Returns:
        (..., 2) float64, x, y in crop pixels.
    """
    c = Crop.from_any(crop)
    origin = np.array([c.x0, c.y0], dtype=np.float64)
    return (_as_points(points_px) - origin) * c.scale(size)


def crop_to_frame(points_px: Any, crop: Crop | Mapping[str, Any], size: int) -> np.ndarray:
    """Map points from crop pixels back to source-frame pixels (inverse of
    :func:`frame_to_crop`).

    Args:
        points_px: (..., 2) x, y in crop pixels (module pixel convention).
        crop: the crop (a :class:`Crop` or its ``index.json`` dict).
        size: side of the resampled crop, pixels.

    Returns:
        (..., 2) float64, x, y in source-frame pixels.
    """
    c = Crop.from_any(crop)
    origin = np.array([c.x0, c.y0], dtype=np.float64)
    return _as_points(points_px) / c.scale(size) + origin


def create_segmenter() -> Any:
    """A MediaPipe Pose with segmentation for still images (:data:`POSE_MODEL_COMPLEXITY`),
    the segment stage's; use it as a context manager, or call ``close()``."""
    import mediapipe as mp  # lazy: 0.8 s to import; the Snakefile's parse imports this module

    return mp.solutions.pose.Pose(static_image_mode=True, model_complexity=POSE_MODEL_COMPLEXITY,
                                  enable_segmentation=True)


def _crop_ndc(crop: Crop | Mapping[str, Any], frame_size: int) -> tuple[float, np.ndarray]:
    """``(k, offset)``: crop NDC = ``k`` * source NDC + ``offset`` (x, y; depth is
    scaled by ``k`` alone), for a square source frame of ``frame_size`` pixels."""
    c = Crop.from_any(crop)
    w = float(frame_size)
    # x_c = 2 (u - x0) / side - 1 with u = (x + 1) w / 2; y_c = 1 - 2 (v - y0) / side
    offset = np.array([(w - 2.0 * c.x0) / c.side - 1.0, 1.0 - (w - 2.0 * c.y0) / c.side, 0.0])
    return w / c.side, offset


def crop_camera(camera: OrthoCamera, crop: Crop | Mapping[str, Any], size: int) -> OrthoCamera:
    """The camera of a crop: ``camera`` (body frame -> NDC of the source frame, a square
    frame of ``camera.image_size`` pixels) followed by the crop, as a camera to the NDC of
    the ``size`` crop. Pixels map as :func:`frame_to_crop`; NDC depth is scaled like x
    and y (the camera stays isotropic, weak-perspective).

    Args:
        camera: the source frame's camera (square frames only: one ``image_size``).
        crop: the crop in source-frame pixels.
        size: side of the resampled crop, pixels.
    """
    from icon.render.camera import OrthoCamera  # lazy: it imports torch, the stage does not

    k, offset = _crop_ndc(crop, camera.image_size)
    return OrthoCamera(rotation=np.array(camera.rotation, dtype=np.float64),
                       scale=float(camera.scale) * k,
                       translation=k * np.asarray(camera.translation, dtype=np.float64) + offset,
                       image_size=int(size))


def uncrop_camera(camera: OrthoCamera, crop: Crop | Mapping[str, Any],
                  frame_size: int) -> OrthoCamera:
    """The inverse of :func:`crop_camera`: a camera to a crop's NDC (e.g. a body fit's)
    carried back to the NDC of the square source frame of ``frame_size`` pixels it was cut
    from, so that ``crop_camera(uncrop_camera(c, crop, w), crop, c.image_size) == c``.
    """
    from icon.render.camera import OrthoCamera  # lazy: it imports torch, the stage does not

    k, offset = _crop_ndc(crop, frame_size)
    return OrthoCamera(rotation=np.array(camera.rotation, dtype=np.float64),
                       scale=float(camera.scale) / k,
                       translation=(np.asarray(camera.translation, dtype=np.float64)
                                    - offset) / k,
                       image_size=int(frame_size))


def crop_image(image: np.ndarray, crop: Crop | Mapping[str, Any], size: int) -> np.ndarray:
    """Cut ``crop`` out of ``image`` (zeros where it leaves the image), resample to ``size``.

    Args:
        image: (H, W) or (H, W, C) array, any dtype OpenCV resizes (uint8, float32).
        crop: the crop in ``image`` pixels.
        size: output side, pixels. Area interpolation when shrinking, bilinear when
            enlarging; OpenCV's resize aligns pixel centres, matching the module's
            pixel convention.

    Returns:
        (size, size[, C]) array of ``image``'s dtype.
    """
    import cv2  # lazy: the Snakefile's parse imports this module, without cv2

    c = Crop.from_any(crop)
    height, width = image.shape[:2]
    canvas = np.zeros((c.side, c.side, *image.shape[2:]), dtype=image.dtype)
    sx0, sy0 = max(c.x0, 0), max(c.y0, 0)
    sx1, sy1 = min(c.x0 + c.side, width), min(c.y0 + c.side, height)
    if sx1 > sx0 and sy1 > sy0:
        canvas[sy0 - c.y0:sy1 - c.y0, sx0 - c.x0:sx1 - c.x0] = image[sy0:sy1, sx0:sx1]
    if c.side == size:
        return canvas
    interpolation = cv2.INTER_AREA if c.side > size else cv2.INTER_LINEAR
    return cv2.resize(canvas, (size, size), interpolation=interpolation)


def crop_mask(mask: np.ndarray, crop: Crop | Mapping[str, Any], size: int) -> np.ndarray:
    """(size, size) bool: a (H, W) bool mask cut and resampled as :func:`crop_image` does,
    a pixel kept where at least half of it is covered (:data:`ALPHA_CUT`)."""
    return crop_image(np.asarray(mask, bool).astype(np.uint8) * ALPHA_PERSON, crop,
                      size) >= ALPHA_CUT


def largest_component(mask: np.ndarray) -> tuple[np.ndarray, int, tuple[int, int, int, int] | None]:
    """Keep the largest 8-connected component of a boolean mask.

    Args:
        mask: (H, W) bool.

    Returns:
        ``(component, area, bbox)``: (H, W) bool mask of the component, its area in
        pixels, and its bbox ``(x0, y0, x1, y1)`` in pixels (exclusive ends), or
        ``(all False, 0, None)`` for an empty mask.
    """
    import cv2  # lazy: the Snakefile's parse imports this module, without cv2

    if mask.ndim != 2:
        raise ValueError(f"mask must have shape (H, W), got {mask.shape}")
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8), connectivity=MASK_CONNECTIVITY)
    if count <= 1:
        return np.zeros(mask.shape, dtype=bool), 0, None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    left, top, w, h, area = (int(v) for v in stats[best, :5])
    return labels == best, area, (left, top, left + w, top + h)


@dataclass(frozen=True)
class _Person:
    """One person MediaPipe found: mask component, its area and bbox, landmarks."""

    component: np.ndarray
    area: float  # fraction of the frame
    bbox: tuple[int, int, int, int]
    landmarks: list[list[float]]  # 33 x [x, y, visibility], frame pixels


def _find_person(pose: Any, rgb: np.ndarray, threshold: float) -> _Person | None:
    height, width = rgb.shape[:2]
    result = pose.process(rgb)
    if result.pose_landmarks is None or result.segmentation_mask is None:
        return None
    component, area_px, bbox = largest_component(result.segmentation_mask >= threshold)
    if bbox is None:
        return None
    landmarks = [[lm.x * width, lm.y * height, lm.visibility]
                 for lm in result.pose_landmarks.landmark]
    return _Person(component, area_px / float(height * width), bbox, landmarks)


def _hide(rgb: np.ndarray, bbox: tuple[int, int, int, int], margin: float) -> np.ndarray:
    """``rgb`` with ``bbox`` (grown by ``margin`` of its longer side) filled with the
    frame's mean colour, so that a second search finds someone else."""
    x0, y0, x1, y1 = bbox
    grow = round(margin * max(x1 - x0, y1 - y0))
    hidden = rgb.copy()
    hidden[max(y0 - grow, 0):y1 + grow, max(x0 - grow, 0):x1 + grow] = (
        rgb.reshape(-1, rgb.shape[-1]).mean(0).astype(rgb.dtype))
    return hidden


def segment_image(pose: Any, rgb: np.ndarray, *, size: int = 512, margin: float = CROP_MARGIN,
                  threshold: float = 0.5, min_area: float = 0.005
                  ) -> tuple[dict[str, Any], np.ndarray | None]:
    """Segment one frame as the segment stage does
    (:func:`icon.stages.segment.segment_frames`, one frame).

    MediaPipe Pose follows one person. To take the largest person of a frame with
    several, a second search runs with the first person hidden (their box filled with
    the frame's mean colour); the larger of the two is kept and the choice recorded
    (``people``: how many were found, 1 or 2; ``people_areas``: their mask areas,
    fractions of the frame, the kept one first).

    Args:
        pose: a MediaPipe Pose with segmentation on (``static_image_mode``, complexity
            :data:`POSE_MODEL_COMPLEXITY`, ``enable_segmentation=True``).
        rgb: (H, W, 3) uint8 frame.
        size, margin, threshold, min_area: as :func:`icon.stages.segment.segment_frames`
            (its defaults).

    Returns:
        ``(record, rgba)``: the frame's ``index.json`` record without ``frame`` (``kept``,
        ``reason``, ``bbox``, ``crop``, ``scale``, ``mask_area``, ``landmarks``,
        ``people``, ``people_areas``) and the (size, size, 4) uint8 RGBA crop, or None
        when the frame is skipped.
    """
    skipped: dict[str, Any] = {"kept": False, "reason": REASON_NO_PERSON, "bbox": None,
                               "crop": None, "scale": None, "mask_area": None,
                               "landmarks": None, "people": 0, "people_areas": []}
    person = _find_person(pose, rgb, threshold)
    if person is None:
        return skipped, None
    people = [person]
    other = _find_person(pose, _hide(rgb, person.bbox, margin), threshold)
    if other is not None and other.area >= min_area:
        people = sorted([person, other], key=lambda p: -p.area)
        log.info("two people in the frame (mask areas %.4f and %.4f): the larger is kept",
                 people[0].area, people[1].area)
    person = people[0]
    areas = [p.area for p in people]
    if person.area < min_area:
        reason = (f"person mask covers {person.area:.4f} of the frame, below min_area "
                  f"{min_area}")
        return {**skipped, "reason": reason, "mask_area": person.area, "people": 1,
                "people_areas": areas}, None
    crop = square_crop(person.bbox, margin)
    rgb_crop = crop_image(rgb, crop, size)
    alpha = np.where(crop_mask(person.component, crop, size), ALPHA_PERSON, 0).astype(np.uint8)
    record = {"kept": True, "reason": None, "bbox": list(person.bbox), "crop": crop.to_dict(),
              "scale": crop.scale(size), "mask_area": person.area,
              "landmarks": person.landmarks, "people": len(people), "people_areas": areas}
    return record, np.dstack([rgb_crop, alpha])
