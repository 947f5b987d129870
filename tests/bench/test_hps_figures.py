"""The hps bench's lean figure: the hips-to-shoulders line in the camera's vertical plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from icon.bench.hps import torso_lean_deg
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
