"""The real-data bench: skipped with a clear JSON line without the shared data; one view
end to end when the scan is there."""

from __future__ import annotations

import json
import math

import pytest

from icon.bench.__main__ import main
from icon.bench.real import SCAN_SUBDIR, run
from icon.paths import shared_dir

SCAN = shared_dir() / SCAN_SUBDIR


def test_skips_with_a_json_line_without_the_shared_folder(tmp_path, capsys) -> None:
    assert main(["real", "--shared", str(tmp_path / "absent"), "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out.strip().splitlines()[-1])
    assert result["bench"] == "real" and result["skipped"] is True
    assert "skipped" in captured.err and str(tmp_path / "absent") in result["reason"]
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.slow  # the whole chain on one view: about a minute on 2 free cores
@pytest.mark.skipif(not SCAN.is_dir(), reason=f"no real scan at {SCAN} (shared data absent)")
def test_one_view_end_to_end(tmp_path) -> None:
    # quick settings (a coarser grid, a shorter scan fit): this checks the machinery; the
    # figures to report come from the full bench
    r = run(views=[0], out_dir=tmp_path, resolution=128, scan_fit_iterations=60)
    assert r["skipped"] is False and r["views_scored"] == [0], r["failed_views"]
    view = r["per_view"]["0"]
    for key in ("real_chamfer_cm", "real_p2s_cm", "real_body_chamfer_cm",
                "real_chamfer_cm_gtbody", "real_normal_front_deg", "body_copy_front_deg"):
        assert math.isfinite(view[key]) and view[key] > 0, key
    assert view["real_chamfer_cm"] < 6.0  # cm: the aligned mesh is on the scan
    assert view["real_chamfer_cm_gtbody"] < 4.0  # no alignment: the frames agree
    assert 0.9 < view["mask_iou"] <= 1.0  # MediaPipe's person against the scan's mask
    assert 0.8 < view["icp_scale"] < 1.25  # the cameras' start is close
    assert 0 < view["real_normal_front_deg"] < 60 and 0 < view["real_normal_back_deg"] < 60
    assert 0 < view["real_fit_pa_mpjpe_mm"] < 200 and 0 < view["real_landmarks_pa_mpjpe_mm"] < 200
    for key in ("real_fit_chamfer_cm_gtpose", "real_fit_chamfer_cm_gtshape"):
        assert 0 < view[key] < 6.0, key
    assert len(view["fit_shape"]) == len(view["refined_shape"]) == 6
    assert r["real_clothing_gain_cm"] == pytest.approx(
        r["real_body_chamfer_cm"] - r["real_chamfer_cm"], abs=2e-3)
    assert r["scan_fit_chamfer_cm"] < 4.0
    assert set(r["targets"]) == set(r["targets_met"])
    assert (tmp_path / "view_000_normals.png").is_file()
    assert (tmp_path / "view_000_side.png").is_file()
    json.dumps(r)  # the last line must serialise


def test_joint_errors_against_the_scan_body(body) -> None:
    """Landmarks and a fit that are the scan body itself score 0 (any camera, any
    similarity); another pose scores its joints' distance; no lifter, no lifted figure."""
    from types import SimpleNamespace

    import numpy as np
    import torch
    from scipy.spatial.transform import Rotation

    from icon.bench.real import JOINT_KEYS, _Front, joint_errors
    from icon.hps.fit import MP_WORLD_TO_CAMERA
    from icon.hps.landmarks import Landmarks
    from icon.render.camera import FRONT_VIEW, OrthoCamera

    rot = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    camera = OrthoCamera(rotation=FRONT_VIEW @ rot.T, scale=1.2)
    params = body.default_params(1)
    with torch.no_grad():
        mp33 = body.keypoints(body(params), "mediapipe33")[0].double().numpy()
    world = 1.1 * mp33 @ (MP_WORLD_TO_CAMERA @ camera.rotation).T + 0.3  # scaled, shifted
    marks = Landmarks(keypoints_px=np.zeros((33, 2)), visibility=np.ones(33),
                      presence=np.ones(33), world=world)

    fit = SimpleNamespace(params=params, camera=camera)
    front = _Front(0, None, np.zeros((512, 512), bool), None, camera, marks, fit, {})
    same = joint_errors(body, front, params, None)
    assert set(same) == set(JOINT_KEYS)
    for key in ("real_landmarks_pa_mpjpe_mm", "real_fit_pa_mpjpe_mm",
                "real_landmarks_depth_mm", "real_fit_depth_mm"):
        assert same[key] == pytest.approx(0.0, abs=0.1), key
    assert same["real_lifted_pa_mpjpe_mm"] is None
    bent = body.default_params(1)
    bent.body_pose[0, list(body.joint_names).index("upperleg01.L"), 0] = -1.2  # thigh up
    moved = joint_errors(body, front, bent, None)
    assert moved["real_fit_pa_mpjpe_mm"] > 20 and moved["real_landmarks_pa_mpjpe_mm"] > 20


def test_swapped_bodies_take_one_part_from_the_scan_body(body) -> None:
    """``gtshape`` is the fit with the scan body's phenotypes, ``gtpose`` with its joint
    angles; swapping in the fit's own parameters changes nothing."""
    import numpy as np
    import torch

    from icon.bench.real import _swapped_bodies

    fit = body.default_params(1)
    fit.global_orient[0, 2] = 0.4
    other = body.default_params(1)
    other.shape = torch.tensor([[0.1, 0.9, 0.7, 0.2, 0.8, 0.3]])
    other.body_pose[0, list(body.joint_names).index("upperleg01.L"), 0] = -1.0
    other.global_orient[0, 0] = 1.0  # never taken
    with torch.no_grad():
        own = body(fit).vertices[0].double().numpy()
    same = _swapped_bodies(body, fit, fit)
    for v in same.values():
        np.testing.assert_array_equal(v, own)
    swapped = _swapped_bodies(body, fit, other)
    for name, field in (("gtshape", "shape"), ("gtpose", "body_pose")):
        expected = fit.detach().clone()
        setattr(expected, field, getattr(other, field).clone())
        with torch.no_grad():
            np.testing.assert_allclose(swapped[name], body(expected).vertices[0].double().numpy())
        assert np.abs(swapped[name] - own).max() > 0.05  # metres: it moved
