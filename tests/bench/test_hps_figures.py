"""The hps bench's torso figures: the lean (the hips-to-shoulders line in the camera's
vertical plane) and the yaw (which way the torso faces about the vertical)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from icon.bench.hps import angle_difference_deg, torso_lean_deg, torso_yaw_deg
from icon.body.keypoints import COCO17, MEDIAPIPE33


def _torso(names, degrees: float) -> np.ndarray:
    """Keypoints with hips at y 0 and shoulders 0.5 m above, turned by ``degrees`` about
    the camera's x axis (+: top towards the viewer, +z)."""
    a = math.radians(degrees)
    up = 0.5 * np.array([0.0, math.cos(a), math.sin(a)])
    points = np.zeros((len(names), 3))
    for side, x in (("left", 0.15), ("right", -0.15)):
        points[names.index(f"{side}_hip")] = [x, 0.0, 0.0]
        points[names.index(f"{side}_shoulder")] = np.array([x, 0.0, 0.0]) + up
    return points


@pytest.mark.parametrize("degrees", [-20.0, 0.0, 7.5, 60.0])
def test_torso_lean_is_the_tilt_towards_the_camera(degrees):
    assert torso_lean_deg(_torso(COCO17, degrees)) == pytest.approx(degrees, abs=1e-9)
    assert torso_lean_deg(_torso(MEDIAPIPE33, degrees), "mediapipe33") == pytest.approx(
        degrees, abs=1e-9)


@pytest.mark.parametrize("degrees", [-170.0, -90.0, 0.0, 30.0, 135.0])
def test_torso_yaw_is_the_turn_about_the_vertical(degrees):
    """Facing the camera (its left at +x) is 0; turned about y by a right-handed angle, the
    facing direction (0, 0, 1) goes to (sin, 0, cos) and the yaw is that angle."""
    a = math.radians(degrees)
    turn = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0],
                     [-math.sin(a), 0.0, math.cos(a)]])
    for names, kind in ((COCO17, "coco17"), (MEDIAPIPE33, "mediapipe33")):
        points = _torso(names, 10.0) @ turn.T  # a lean does not change the yaw
        assert torso_yaw_deg(points, kind) == pytest.approx(degrees, abs=1e-9)


def test_angle_difference_wraps():
    assert angle_difference_deg(170.0, -170.0) == pytest.approx(-20.0)
    assert angle_difference_deg(-170.0, 170.0) == pytest.approx(20.0)
    assert angle_difference_deg(30.0, 10.0) == pytest.approx(20.0)
