"""A filmed motion on an avatar: rotation smoothing, the world, travel, floor, retargeting."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from icon.avatar.retarget import (
    FilmedMotion,
    filmed_travel,
    retarget_motion,
    smooth_rotvecs,
    smooth_series,
)
from icon.body.model import BodyParams
from icon.render.camera import FRONT_VIEW, OrthoCamera, yaw_view
from icon.segment import Crop

#: the filmed subject (B) and the avatar (A): a short heavy body and a tall thin one
SHAPE_B = (0.2, 0.6, 0.5, 0.8, 0.3, 0.5)
SHAPE_A = (0.8, 0.6, 0.4, 0.2, 0.8, 0.5)


# ---------------------------------------------------------------- smoothing
def gaussian_reference(x: np.ndarray, sigma: float) -> np.ndarray:
    """A slow Gaussian filter of a 1-D signal: weights exp(-k^2 / 2 sigma^2) for |k| <=
    int(3 sigma + 0.5), normalised, the ends repeated."""
    radius = int(3 * sigma + 0.5)
    out = np.zeros(len(x))
    for t in range(len(x)):
        ks = range(-radius, radius + 1)
        w = np.array([np.exp(-k * k / (2 * sigma * sigma)) for k in ks])
        values = [x[min(max(t + k, 0), len(x) - 1)] for k in ks]
        out[t] = np.dot(w, values) / w.sum()
    return out


def test_one_axis_rotations_smooth_as_their_angle_even_where_it_wraps():
    """About one fixed axis the filter is the Gaussian filter of the angle, here a noisy
    ramp through pi, where the axis-angle vectors jump from +pi to -pi."""
    rng = np.random.default_rng(0)
    t = np.arange(40)
    angle = 2.6 + 0.03 * t + rng.normal(0.0, 0.05, len(t))  # 2.6 -> 3.8 rad
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    rotvecs = Rotation.from_rotvec(angle[:, None] * axis).as_rotvec()
    assert np.abs(np.diff(rotvecs, axis=0)).max() > 5.0  # the representation wraps
    for sigma in (1.0, 2.5):
        got = Rotation.from_rotvec(smooth_rotvecs(rotvecs, sigma))
        want = Rotation.from_rotvec(gaussian_reference(angle, sigma)[:, None] * axis)
        assert (got.inv() * want).magnitude().max() < 1e-9
    # a filter on the raw axis-angles would average +pi and -pi into nonsense
    naive = Rotation.from_rotvec(np.stack([gaussian_reference(rotvecs[:, i], 1.0)
                                           for i in range(3)], 1))
    assert (naive.inv() * Rotation.from_rotvec(smooth_rotvecs(rotvecs, 1.0))).magnitude().max() \
        > 1.0


def test_smoothing_keeps_shape_and_constants_and_reduces_jitter():
    rng = np.random.default_rng(1)
    base = Rotation.from_rotvec(rng.normal(size=(3, 3)))  # 3 joints
    jitter = Rotation.from_rotvec(rng.normal(0.0, 0.05, (50 * 3, 3)))
    seq = (Rotation.concatenate([base] * 50) * jitter).as_rotvec().reshape(50, 3, 3)
    out = smooth_rotvecs(seq, 2.0)
    assert out.shape == seq.shape
    err = lambda r: (Rotation.from_rotvec(r.reshape(-1, 3)).inv()  # noqa: E731
                     * Rotation.concatenate([base] * 50)).magnitude()
    assert err(out).mean() < 0.5 * err(seq).mean()  # white noise: about 1 / sqrt(7)
    constant = np.tile(base.as_rotvec(), (10, 1, 1))
    assert np.allclose(smooth_rotvecs(constant, 3.0), constant, atol=1e-12)
    assert np.array_equal(smooth_rotvecs(seq, 0.0), seq)
    ramp = np.linspace(0.0, 1.0, 30)[:, None] * np.ones(3)
    assert np.allclose(smooth_series(ramp, 2.0)[8:-8], ramp[8:-8])  # linear inside: kept
    noisy = rng.normal(size=20)
    assert np.allclose(smooth_series(noisy, 1.3), gaussian_reference(noisy, 1.3), atol=1e-12)
    with pytest.raises(ValueError, match="sigma"):
        smooth_rotvecs(seq, -1.0)
    with pytest.raises(ValueError, match=r"\(T, \.\.\., 3\)"):
        smooth_rotvecs(np.zeros((4, 2)), 1.0)


# ---------------------------------------------------------------- a filmed motion
def _filmed(body, n=5, step_m=0.1, camera_rotation=FRONT_VIEW, crop_step_px=0):
    """B walking to its right (+X) by ``step_m`` a frame in a fixed crop camera, arms
    moving; or standing still while the crop follows it (``crop_step_px``)."""
    from icon.avatar.motion import builtin_motion

    motion = builtin_motion(body, torch.tensor(SHAPE_B), keys=2, frames_per_key=(n + 1) // 2)
    motion = BodyParams(*(x[:n] for x in dataclasses.astuple(motion)))
    motion.transl = motion.transl.clone()
    motion.transl[:, 0] += step_m * torch.arange(n, dtype=motion.transl.dtype)
    motion.transl[:, 2] += 0.3  # the fit's height is arbitrary: the floor decides
    camera = OrthoCamera(rotation=camera_rotation, scale=1.1, translation=np.zeros(3),
                         image_size=512)
    crops = [Crop(x0=100 + crop_step_px * t, y0=20, side=600) for t in range(n)]
    return FilmedMotion(params=motion, cameras=[camera] * n, crops=crops,
                        frames=[f"{t:06d}" for t in range(n)])


def _floor_and_hips(body, shape):
    params = body.default_params(1)
    params.shape = torch.tensor([shape], dtype=body.dtype)
    with torch.no_grad():
        out = body(params)
    floor = float(out.vertices[0, :, 2].min())
    return floor, float(out.joints[0, 0, 2]) - floor


def test_retargeting_keeps_the_avatar_shape_and_the_motion_rotations(body):
    filmed = _filmed(body)
    out = retarget_motion(filmed, body, torch.tensor(SHAPE_A), smooth_sigma=0.0)
    assert out.batch_size == 5
    assert torch.allclose(out.shape, torch.tensor([SHAPE_A], dtype=out.shape.dtype).expand(5, -1))
    assert torch.allclose(out.body_pose, filmed.params.body_pose.to(out.body_pose.dtype),
                          atol=1e-6)
    assert torch.allclose(out.global_orient, filmed.params.global_orient.to(out.body_pose.dtype),
                          atol=1e-6)
    # feet on the floor of the avatar's zero pose in every frame
    floor, hips = _floor_and_hips(body, SHAPE_A)
    with torch.no_grad():
        lowest = body(out).vertices[..., 2].min(dim=1).values.numpy()
    assert np.allclose(lowest, floor, atol=1e-5)
    # travel: 0.1 m a frame to the right, relative to frame 0, scaled by the hip heights
    ratio = hips / _floor_and_hips(body, SHAPE_B)[1]
    assert ratio > 1.1  # A's legs are longer
    assert np.allclose(out.transl[:, 0].numpy(), 0.1 * np.arange(5) * ratio, atol=1e-5)
    assert np.allclose(out.transl[:, 1].numpy(), 0.0)


def test_travel_follows_the_crop_and_the_world_undoes_the_camera(body):
    """A subject standing still in the body frame while the crop slides 30 source pixels a
    frame to the right travels 30 / (scale * side / 2) metres a frame; a camera turned
    about the vertical turns the subject's orientation into the world."""
    filmed = _filmed(body, step_m=0.0, crop_step_px=30)
    assert np.allclose(filmed_travel(filmed, body), 30 * np.arange(5) / (1.1 * 600 / 2))
    still = dataclasses.replace(filmed, crops=None)
    assert np.array_equal(filmed_travel(still, body), np.zeros(5))
    yaw = 0.4
    turned = _filmed(body, camera_rotation=yaw_view(yaw))
    out = retarget_motion(turned, body, torch.tensor(SHAPE_A), smooth_sigma=0.0)
    # world = FRONT_VIEW^T @ yaw_view(yaw) @ body = Rz(-yaw) @ body
    want = Rotation.from_rotvec([0.0, 0.0, -yaw]) * Rotation.from_rotvec(
        turned.params.global_orient.double().numpy())
    got = Rotation.from_rotvec(out.global_orient.double().numpy())
    assert (got.inv() * want).magnitude().max() < 1e-5


def test_smoothing_applies_and_frame_zero_stays_at_the_origin(body):
    filmed = _filmed(body, n=8)
    out = retarget_motion(filmed, body, torch.tensor(SHAPE_A), smooth_sigma=1.5)
    assert float(out.transl[0, 0]) == 0.0
    want = smooth_rotvecs(filmed.params.body_pose.double().numpy(), 1.5)
    assert np.allclose(out.body_pose.double().numpy(), want, atol=1e-6)


def test_a_filmed_motion_needs_one_camera_per_frame(body):
    filmed = _filmed(body, n=3)
    with pytest.raises(ValueError, match="one camera, crop and frame id per body"):
        FilmedMotion(params=filmed.params, cameras=filmed.cameras[:2], crops=filmed.crops,
                     frames=filmed.frames)
