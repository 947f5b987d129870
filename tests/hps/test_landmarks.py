"""MediaPipe landmarks: pixel convention, body sides, the world frame's axes, round trips."""

from __future__ import annotations

import dataclasses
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


# ---------------------------------------------------------------- two readings
class _Mark:
    def __init__(self, x, y, z=0.0, visibility=1.0):
        self.x, self.y, self.z, self.visibility = x, y, z, visibility

    def HasField(self, name):  # noqa: N802 (MediaPipe's protobuf method)
        return False


class _Result:
    def __init__(self, marks: Landmarks | None, size: int):
        if marks is None:
            self.pose_landmarks = self.pose_world_landmarks = None
            return
        uv = marks.keypoints_px / size
        self.pose_landmarks = type("L", (), {"landmark": [
            _Mark(u, v, visibility=p) for (u, v), p in zip(uv, marks.visibility, strict=True)]})
        self.pose_world_landmarks = type("W", (), {"landmark": [
            _Mark(*w) for w in marks.world]})


class _FakePose:
    """Answers ``process`` with canned readings: one for the image, one for its mirror."""

    def __init__(self, direct: Landmarks | None, mirrored: Landmarks | None, size: int):
        self.answers = [_Result(direct, size), _Result(mirrored, size)]
        self.calls = 0

    def process(self, rgb):
        self.calls += 1
        return self.answers[self.calls - 1]


def _skeleton(size: int = 128) -> Landmarks:
    """An upright person's landmarks (the anny body's keypoints, front view), image-wide."""
    from icon.body import load_body_model
    from icon.render.camera import OrthoCamera

    body = load_body_model("anny")
    with torch.no_grad():
        out = body(body.default_params(1))
    kp = body.keypoints(out, "mediapipe33")[0].numpy().astype(np.float64)
    camera = OrthoCamera.fit(out.vertices[0].numpy(), image_size=size)
    world = (kp @ camera.rotation.T) * np.array([1.0, -1.0, -1.0])
    return Landmarks(camera.to_pixels(kp), np.ones(33), np.full(33, math.nan), world)


def test_the_mirror_reading_maps_back_onto_the_image() -> None:
    from icon.hps.landmarks import MIRRORED, _mirrored_back, reading_agreement

    size = 128
    marks = _skeleton(size)
    # what MediaPipe would read in rgb[:, ::-1]: u mirrored, sides swapped, world x negated
    seen = _mirrored_back(marks, size)
    back = _mirrored_back(seen, size)
    np.testing.assert_allclose(back.keypoints_px, marks.keypoints_px)
    np.testing.assert_allclose(back.world, marks.world)
    assert seen.source == MIRRORED
    # the subject's left wrist of the mirror reading sits where the image's right wrist is
    np.testing.assert_allclose(seen.keypoints_px[I["left_wrist"], 0],
                               size - marks.keypoints_px[I["right_wrist"], 0])
    assert reading_agreement(marks, marks) == pytest.approx(1.0)
    turned = dataclasses.replace(marks, keypoints_px=size - marks.keypoints_px)
    assert reading_agreement(marks, turned) == pytest.approx(-1.0)  # upside down


def test_detect_landmarks_keeps_a_contradicting_mirror_reading_as_the_alternative() -> None:
    from icon.hps.landmarks import DIRECT, MIRRORED, _mirrored_back

    size = 128
    rgb = np.zeros((size, size, 3), np.uint8)
    marks = _skeleton(size)
    as_mirrored = _mirrored_back(marks, size)  # the same person read in the mirror image
    as_mirrored = dataclasses.replace(as_mirrored, source=DIRECT)
    # both agree: the direct 2D, the world landmarks of the two averaged
    shifted = dataclasses.replace(as_mirrored, world=as_mirrored.world + [0.0, 0.0, 0.1])
    got = detect_landmarks(rgb, _FakePose(marks, shifted, size))
    np.testing.assert_allclose(got.keypoints_px, marks.keypoints_px)
    np.testing.assert_allclose(got.world, marks.world + [0.0, 0.0, 0.05])
    assert got.alternative is None and got.source == DIRECT
    # the mirror reads the person upside down: two readings, each with its own world
    upside = dataclasses.replace(as_mirrored, keypoints_px=size - as_mirrored.keypoints_px)
    got = detect_landmarks(rgb, _FakePose(marks, upside, size))
    np.testing.assert_allclose(got.world, marks.world)
    assert got.alternative is not None and got.alternative.source == MIRRORED
    assert [r.source for r in got.readings()] == [DIRECT, MIRRORED]
    assert got.reading(MIRRORED) is got.alternative
    np.testing.assert_allclose(got.alternative.keypoints_px, size - marks.keypoints_px)
    # only the mirror finds the person: its reading, mapped back
    got = detect_landmarks(rgb, _FakePose(None, as_mirrored, size))
    assert got.source == MIRRORED and got.alternative is None
    np.testing.assert_allclose(got.keypoints_px, marks.keypoints_px)
    assert detect_landmarks(rgb, _FakePose(None, None, size)) is None
    only = _FakePose(marks, upside, size)
    assert detect_landmarks(rgb, only, mirror_average=False).alternative is None
    assert only.calls == 1


def test_two_readings_round_trip_and_old_files_read() -> None:
    from icon.hps.landmarks import DIRECT, MIRRORED

    marks = dataclasses.replace(random_landmarks(0),
                                alternative=dataclasses.replace(random_landmarks(1),
                                                                source=MIRRORED))
    back = Landmarks.from_dict(json.loads(json.dumps(marks.as_dict(), allow_nan=False)))
    assert back.source == DIRECT and back.alternative.source == MIRRORED
    np.testing.assert_array_equal(back.alternative.keypoints_px, marks.alternative.keypoints_px)
    old = random_landmarks(2).as_dict()
    del old["source"], old["alternative"]  # a landmarks file written before the readings
    assert Landmarks.from_dict(old).source == DIRECT
    bad = marks.as_dict()
    bad["source"] = "rotated"
    with pytest.raises(ValueError, match="x.json: source must be one of"):
        Landmarks.from_dict(bad, where="x.json")
    obs = observation_from(marks, np.ones((8, 8), bool))
    assert obs.source == DIRECT and obs.alternative.source == MIRRORED
    assert obs.alternative.alternative is None and obs.alternative.mask is obs.mask
