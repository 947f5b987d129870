"""MediaPipe Pose's 33 landmarks of a person image, and the fitting observation built on them.

Two sets of coordinates come back per landmark (names and order: :data:`MEDIAPIPE33`):

- **2D**, in the pixel convention of :mod:`icon.stages.segment`: x (u) to the right and
  y (v) down, in pixels of the image given; pixel ``(u, v)`` covers ``[u, u+1) x [v, v+1)``
  and its centre is ``(u + 0.5, v + 0.5)``. MediaPipe reports x, y normalised by the image
  width and height (0 at the left/top edge, 1 at the right/bottom edge), so
  ``u = x * W`` and ``v = y * H``.
- **world**, in MediaPipe's own metric frame (:data:`WORLD_FRAME`): metres, origin at the
  midpoint of the hips, x towards the image's right, y down, z AWAY from the camera
  (a landmark with smaller z is closer to the viewer). Verified on the anny body turned
  by a known yaw (``tests/hps/test_landmarks.py``): the hand turned towards the camera
  gets the smaller z. It is a camera-aligned frame, not the body frame: map it to the
  camera frame of :mod:`icon.render.camera` (x right, y up, z towards the viewer) by
  flipping y and z (``icon.hps.fit.MP_WORLD_TO_CAMERA``).

``visibility`` is MediaPipe's probability in [0, 1] that the landmark is visible (not
occluded, inside the image). ``presence`` (probability that it is inside the image) is
part of MediaPipe's landmark message, but the legacy ``mp.solutions`` graph bundled here
never fills it: it is NaN (``null`` in JSON) wherever MediaPipe leaves it unset.

Only ``model_complexity=1`` works offline (its model is bundled with the wheel); see
:func:`create_pose`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from icon.body.keypoints import MEDIAPIPE33, mirror_name

if TYPE_CHECKING:
    from icon.hps.fit import Observation

#: Number of MediaPipe Pose landmarks.
NUM_LANDMARKS = len(MEDIAPIPE33)
#: MediaPipe Pose model complexity; 1 is the only model bundled with the wheel.
POSE_MODEL_COMPLEXITY = 1
#: A crop's alpha above this value (0..255) is the person (the segment stage writes 0/255).
MASK_ALPHA_THRESHOLD = 127
#: Human-readable statement of the world-landmark frame, copied into landmark files.
WORLD_FRAME = ("MediaPipe world landmarks: metres, origin at the hip midpoint, x to the "
               "image right, y down, z away from the camera (smaller z = closer)")
#: where a reading of the landmarks came from (:attr:`Landmarks.source`)
DIRECT, MIRRORED = "direct", "mirrored"
SOURCES = (DIRECT, MIRRORED)
#: two readings of one image (direct and mirrored) whose 2D bones agree less than this
#: (visibility-weighted mean cosine, :func:`reading_agreement`) are two hypotheses, not
#: one person: on the synthetic val and test splits and 60 train-split frames the pairs
#: agree at 0.6-1.0, except where one of them reads the person upside down (-0.44) and
#: one train frame (0.49). Readings that agree in 2D but not in depth are averaged: the
#: mask cannot tell which has the depth right (README, "Two readings of one image")
MIN_READING_AGREEMENT = 0.5
#: Human-readable statement of the 2D pixel convention (that of icon.stages.segment).
PIXEL_CONVENTION = ("x right, y down, pixels of the crop; pixel (u, v) covers "
                    "[u, u+1) x [v, v+1), centre (u+0.5, v+0.5); u = x_norm * W, v = y_norm * H")


def _array(value: Any, shape: tuple[int, ...], name: str, where: str) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape``, or a ValueError naming it."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {name} is not numeric ({exc})") from None
    if array.shape != shape:
        raise ValueError(f"{where}: {name} has shape {array.shape}, expected {shape}")
    return array


@dataclasses.dataclass
class Landmarks:
    """MediaPipe Pose's landmarks of one image (see the module docstring for frames).

    Attributes:
        keypoints_px: (33, 2) float64, x, y in pixels of the image (u right, v down).
        visibility: (33,) float64 in [0, 1].
        presence: (33,) float64 in [0, 1], NaN where MediaPipe does not report it.
        world: (33, 3) float64, metres, MediaPipe's world frame (:data:`WORLD_FRAME`),
            or None if MediaPipe gave no world landmarks.
        source: which image MediaPipe read them from: :data:`DIRECT` (the image itself)
            or :data:`MIRRORED` (the mirrored image, mapped back: left and right swapped,
            u and world x mirrored).
        alternative: a second reading of the same person that contradicts this one (the
            mirrored image's where the two disagree; :func:`detect_landmarks`), or None.
            The fit tries both and keeps the one the person mask prefers
            (:func:`icon.hps.fit.fit_frames`).
    """

    keypoints_px: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    world: np.ndarray | None
    source: str = DIRECT
    alternative: Landmarks | None = None

    def __post_init__(self) -> None:
        n = NUM_LANDMARKS
        self.keypoints_px = _array(self.keypoints_px, (n, 2), "keypoints_px", "Landmarks")
        self.visibility = _array(self.visibility, (n,), "visibility", "Landmarks")
        self.presence = _array(self.presence, (n,), "presence", "Landmarks")
        if self.world is not None:
            self.world = _array(self.world, (n, 3), "world", "Landmarks")
        if self.source not in SOURCES:
            raise ValueError(f"Landmarks: source must be one of {SOURCES}, got {self.source!r}")
        if self.alternative is not None and self.alternative.alternative is not None:
            raise ValueError("Landmarks: an alternative reading has no alternative of its own")

    def readings(self) -> list[Landmarks]:
        """This reading, then its alternative if it has one (each without alternatives)."""
        first = dataclasses.replace(self, alternative=None)
        return [first] if self.alternative is None else [first, self.alternative]

    def reading(self, source: str | None) -> Landmarks:
        """The reading from ``source`` (:data:`DIRECT` / :data:`MIRRORED`; None: this
        one), e.g. the one the fit chose (``FitResult.losses["landmarks_2d"]``)."""
        for r in self.readings():
            if source is None or r.source == source:
                return r
        raise ValueError(f"no {source!r} reading among {[r.source for r in self.readings()]}")

    def as_dict(self) -> dict[str, Any]:
        """Plain lists for JSON: ``keypoints_px`` [[u, v]] * 33, ``visibility`` [33],
        ``presence`` [33] (null where unreported), ``world`` [[x, y, z]] * 33 or null,
        ``source``, and ``alternative``: the same mapping (without an alternative) or null."""
        return {
            "keypoints_px": self.keypoints_px.tolist(),
            "visibility": self.visibility.tolist(),
            "presence": [None if math.isnan(p) else p for p in self.presence.tolist()],
            "world": None if self.world is None else self.world.tolist(),
            "source": self.source,
            "alternative": None if self.alternative is None else self.alternative.as_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "landmarks") -> Landmarks:
        """Inverse of :meth:`as_dict`; errors name ``where`` (e.g. the file and frame)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected a mapping of landmark arrays, "
                             f"got {type(data).__name__}")
        missing = [k for k in ("keypoints_px", "visibility") if k not in data]
        if missing:
            raise ValueError(f"{where}: missing {', '.join(missing)}")
        n = NUM_LANDMARKS
        presence = data.get("presence")
        if presence is None:
            presence = [None] * n
        if not isinstance(presence, list | tuple | np.ndarray) or len(presence) != n:
            raise ValueError(f"{where}: presence must be a list of {n} values")
        presence = [math.nan if p is None else p for p in presence]
        world = data.get("world")
        source = data.get("source", DIRECT)  # files written before 2026-12-25 have neither
        if source not in SOURCES:
            raise ValueError(f"{where}: source must be one of {SOURCES}, got {source!r}")
        alternative = data.get("alternative")
        if alternative is not None:
            if isinstance(alternative, Mapping) and alternative.get("alternative") is not None:
                raise ValueError(f"{where}: an alternative reading has an alternative")
            alternative = cls.from_dict(alternative, where=f"{where} (alternative)")
        return cls(
            keypoints_px=_array(data["keypoints_px"], (n, 2), "keypoints_px", where),
            visibility=_array(data["visibility"], (n,), "visibility", where),
            presence=_array(presence, (n,), "presence", where),
            world=None if world is None else _array(world, (n, 3), "world", where),
            source=source, alternative=alternative,
        )


#: landmark index of each landmark's mirror image (left <-> right)
MIRROR_INDEX = np.array([MEDIAPIPE33.index(mirror_name(n)) for n in MEDIAPIPE33])
#: mirroring the image negates MediaPipe's world x
_MIRROR_X = np.array([-1.0, 1.0, 1.0])


def create_pose() -> Any:
    """A MediaPipe Pose for still images (complexity 1, no segmentation).

    Create one per subject and reuse it for all its frames (the first ``process`` call
    loads the graph, ~0.2 s); use it as a context manager, or call ``close()``.
    """
    import mediapipe as mp  # lazy: 0.8 s to import; the fit uses this module's tables only

    return mp.solutions.pose.Pose(static_image_mode=True,
                                  model_complexity=POSE_MODEL_COMPLEXITY,
                                  enable_segmentation=False)


def detect_landmarks(rgb: np.ndarray, pose: Any = None, *,
                     mirror_average: bool = True) -> Landmarks | None:
    """MediaPipe Pose's landmarks of the person in an RGB image.

    MediaPipe reads the image and its mirror image (``mirror_average``):

    - both find the person and agree (their 2D bones, :func:`reading_agreement` at least
      :data:`MIN_READING_AGREEMENT`): the direct 2D landmarks, with the world landmarks of
      the two averaged (the mirrored mapped back, left and right swapped). MediaPipe's
      depth errors on the two are largely independent: on the project's synthetic test
      renders this cut its 3D error (PA-MPJPE, COCO-17) from 59 to 56 mm on
      training-like poses and from 96 to 82 mm on held-out ones.
    - they disagree (one of them has the person upside down or turned about: a high
      kick seen from behind): the direct reading with the mirrored one as its
      :attr:`Landmarks.alternative`, each with its own world landmarks; the fit decides.
    - only one finds the person (a woman bent over in the water, a real photo of the
      shared set, is found in the mirror image only): that one (``source`` says which).

    Args:
        rgb: (H, W, 3) uint8 RGB (e.g. the RGB of a segment crop).
        pose: a MediaPipe Pose from :func:`create_pose` (reused across frames); None
            creates and closes one for this call.
        mirror_average: read the mirror image too (a second MediaPipe call, ~45 ms);
            False: the direct reading alone.

    Returns:
        The landmarks (2D in pixels of ``rgb``; see the module docstring), or None if
        MediaPipe found no person in either image.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if pose is None:
        with create_pose() as own:
            return detect_landmarks(rgb, own, mirror_average=mirror_average)
    direct = _reading(pose.process(np.ascontiguousarray(rgb)), rgb.shape[1], rgb.shape[0])
    if not mirror_average:
        return direct
    mirrored = _reading(pose.process(np.ascontiguousarray(rgb[:, ::-1])), rgb.shape[1],
                        rgb.shape[0])
    if mirrored is not None:
        mirrored = _mirrored_back(mirrored, rgb.shape[1])
    if direct is None or mirrored is None:
        return direct if mirrored is None else mirrored
    if reading_agreement(direct, mirrored) < MIN_READING_AGREEMENT:
        return dataclasses.replace(direct, alternative=mirrored)
    if direct.world is None or mirrored.world is None:
        return direct
    return dataclasses.replace(direct, world=0.5 * (direct.world + mirrored.world))


def _reading(result: Any, width: int, height: int) -> Landmarks | None:
    """One MediaPipe result as :class:`Landmarks` in pixels of a ``width`` x ``height``
    image, or None if it found no person."""
    if result.pose_landmarks is None:
        return None
    marks = result.pose_landmarks.landmark
    if len(marks) != NUM_LANDMARKS:
        raise RuntimeError(f"MediaPipe returned {len(marks)} landmarks, expected "
                           f"{NUM_LANDMARKS}")
    world = None
    if result.pose_world_landmarks is not None:
        world = np.array([[w.x, w.y, w.z] for w in result.pose_world_landmarks.landmark])
    return Landmarks(
        keypoints_px=[[m.x * width, m.y * height] for m in marks],
        visibility=[m.visibility for m in marks],
        presence=[m.presence if m.HasField("presence") else math.nan for m in marks],
        world=world,
    )


def _mirrored_back(marks: Landmarks, width: int) -> Landmarks:
    """A reading of the mirror image (``rgb[:, ::-1]``, ``width`` pixels wide) in the
    frame of the image itself: left and right swapped, u -> width - u, world x negated."""
    keypoints = marks.keypoints_px[MIRROR_INDEX].copy()
    keypoints[:, 0] = width - keypoints[:, 0]
    return Landmarks(keypoints_px=keypoints, visibility=marks.visibility[MIRROR_INDEX],
                     presence=marks.presence[MIRROR_INDEX],
                     world=None if marks.world is None else marks.world[MIRROR_INDEX] * _MIRROR_X,
                     source=MIRRORED)


def reading_agreement(a: Landmarks, b: Landmarks) -> float:
    """How well two readings of one image agree in 2D: the mean cosine between their
    bones' image directions (the fit's bones, :data:`icon.hps.fit.BONES`), weighted by the
    smaller visibility of the bone's ends in either reading. 1: the same skeleton; near
    -1: one of them is upside down."""
    from icon.hps.lifter import image_agreement  # lazy: icon.hps.lifter imports torch

    flat = np.concatenate([b.keypoints_px, np.zeros((NUM_LANDMARKS, 1))], 1)
    return image_agreement(a.keypoints_px, np.minimum(a.visibility, b.visibility), flat)


def mask_from_alpha(alpha: np.ndarray) -> np.ndarray:
    """(H, W) bool person mask from a crop's (H, W) uint8 alpha (``> MASK_ALPHA_THRESHOLD``)."""
    alpha = np.asarray(alpha)
    if alpha.ndim != 2:
        raise ValueError(f"alpha must be (H, W), got {alpha.shape}")
    return alpha > MASK_ALPHA_THRESHOLD


def observation_from(landmarks: Landmarks, mask: np.ndarray) -> Observation:
    """The fitting core's observation of one crop.

    Args:
        landmarks: detected on the crop (2D in crop pixels).
        mask: (size, size) bool person mask of the crop (see :func:`mask_from_alpha`).

    Returns:
        :class:`icon.hps.fit.Observation` with copies of the arrays; the landmarks'
        alternative reading, if any, as its ``alternative`` (same mask).
    """
    from icon.hps.fit import Observation  # lazy: icon.hps.fit imports this module

    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.shape[0] != mask.shape[1]:
        raise ValueError(f"mask must be a square (size, size) array, got {mask.shape}")
    mask = mask.astype(bool)
    readings = [Observation(keypoints_px=r.keypoints_px.copy(), visibility=r.visibility.copy(),
                            world=None if r.world is None else r.world.copy(), mask=mask,
                            size=int(mask.shape[0]), source=r.source)
                for r in landmarks.readings()]
    if len(readings) == 1:
        return readings[0]
    return dataclasses.replace(readings[0], alternative=readings[1])
