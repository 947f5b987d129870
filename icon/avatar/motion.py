"""Built-in motions to animate an avatar with: key poses of a pose family, interpolated.

A motion is ``keys`` key poses drawn from one family of :mod:`icon.synth.poses` (fitted
to the subject's body shape, feet on the floor) and played in a loop: between two
consecutive keys every joint rotation (``body_pose`` and ``global_orient``) is
spherically interpolated (``R_a exp(s log(R_a^-1 R_b))``) and the root translation
linearly, with the eased parameter ``s = (1 - cos(pi t)) / 2`` so that the body rests a
moment at each key. The default family, "dance", is one of
:data:`~icon.synth.poses.HELD_OUT_FAMILIES`: no training pose of the synthetic data comes
from it, and a subject filmed turning and raising its arms (the demo) was never seen
dancing, so the motion shows the avatar in poses it was not trained on.

Deterministic: the keys come from their own random stream ``(seed, family)``.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from icon.body.model import BodyModel, BodyParams
from icon.synth.poses import sample_pose

#: the default motion's pose family (held out of every training split)
DEFAULT_FAMILY = "dance"


def interpolate_rotvecs(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation of (N, 3) axis-angles (radians): ``s`` = 0 gives ``a``, 1 ``b``."""
    ra, rb = Rotation.from_rotvec(np.asarray(a, dtype=np.float64).reshape(-1, 3)), \
        Rotation.from_rotvec(np.asarray(b, dtype=np.float64).reshape(-1, 3))
    step = (ra.inv() * rb).as_rotvec()
    return (ra * Rotation.from_rotvec(float(s) * step)).as_rotvec().reshape(np.shape(a))


def motion_keys(body: BodyModel, shape: np.ndarray | torch.Tensor, family: str = DEFAULT_FAMILY,
                keys: int = 4, seed: int = 0) -> list:
    """``keys`` poses of ``family`` (:class:`~icon.synth.poses.PoseSample`) for body shape
    ``shape`` (S,)."""
    if keys < 2:
        raise ValueError(f"a motion needs at least 2 key poses, got {keys}")
    rng = np.random.default_rng(np.random.SeedSequence(
        [int(seed), zlib.crc32(f"motion/{family}".encode())]))
    shape = np.asarray(torch.as_tensor(shape).detach().cpu(), dtype=np.float32).reshape(-1)
    return [sample_pose(body, family, rng, shape=shape) for _ in range(keys)]


def builtin_motion(body: BodyModel, shape: np.ndarray | torch.Tensor,
                   family: str = DEFAULT_FAMILY, keys: int = 4, frames_per_key: int = 6,
                   seed: int = 0) -> BodyParams:
    """A looping motion of ``keys * frames_per_key`` frames (see the module docstring).

    Args:
        shape: (S,) the subject's body shape.

    Returns:
        :class:`BodyParams` with B = T frames (shape repeated), in the body model's dtype.
    """
    if frames_per_key < 1:
        raise ValueError(f"frames_per_key must be >= 1, got {frames_per_key}")
    samples = motion_keys(body, shape, family, keys, seed)
    pose, orient, transl = [], [], []
    for k, a in enumerate(samples):
        b = samples[(k + 1) % len(samples)]
        for i in range(frames_per_key):
            s = 0.5 * (1.0 - np.cos(np.pi * i / frames_per_key))
            pose.append(interpolate_rotvecs(a.body_pose, b.body_pose, s))
            orient.append(interpolate_rotvecs(a.global_orient, b.global_orient, s))
            transl.append((1.0 - s) * a.transl + s * b.transl)
    kw = {"dtype": body.dtype, "device": body.device}
    t = len(pose)
    shape_t = torch.as_tensor(np.asarray(torch.as_tensor(shape).cpu()), **kw).reshape(1, -1)
    return BodyParams(shape=shape_t.expand(t, -1).clone(),
                      global_orient=torch.as_tensor(np.stack(orient), **kw),
                      body_pose=torch.as_tensor(np.stack(pose), **kw),
                      transl=torch.as_tensor(np.stack(transl), **kw))
