"""MediaPipe landmarks: pixel convention, body sides, the world frame's axes, round trips."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from icon.body.keypoints import MEDIAPIPE33
from icon.hps.landmarks import (
    MASK_ALPHA_THRESHOLD,
    NUM_LANDMARKS,
    Landmarks,
    create_pose,
    detect_landmarks,
    mask_from_alpha,
    observation_from,
)

I = {name: i for i, name in enumerate(MEDIAPIPE33)}
SIZE = 512
#: yaw that turns the body's right side towards the camera (body frame: Rz(+yaw) moves the
#: subject's left, +X, towards +Y, away from a camera standing at -Y)
TURN_RIGHT_TO_CAMERA = 0.6
#: how far MediaPipe's 2D landmarks may lie from the body's own keypoints, pixels
PIXEL_TOLERANCE = 15.0
SKIN = (0.80, 0.60, 0.48)
BACKDROP = (0.7, 0.7, 0.7)


@pytest.fixture(scope="module")
def pose():
    with create_pose() as p:
        yield p


@pytest.fixture(scope="module")
def demo_frame() -> np.ndarray:
    """The demo person (dressed anny body) facing the camera, 512 x 512 RGB."""
    from icon.stages.demo import render_demo_frames

    return render_demo_frames(n_frames=1, size=SIZE, resolution=128)[0]


def render_turned(body, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bare anny body turned by ``yaw`` (radians about Z), shaded, front view.

    Returns: (512, 512, 3) uint8 RGB; (33, 2) its MediaPipe-33 keypoints in pixels;
    (33,) their NDC depth (larger = closer to the camera).
    """
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster, shade

    params = body.default_params(1)
    params.global_orient[0, 2] = yaw
    with torch.no_grad():
        out = body(params)
        keypoints = body.keypoints(out, "mediapipe33")[0].double().numpy()
    vertices = out.vertices[0].double().numpy()
    camera = OrthoCamera.fit(vertices, image_size=SIZE, margin=0.1)
    maps = RayCaster(vertices, body.faces.numpy(), SIZE).render("front", camera)
    albedo = np.broadcast_to(np.asarray(SKIN, np.float32), (SIZE, SIZE, 3))
    rgb = shade(maps, albedo, background=BACKDROP)
    return rgb, camera.to_pixels(keypoints), camera.to_ndc(keypoints)[:, 2]


def test_demo_frame_gives_33_landmarks_on_the_right_sides(demo_frame, pose) -> None:
    marks = detect_landmarks(demo_frame, pose)
    assert marks is not None
    assert marks.keypoints_px.shape == (NUM_LANDMARKS, 2) == (33, 2)
    assert marks.visibility.shape == marks.presence.shape == (33,)
    assert marks.world is not None and marks.world.shape == (33, 3)
    assert np.all((marks.keypoints_px > 0) & (marks.keypoints_px < SIZE))
    assert np.all((marks.visibility >= 0) & (marks.visibility <= 1))
    assert np.isnan(marks.presence).all()  # the legacy graph does not report presence
    # a front view: the subject's left is on the image's right (larger u) ...
    for part in ("wrist", "elbow", "shoulder", "hip", "knee", "ankle"):
        assert marks.keypoints_px[I[f"left_{part}"], 0] > marks.keypoints_px[I[f"right_{part}"], 0]
        # ... and at larger world x (x to the image right)
        assert marks.world[I[f"left_{part}"], 0] > marks.world[I[f"right_{part}"], 0]
    # v and world y point down: the nose above the hips, the ankles below
    assert marks.keypoints_px[I["nose"], 1] < marks.keypoints_px[I["left_hip"], 1]
    assert marks.world[I["nose"], 1] < 0 < marks.world[I["left_ankle"], 1]
    # world origin at the hip midpoint, metres
    hip_mid = (marks.world[I["left_hip"]] + marks.world[I["right_hip"]]) / 2
    np.testing.assert_allclose(hip_mid, 0.0, atol=0.02)
    assert 1.0 < marks.world[I["left_ankle"], 1] - marks.world[I["nose"], 1] < 2.0


@pytest.mark.parametrize("yaw", [TURN_RIGHT_TO_CAMERA, -TURN_RIGHT_TO_CAMERA])
def test_world_z_points_away_from_the_camera(body, pose, yaw: float) -> None:
    rgb, keypoints_px, depth = render_turned(body, yaw)
    marks = detect_landmarks(rgb, pose)
    assert marks is not None and marks.world is not None
    near, far = ("right", "left") if yaw > 0 else ("left", "right")
    for part in ("wrist", "shoulder", "hip"):
        # ground truth: the near side is closer to the camera (larger NDC depth) ...
        assert depth[I[f"{near}_{part}"]] > depth[I[f"{far}_{part}"]]
        # ... and MediaPipe gives it the smaller world z
        assert marks.world[I[f"{near}_{part}"], 2] < marks.world[I[f"{far}_{part}"], 2]
    # the 2D landmarks follow the pixel convention of the renderer (u = x * W, v = y * H)
    body_points = [I[n] for n in ("nose", "left_shoulder", "right_shoulder", "left_wrist",
                                  "right_wrist", "left_ankle", "right_ankle")]
    err = np.linalg.norm(marks.keypoints_px[body_points] - keypoints_px[body_points], axis=1)
    assert np.median(err) < PIXEL_TOLERANCE, err


def test_blank_image_gives_none() -> None:
    assert detect_landmarks(np.zeros((128, 128, 3), np.uint8)) is None  # creates its own Pose


def test_bad_image_is_rejected() -> None:
    with pytest.raises(ValueError, match="uint8"):
        detect_landmarks(np.zeros((16, 16, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        detect_landmarks(np.zeros((16, 16), np.uint8))


def random_landmarks(seed: int = 0, *, world: bool = True) -> Landmarks:
    rng = np.random.default_rng(seed)
    presence = rng.uniform(size=33)
    presence[::3] = math.nan
    return Landmarks(keypoints_px=rng.uniform(0, SIZE, (33, 2)), visibility=rng.uniform(size=33),
                     presence=presence, world=rng.normal(size=(33, 3)) if world else None)


@pytest.mark.parametrize("world", [True, False])
def test_as_dict_round_trips_through_json(world: bool) -> None:
    marks = random_landmarks(world=world)
    text = json.dumps(marks.as_dict(), allow_nan=False)  # strict JSON: NaN is written as null
    back = Landmarks.from_dict(json.loads(text))
    np.testing.assert_array_equal(back.keypoints_px, marks.keypoints_px)
    np.testing.assert_array_equal(back.visibility, marks.visibility)
    np.testing.assert_array_equal(back.presence, marks.presence)  # NaN == NaN here
    if world:
        np.testing.assert_array_equal(back.world, marks.world)
    else:
        assert back.world is None


def test_from_dict_errors_name_where() -> None:
    data = random_landmarks().as_dict()
    data["keypoints_px"] = data["keypoints_px"][:30]
    with pytest.raises(ValueError, match=r"f.json, frame 7: keypoints_px has shape \(30, 2\)"):
        Landmarks.from_dict(data, where="f.json, frame 7")
    with pytest.raises(ValueError, match="missing visibility"):
        Landmarks.from_dict({"keypoints_px": []}, where="x")


def test_observation_from_copies_and_checks_the_mask() -> None:
    marks = random_landmarks()
    alpha = np.zeros((64, 64), np.uint8)
    alpha[10:40, 20:30] = 255
    alpha[0, 0] = MASK_ALPHA_THRESHOLD  # not above the threshold: background
    obs = observation_from(marks, mask_from_alpha(alpha))
    assert obs.size == 64 and obs.mask.dtype == bool and obs.mask.sum() == 300
    np.testing.assert_array_equal(obs.keypoints_px, marks.keypoints_px)
    obs.keypoints_px[0] = -1
    assert marks.keypoints_px[0, 0] != -1  # a copy
    with pytest.raises(ValueError, match="square"):
        observation_from(marks, np.zeros((64, 32), bool))
