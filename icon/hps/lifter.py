"""A landmark lifter: MediaPipe's landmarks -> the body's 3D keypoints, learned on our people.

MediaPipe's world landmarks are the fit's only view of depth (its bone-direction term), and
they are the larger part of its error: on the project's synthetic renders the fitted joints
are about twice as wrong along the camera axis as across the image. Their errors are
systematic (limbs in front of the torso pulled back to the torso's plane, depth compressed,
hips placed higher and wider than the joints), so they can be learned: this module trains a
small network on the project's own synthetic clothed people, rendered and run through the
pipeline's own segment and landmarks stages, to map what MediaPipe says to where the
body's keypoints truly are. With ``hps.lifter`` set, the fit uses the lifted keypoints
where it used MediaPipe's world landmarks (:func:`lift_observations`): SPIN's idea of a
regressor trained on the data the fit is judged on, used to steer the optimisation, with
landmarks (not pixels) as input so that it stays tiny and sees little of the
synthetic-to-real gap of appearance.

What it learns is mostly the pose families it is trained on: on val poses of those
families it cuts MediaPipe's PA-MPJPE from 73 to 45 mm, on families left out of its
training (``train --hold-out``) only from 75 to 69 mm, and the fit it steers is worse on
the held-out test families and on the real scan; so it is off by default (see
``icon/hps/weights/README.md``). Training it on a far wider range of poses is the way on.

Input (:func:`features`), per landmark of the 33: the 2D position in the crop (centred on
the hip midpoint, divided by the landmarks' spread), the visibility and MediaPipe's world
position (metres, hip-centred). Output: the body's 33 MediaPipe-convention keypoints
(:meth:`icon.body.BodyModel.keypoints` ``"mediapipe33"``) in MediaPipe's world frame
(metres, x to the image right, y down, z away from the camera), centred on the midpoint of
the body's hips, predicted as a correction of MediaPipe's world landmarks.

This module is the network and its use in the fit; its data and training (the synthetic
people, MediaPipe on their renders, the similarity alignment that scores it) are
:mod:`icon.hps.lifter_train`, which the fit never imports.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from icon import weights
from icon.body.keypoints import MEDIAPIPE33, MEDIAPIPE_TO_COCO

if TYPE_CHECKING:
    from icon.hps.fit import Observation

#: landmarks per frame
NUM = len(MEDIAPIPE33)
#: features per landmark: 2D (2), visibility (1), world (3)
PER_LANDMARK = 6
INDEX = {name: i for i, name in enumerate(MEDIAPIPE33)}
#: the landmarks that are COCO-17 keypoints, in COCO-17 order (what the errors are scored on)
COCO_SUBSET = [INDEX[n] for n in MEDIAPIPE_TO_COCO]
#: the packaged lifter
PACKAGED = weights.LIFTER


def hip_mid(points: np.ndarray) -> np.ndarray:
    return 0.5 * (points[..., INDEX["left_hip"], :] + points[..., INDEX["right_hip"], :])


def features(keypoints_px: np.ndarray, visibility: np.ndarray, world: np.ndarray,
             size: int) -> np.ndarray:
    """(..., 33 * PER_LANDMARK) float32 network input of MediaPipe's landmarks.

    Args:
        keypoints_px: (..., 33, 2) crop pixels (x right, y down).
        visibility: (..., 33) in [0, 1].
        world: (..., 33, 3) MediaPipe world landmarks, metres (hip-centred, y down, z away).
        size: crop side, pixels (the 2D positions are made scale-free; ``size`` only
            keeps the spread finite for degenerate input).
    """
    kp = np.asarray(keypoints_px, np.float64) / float(size)
    vis = np.clip(np.asarray(visibility, np.float64), 0.0, 1.0)
    centred = kp - hip_mid(kp)[..., None, :]
    spread = np.sqrt((centred**2).sum(-1).mean(-1))[..., None, None]
    uv = centred / np.maximum(spread, 1e-3)
    w = np.asarray(world, np.float64)
    w = w - hip_mid(w)[..., None, :]
    x = np.concatenate([uv, vis[..., None], w], -1)
    return x.reshape(*x.shape[:-2], NUM * PER_LANDMARK).astype(np.float32)


class LandmarkLifter(nn.Module):
    """MLP of residual blocks (Martinez et al. 2017's lifting design): features (B, 198)
    -> correction (B, 33, 3) metres, added to the (hip-centred) world landmarks."""

    def __init__(self, width: int = 512, blocks: int = 2, dropout: float = 0.25):
        super().__init__()
        self.config = {"width": width, "blocks": blocks, "dropout": dropout}
        self.inp = nn.Linear(NUM * PER_LANDMARK, width)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.Linear(width, width), nn.LayerNorm(width), nn.ReLU(),
                          nn.Dropout(dropout), nn.Linear(width, width), nn.LayerNorm(width),
                          nn.ReLU(), nn.Dropout(dropout))
            for _ in range(blocks))
        self.out = nn.Linear(width, NUM * 3)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 198) features -> (B, 33, 3) keypoints, MediaPipe's world frame, metres,
        centred on the hip midpoint."""
        h = torch.relu(self.inp(x))
        for block in self.blocks:
            h = h + block(h)
        world = x.reshape(-1, NUM, PER_LANDMARK)[..., 3:]
        return world + self.out(h).reshape(-1, NUM, 3)


def load_lifter(path: str | os.PathLike | None = None) -> LandmarkLifter:
    """The lifter of a checkpoint (default: the packaged one), in eval mode."""
    path = Path(path) if path is not None else PACKAGED
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no lifter checkpoint (train one with "
                                "`python -m icon.hps.lifter_train train`, see icon/hps/weights)")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or "config" not in state or "weights" not in state:
        raise ValueError(f"{path}: not a lifter checkpoint (expected config and weights)")
    net = LandmarkLifter(**state["config"])
    net.load_state_dict(state["weights"])
    return net.eval()


@functools.lru_cache(maxsize=4)
def _cached(path: str) -> LandmarkLifter:
    return load_lifter(path)


def lifter_of(setting: str | os.PathLike | None) -> LandmarkLifter | None:
    """The lifter a fit setting names: "packaged" (:data:`PACKAGED`), a checkpoint path,
    or None for none. Loaded once per path (the net is used read-only, in eval mode)."""
    if setting is None:
        return None
    path = PACKAGED if str(setting) == "packaged" else Path(setting)
    return _cached(str(path.resolve()))


def lift(net: LandmarkLifter, keypoints_px: np.ndarray, visibility: np.ndarray,
         world: np.ndarray, size: int) -> np.ndarray:
    """(..., 33, 3) float64 lifted keypoints (MediaPipe's world frame) of landmarks
    shaped as in :func:`features`."""
    x = torch.from_numpy(features(keypoints_px, visibility, world, size))
    lead = x.shape[:-1]
    with torch.no_grad():
        y = net(x.reshape(-1, x.shape[-1]))
    return y.reshape(*lead, NUM, 3).numpy().astype(np.float64)


def image_agreement(keypoints_px: np.ndarray, visibility: np.ndarray,
                    points: np.ndarray) -> float:
    """How well 3D landmarks (33, 3), MediaPipe's world frame, agree with the 2D ones
    (33, 2) in the image plane: the visibility-weighted mean cosine between each bone of
    the fit (:data:`icon.hps.fit.BONES`) in 2D and the same bone's (x, y) in 3D. Both
    frames have x to the right and y down, so 1 is perfect agreement; a negative value
    is a body upside down or turned about relative to what the image shows."""
    from icon.hps.fit import BONES  # lazy: icon.hps.fit imports this module

    a = np.array([INDEX[p] for p, _ in BONES])
    b = np.array([INDEX[q] for _, q in BONES])
    d2 = keypoints_px[b] - keypoints_px[a]
    d3 = np.asarray(points)[b, :2] - np.asarray(points)[a, :2]
    w = np.minimum(visibility[a], visibility[b])
    cos = (d2 * d3).sum(-1) / np.maximum(np.linalg.norm(d2, axis=-1)
                                         * np.linalg.norm(d3, axis=-1), 1e-9)
    return float((cos * w).sum() / max(w.sum(), 1e-9))


#: 3D landmarks that agree less than this with the 2D ones (:func:`image_agreement`) are
#: not used: the lifted ones fall back to MediaPipe's, those to none. 0.5 is the lifted
#: keypoints' 1st percentile on the val split (median 0.99); below it are mostly poses
#: unlike the training families (an inverted body lifted upright).
MIN_AGREEMENT = 0.5
#: where an observation's 3D landmarks came from (see :func:`lift_observations`)
LIFTED, MEDIAPIPE, NONE = "lifted", "mediapipe", "none"


def lift_observations(net: LandmarkLifter | None, observations: list[Observation]
                      ) -> tuple[list[Observation], list[str]]:
    """The observations with the 3D landmarks the fit should use, and where each came from.

    Each observation's world landmarks become the lifted keypoints (``net`` None: they
    stay MediaPipe's) if those agree with the 2D landmarks (:func:`image_agreement` at
    least :data:`MIN_AGREEMENT`); otherwise MediaPipe's if they agree; otherwise none
    (``world`` None: the fit then has no 3D term for that frame and takes the orientation
    from the 2D landmarks). Observations are copied, never changed.

    Returns:
        ``(observations, sources)``, ``sources[i]`` one of :data:`LIFTED`,
        :data:`MEDIAPIPE`, :data:`NONE`.
    """
    out, sources = [], []
    for o in observations:
        candidates = []
        if o.world is not None:
            if net is not None:
                candidates.append((LIFTED, lift(net, o.keypoints_px, o.visibility, o.world,
                                                o.size)))
            candidates.append((MEDIAPIPE, o.world))
        source, choice = next(((name, points) for name, points in candidates
                               if image_agreement(o.keypoints_px, o.visibility, points)
                               >= MIN_AGREEMENT), (NONE, None))
        out.append(dataclasses.replace(o, world=choice))
        sources.append(source)
    return out, sources
