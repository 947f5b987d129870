"""One user frame through the ``segment`` and ``landmarks`` stages, in memory
(:func:`observe_frame`), and the fit settings of the workflow's ``hps`` section
(:func:`fit_settings`): what the tools that observe synthetic people as a user's frames
(the lifter's data, the fitted normal maps, the benches) share with the stages.

Light at import time (numpy only): the workflow reads :data:`STAGE_KEYS` without torch.
Pixels are crop pixels in the convention of :mod:`icon.segment`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from icon.segment import segment_image

if TYPE_CHECKING:
    from icon.hps.landmarks import Landmarks

#: why a crop has no landmarks (the ``landmarks`` stage's record, :func:`observe_frame`)
REASON_NO_LANDMARKS = "no landmarks (MediaPipe Pose found no person in the crop)"


@dataclasses.dataclass
class FrameObservation:
    """One frame through the ``segment`` and ``landmarks`` stages, in memory.

    ``record`` is the segment stage's record (see :func:`icon.segment.segment_image`);
    ``rgb`` (size, size, 3) uint8 and ``mask`` (size, size) bool are the crop and MediaPipe's
    person mask of it (None when the frame was skipped); ``landmarks`` were detected on the
    crop (None when skipped or not found); ``reason`` says why the frame cannot be fitted
    (None when it can).
    """

    record: dict[str, Any]
    rgb: np.ndarray | None
    mask: np.ndarray | None
    landmarks: Landmarks | None
    reason: str | None

    @property
    def ok(self) -> bool:
        return self.reason is None


def observe_frame(segment_pose: Any, landmark_pose: Any, rgb: np.ndarray,
                  segment_settings: Mapping[str, Any] | None = None) -> FrameObservation:
    """Segment one frame and detect the landmarks on its crop, as the two stages do.

    Args:
        segment_pose: a MediaPipe Pose with segmentation (see
            :func:`icon.segment.segment_image`).
        landmark_pose: a MediaPipe Pose from :func:`icon.hps.landmarks.create_pose`.
        rgb: (H, W, 3) uint8 frame.
        segment_settings: the ``segment`` section of the configuration (size, margin,
            threshold, min_area); None: the stage's defaults.

    Returns:
        :class:`FrameObservation`; ``reason`` starts with ``"segment: "`` or
        ``"landmarks: "`` for the stage that dropped the frame.
    """
    # lazy: the Snakefile's parse imports this module (STAGE_KEYS), and icon.hps.landmarks
    # imports torch (through icon.body)
    from icon.hps.landmarks import detect_landmarks, mask_from_alpha

    record, rgba = segment_image(segment_pose, rgb, **dict(segment_settings or {}))
    if rgba is None:
        return FrameObservation(record, None, None, None, f"segment: {record['reason']}")
    crop, mask = np.ascontiguousarray(rgba[..., :3]), mask_from_alpha(rgba[..., 3])
    marks = detect_landmarks(crop, landmark_pose)
    reason = None if marks is not None else f"landmarks: {REASON_NO_LANDMARKS}"
    return FrameObservation(record, crop, mask, marks, reason)


#: keys of the ``hps`` config section that are the stage's, not the fitting core's
STAGE_KEYS = ("params_dir", "video")


def fit_settings(hps_section: Mapping[str, Any] | None) -> Any:
    """:class:`icon.hps.fit.FitSettings` of the workflow's ``hps`` section (its stage keys,
    :data:`STAGE_KEYS`, left out); an unknown key is a ValueError."""
    from icon.hps.fit import FitSettings  # lazy: torch, not at Snakefile parse time

    return settings_of(FitSettings, {k: v for k, v in (hps_section or {}).items()
                                       if k not in STAGE_KEYS})


def fit_overrides(items: list[str] | dict | None, option: str = "--fit") -> dict:
    """``["KEY=VALUE", ...]`` (a bench's ``--fit`` option, or another named ``option``) as a
    dict of settings (the workflow's ``hps`` section, for ``--fit``), each value read as
    YAML (``0.5`` a number, ``null`` None); a dict passes through. The keys are checked
    where the settings are made
    (:func:`icon.hps.observe.fit_settings`: an unknown key is a ValueError)."""
    if isinstance(items, dict) or items is None:
        return dict(items or {})
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{option} wants KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def settings_of(settings_cls: type, settings: Mapping[str, Any] | None,
                what: str = "fit") -> Any:
    """``settings_cls(**settings)`` for a dataclass of settings (e.g.
    :class:`icon.hps.fit.FitSettings`); None: its defaults; an unknown key is a
    ValueError naming the known ones."""
    known = [f.name for f in dataclasses.fields(settings_cls)]
    unknown = sorted(set(settings or {}) - set(known))
    if unknown:
        raise ValueError(f"unknown {what} setting(s) {', '.join(unknown)} "
                         f"(known: {', '.join(known)})")
    return settings_cls(**dict(settings or {}))
