"""A real scan's conventions: its frame becomes the body frame; PIFu's camera an OrthoCamera."""

from __future__ import annotations

import json

import numpy as np
import pytest

from icon.eval.scan import (
    M_PER_CM,
    SCAN_TO_BODY,
    pifu_camera,
    read_cameras,
    read_scan,
    scan_to_body,
    yaw_rotation_deg,
)
from icon.paths import shared_dir
from icon.render.camera import FRONT_VIEW

SCAN = shared_dir() / "real" / "scans" / "rp_dennis_posed_004"


def test_scan_frame_becomes_the_body_frame() -> None:
    # the scan: cm, Y up, the person faces +Z, their left is +X
    up, forward, left = scan_to_body([[0, 100, 0], [0, 0, 100], [100, 0, 0]])
    np.testing.assert_allclose(up, [0, 0, 1])  # body frame: Z up
    np.testing.assert_allclose(forward, [0, -1, 0])  # faces -Y
    np.testing.assert_allclose(left, [1, 0, 0])  # the subject's left is +X
    assert np.linalg.det(SCAN_TO_BODY) == pytest.approx(1.0)  # a rotation, not a mirror
    assert M_PER_CM == 0.01


def _pifu_pixels(entry: dict, p_cm: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """PIFu's own formulas, as its cameras.json README states them."""
    q = (np.asarray(entry["R"]) @ (p_cm - np.asarray(entry["center"])).T).T
    k = entry["scale"] / entry["ortho_ratio"]
    return np.stack([size / 2 + q[:, 0] * k, size / 2 - q[:, 1] * k], 1), q[:, 2]


@pytest.mark.parametrize("yaw", [0, 45, 180, 270])
def test_pifu_camera_reproduces_pifu_projection(yaw: int) -> None:
    rng = np.random.default_rng(yaw)
    entry = {"ortho_ratio": 0.4, "scale": 0.96, "center": [-1.0, 92.5, 1.0],
             "R": yaw_rotation_deg(yaw).tolist()}
    p_cm = rng.uniform([-40, 0, -30], [40, 185, 30], size=(100, 3))
    cam = pifu_camera(entry, 512)
    uv, depth = _pifu_pixels(entry, p_cm, 512)
    body = scan_to_body(p_cm)
    np.testing.assert_allclose(cam.to_pixels(body), uv, atol=1e-9)
    ndc_z = cam.to_ndc(body)[:, 2]  # towards the viewer, like PIFu's depth
    np.testing.assert_allclose(ndc_z, depth * 0.96 / 0.4 / 256, atol=1e-12)
    if yaw == 0:  # PIFu's front camera is our FRONT_VIEW
        np.testing.assert_allclose(cam.rotation, FRONT_VIEW, atol=1e-12)


def test_pifu_camera_rejects_a_non_rotation() -> None:
    entry = {"ortho_ratio": 0.4, "scale": 1.0, "center": [0, 0, 0],
             "R": np.diag([1.0, 1.0, -1.0]).tolist()}
    with pytest.raises(ValueError, match="rotation"):
        pifu_camera(entry)


def test_read_cameras_orders_views(tmp_path) -> None:
    entry = {"ortho_ratio": 0.4, "scale": 1.0, "center": [0, 0, 0], "R": np.eye(3).tolist()}
    (tmp_path / "cameras.json").write_text(json.dumps({"90": entry, "0": entry, "45": entry}))
    assert list(read_cameras(tmp_path / "cameras.json")) == [0, 45, 90]


@pytest.mark.skipif(not SCAN.is_dir(), reason=f"no real scan at {SCAN} (shared data absent)")
def test_scan_vertices_project_onto_their_masks() -> None:
    from icon.render.raycast import RayCaster

    scan = read_scan(SCAN, yaws=[0, 90, 225])
    assert 1.8 < np.ptp(scan.vertices[:, 2]) < 1.95  # 187 cm tall, Z up, metres
    caster = RayCaster(scan.vertices, scan.faces, size=512)
    for view in scan.views.values():
        uv = view.camera.to_pixels(scan.vertices)
        ys, xs = np.nonzero(view.mask)
        # the projected vertices span the mask's bounding box to the pixel
        np.testing.assert_allclose(uv.min(0), [xs.min(), ys.min()], atol=1.0)
        np.testing.assert_allclose(uv.max(0), [xs.max() + 1, ys.max() + 1], atol=1.0)
        front = caster.render("front", view.camera)
        iou = (front.mask & view.mask).sum() / (front.mask | view.mask).sum()
        assert iou > 0.99
        assert (front.normal[front.mask][:, 2] > 0).mean() > 0.99  # outward, to the viewer
