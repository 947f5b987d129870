"""A filmed motion on an avatar: a video subject's fitted bodies, put in the avatar's world
and on the avatar's body.

A video's fits (stages ``fit_body`` and ``refine``) give, per frame, a body in that
frame's body frame and a weak-perspective camera to the frame's crop
(:mod:`icon.render.camera`), the crop being a square of the source frame
(:mod:`icon.segment`). :func:`retarget_motion` turns them into a motion of the avatar:

1. **World.** The avatar's world is the body frame of a level camera at yaw 0: Z up
   (the image's up), the camera looking along +Y at the front of a body that faces -Y.
   A frame whose camera has rotation ``R_t`` (body -> camera) has its body turned by
   ``W_t = FRONT_VIEW^T @ R_t`` into the world (the identity for the fit stage's cameras,
   which all are :data:`~icon.render.camera.FRONT_VIEW`), so
   ``global_orient_world = log(W_t exp(global_orient_t))``. The subject keeps the heading
   it was filmed with: rendered from the front, the avatar turns as the subject did.
2. **Smoothing.** Per-frame fits jitter. Every joint's rotation sequence and the root's
   orientation are filtered over time by :func:`smooth_rotvecs` (a Gaussian of
   ``sigma`` frames in the tangent space of each frame's rotation, not on raw
   axis-angles, which jump where an angle wraps), the travel by :func:`smooth_series`.
3. **Travel.** The root moves across the image as the subject did: the fitted root
   joint's position in the source frame (the crop camera's projection carried out of the
   crop) relative to the first frame, converted to metres with the median of the
   frames' scales (source pixels per metre = ``camera.scale * crop.side / 2``), along the
   world's +X. Depth cannot be told from a weak-perspective camera and the image's
   vertical is replaced by the floor contact (4.), so the root travels sideways only.
4. **Floor.** Each frame is lifted or lowered so that the avatar body's lowest vertex is
   at the floor of its zero pose, as the built-in motions stand
   (:mod:`icon.avatar.motion`): feet on the ground, whatever the fit's height. A jump is
   therefore not reproduced.
5. **Retargeting.** The avatar's body shape replaces the subject's; the joint rotations
   are kept (anny's rotations are about axes aligned with the body frame, so the same
   rotations give the same pose on another skeleton); the travel is scaled by the ratio
   of the two bodies' hip heights (a longer leg takes a longer step).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from icon.avatar.export import body_joint_parents, zero_pose
from icon.body.model import BodyModel, BodyParams
from icon.render.camera import FRONT_VIEW, OrthoCamera
from icon.segment import Crop, crop_to_frame

#: default temporal smoothing of a filmed motion, in frames (Gaussian sigma)
DEFAULT_SMOOTH_SIGMA = 1.0
#: the Gaussian window reaches this many sigmas each side
TRUNCATE = 3.0
#: frames per body forward when placing a long motion on the floor
_CHUNK = 64


@dataclasses.dataclass
class FilmedMotion:
    """A video subject's fitted bodies, as the fit and refine stages left them.

    Attributes:
        params: :class:`BodyParams` with B = T frames in time order, each in its frame's
            body frame (metres, radians).
        cameras: T cameras, body frame -> the frame's crop NDC.
        crops: T crops in source-frame pixels (:class:`~icon.segment.Crop`), or None when
            unknown (the motion then does not travel).
        frames: T frame ids.
    """

    params: BodyParams
    cameras: list[OrthoCamera]
    crops: list[Crop] | None
    frames: list[str]

    def __post_init__(self) -> None:
        n = self.params.batch_size
        if len(self.cameras) != n or len(self.frames) != n or \
                (self.crops is not None and len(self.crops) != n):
            raise ValueError(f"a filmed motion needs one camera, crop and frame id per body "
                             f"({n}), got {len(self.cameras)} cameras, "
                             f"{None if self.crops is None else len(self.crops)} crops and "
                             f"{len(self.frames)} ids")


def _window(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer offsets (2 r + 1,) and normalised Gaussian weights, r = int(TRUNCATE sigma + 0.5)."""
    radius = int(TRUNCATE * sigma + 0.5)
    offsets = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 * (offsets / sigma) ** 2)
    return offsets, weights / weights.sum()


def _neighbours(n: int, offset: int) -> np.ndarray:
    """(n,) index of each frame's neighbour ``offset`` frames away, the ends repeated."""
    return np.clip(np.arange(n) + offset, 0, n - 1)


def smooth_series(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter over time (axis 0) of (T, ...) values: ``sum_k w_k x_{t+k}`` with
    ``w_k`` proportional to ``exp(-k^2 / (2 sigma^2))`` for ``|k| <= TRUNCATE sigma``,
    ``sigma`` in frames, the ends repeated. ``sigma`` 0: a copy."""
    values = np.asarray(values, dtype=np.float64)
    if sigma < 0:
        raise ValueError(f"sigma must be >= 0, got {sigma}")
    if sigma == 0 or len(values) < 2:
        return values.copy()
    offsets, weights = _window(sigma)
    return sum(w * values[_neighbours(len(values), k)]
               for k, w in zip(offsets, weights, strict=True))


def smooth_rotvecs(rotvecs: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter over time of rotation sequences, ``sigma`` in frames.

    Frame ``t``'s result is ``R_t exp(sum_k w_k log(R_t^-1 R_{t+k}))``: the Gaussian-
    weighted mean of its neighbours in the tangent space at ``R_t`` (one Gauss-Newton step
    of the weighted Karcher mean), with the ends repeated as :func:`smooth_series` does.
    For rotations about one fixed axis it is exactly :func:`smooth_series` of the angle
    (while neighbours are less than pi apart), wherever the angle wraps.

    Args:
        rotvecs: (T, ..., 3) axis-angles, radians.
        sigma: frames, >= 0 (0: a copy).

    Returns:
        (T, ..., 3) float64 axis-angles, radians.
    """
    r = np.asarray(rotvecs, dtype=np.float64)
    if r.ndim < 2 or r.shape[-1] != 3:
        raise ValueError(f"rotvecs must be (T, ..., 3), got shape {r.shape}")
    if sigma < 0:
        raise ValueError(f"sigma must be >= 0, got {sigma}")
    n = len(r)
    if sigma == 0 or n < 2:
        return r.copy()
    flat = r.reshape(n, -1, 3)
    centre = Rotation.from_rotvec(flat.reshape(-1, 3))
    step = np.zeros_like(flat)
    offsets, weights = _window(sigma)
    for k, w in zip(offsets, weights, strict=True):
        neighbour = Rotation.from_rotvec(flat[_neighbours(n, k)].reshape(-1, 3))
        step += w * (centre.inv() * neighbour).as_rotvec().reshape(flat.shape)
    return (centre * Rotation.from_rotvec(step.reshape(-1, 3))).as_rotvec().reshape(r.shape)


def _forward(body: BodyModel, params: BodyParams):
    """(vertices (T, V, 3), joints (T, J_all, 3)) float64 numpy of ``params``, in chunks."""
    verts, joints = [], []
    p = params.to(dtype=body.dtype, device=body.device)
    with torch.no_grad():
        for start in range(0, p.batch_size, _CHUNK):
            out = body(BodyParams(*(x[start:start + _CHUNK] for x in dataclasses.astuple(p))))
            verts.append(out.vertices.detach().cpu().double().numpy())
            joints.append(out.joints.detach().cpu().double().numpy())
    return np.concatenate(verts), np.concatenate(joints)


def _zero_pose_heights(body: BodyModel, shape: torch.Tensor) -> tuple[float, float]:
    """(floor z, hip height) of body shape ``shape`` (S,) in its zero pose, metres: the
    lowest vertex's z, and the root joint's height above it."""
    out = zero_pose(body, shape)
    verts, joints = out.vertices[0].cpu().double(), out.joints[0].cpu().double()
    floor = float(verts[:, 2].min())
    return floor, float(joints[body_joint_parents(body).index(-1), 2]) - floor


def filmed_travel(filmed: FilmedMotion, body: BodyModel) -> np.ndarray:
    """(T,) float64 metres: how far the subject's root joint has moved to the image's right
    since the first frame (see the module docstring, 3.); zeros without crops."""
    n = filmed.params.batch_size
    if filmed.crops is None:
        return np.zeros(n)
    _, joints = _forward(body, filmed.params)
    root = joints[:, body_joint_parents(body).index(-1)]
    crops = [Crop.from_any(c) for c in filmed.crops]
    u = np.array([crop_to_frame(cam.to_pixels(root[t]), crop, cam.image_size)[0]
                  for t, (cam, crop) in enumerate(zip(filmed.cameras, crops, strict=True))])
    per_metre = np.median([cam.scale * crop.side / 2.0
                           for cam, crop in zip(filmed.cameras, crops, strict=True)])
    return (u - u[0]) / per_metre


def retarget_motion(filmed: FilmedMotion, body: BodyModel, shape: torch.Tensor | np.ndarray,
                    smooth_sigma: float = DEFAULT_SMOOTH_SIGMA) -> BodyParams:
    """The filmed motion in the avatar's world, on the body of shape ``shape`` (see the
    module docstring).

    Args:
        filmed: the subject's fitted bodies and cameras.
        body: the body model both were fitted with (anny).
        shape: (S,) or (1, S) the avatar's body shape.
        smooth_sigma: temporal smoothing, frames (0: none).

    Returns:
        :class:`BodyParams` with B = T frames, the avatar's shape in every frame, world
        frame (metres, Z up), in the body model's dtype; frame 0's root is above the
        world's origin (x = y = 0).
    """
    p = filmed.params
    n = p.batch_size
    if n < 1:
        raise ValueError("a filmed motion needs at least one frame")
    shape = torch.as_tensor(np.asarray(torch.as_tensor(shape).detach().cpu()),
                            dtype=body.dtype, device=body.device).reshape(1, -1)
    world_from_body = np.stack([FRONT_VIEW.T @ np.asarray(c.rotation) for c in filmed.cameras])
    orient = (Rotation.from_matrix(world_from_body)
              * Rotation.from_rotvec(p.global_orient.detach().cpu().double().numpy())).as_rotvec()
    orient = smooth_rotvecs(orient, smooth_sigma)
    pose = smooth_rotvecs(p.body_pose.detach().cpu().double().numpy(), smooth_sigma)

    travel = smooth_series(filmed_travel(filmed, body), smooth_sigma)
    floor, hips = _zero_pose_heights(body, shape[0])
    _, filmed_hips = _zero_pose_heights(body, p.shape.detach().mean(0))
    transl = np.zeros((n, 3))
    transl[:, 0] = (travel - travel[0]) * hips / filmed_hips

    kw = {"dtype": body.dtype, "device": body.device}
    out = BodyParams(shape=shape.expand(n, -1).clone(), global_orient=torch.as_tensor(orient, **kw),
                     body_pose=torch.as_tensor(pose, **kw), transl=torch.as_tensor(transl, **kw))
    verts, _ = _forward(body, out)
    transl[:, 2] = floor - verts[..., 2].min(axis=1)
    out.transl = torch.as_tensor(transl, **kw)
    return out
