"""Body fitting: orientation from 3D landmarks, convergence, shared shape, divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from icon.bench.hps import procrustes_align
from icon.body import BodyParams
from icon.hps.fit import (
    MP_WORLD_TO_CAMERA,
    FitSettings,
    Observation,
    fit_frames,
    initial_orientation,
)
from icon.render.camera import FRONT_VIEW, OrthoCamera
from icon.render.raycast import RayCaster

SIZE = 256


def _observe(body, params: BodyParams, camera: OrthoCamera) -> tuple[Observation, np.ndarray]:
    """An exact observation of a body: its own keypoints, 3D landmarks and mask (the
    fits of exact observations run without the lifter, which corrects MediaPipe's)."""
    with torch.no_grad():
        out = body(params)
    kp = body.keypoints(out, "mediapipe33")[0].numpy().astype(np.float64)
    px = camera.to_pixels(kp)
    cam = kp @ camera.rotation.T
    hips = 0.5 * (cam[23] + cam[24])
    world = (cam - hips) @ MP_WORLD_TO_CAMERA  # camera frame -> MediaPipe's frame
    mask = RayCaster(out.vertices[0].numpy(), body.faces.numpy(), size=SIZE).render(
        "front", camera).mask
    coco = body.keypoints(out, "coco17")[0].numpy() @ camera.rotation.T
    return Observation(px, np.ones(33), world, mask, SIZE), coco


def _camera_for(body, params):
    with torch.no_grad():
        v = body(params).vertices[0].numpy()
    return OrthoCamera.fit(v, image_size=SIZE)


def _pose(body, yaw=0.3):
    from icon.body.anny_body import example_params

    p = example_params(body)
    p.global_orient[0] = torch.tensor([0.0, 0.0, yaw])
    return p


def test_initial_orientation_from_world_landmarks(body):
    for yaw in (-1.2, 0.0, 0.7, 2.5):
        p = body.default_params(1)
        p.global_orient[0, 2] = yaw
        obs, _ = _observe(body, p, OrthoCamera(image_size=SIZE, scale=0.9))
        est = torch.tensor(initial_orientation(obs))
        import roma

        diff = roma.rotvec_to_rotmat(est).T @ roma.rotvec_to_rotmat(p.global_orient[0].double())
        angle = math.degrees(roma.rotmat_to_rotvec(diff).norm())
        assert angle < 10.0, (yaw, angle)


def test_fit_converges_on_a_rendered_body(body):
    truth = _pose(body)
    camera = _camera_for(body, truth)
    obs, coco_true = _observe(body, truth, camera)
    (res,) = fit_frames(body, [obs], video=False,
                        settings=FitSettings(iterations=100, silhouette_size=128, lifter=None))
    assert res.ok, res.reason
    with torch.no_grad():
        out = body(res.params)
    coco_fit = body.keypoints(out, "coco17")[0].numpy() @ res.camera.rotation.T
    err_mm = np.linalg.norm(procrustes_align(coco_fit, coco_true) - coco_true, axis=1).mean() * 1e3
    assert err_mm < 30.0
    with torch.no_grad():
        start = body.keypoints(body(body.default_params(1)), "coco17")[0].numpy() @ FRONT_VIEW.T
    start_mm = np.linalg.norm(procrustes_align(start, coco_true) - coco_true, axis=1).mean() * 1e3
    assert err_mm < 0.5 * start_mm  # it moved from the rest pose towards the answer
    sil = RayCaster(out.vertices[0].numpy(), body.faces.numpy(), size=SIZE).render(
        "front", res.camera).mask
    assert (sil & obs.mask).sum() / (sil | obs.mask).sum() > 0.85
    assert res.losses["keypoint_median_px"] < 4.0


def test_video_fit_shares_one_shape(body):
    shape = torch.tensor([[0.2, 0.6, 0.5, 0.85, 0.7, 0.5]])
    observations = []
    for yaw, arm in ((0.0, 0.0), (0.3, -0.6), (0.6, -1.1)):
        p = body.default_params(1)
        p.shape = shape.clone()
        p.global_orient[0, 2] = yaw
        p.body_pose[0, body.joint_names.index("upperarm01.L"), 1] = arm
        observations.append(_observe(body, p, _camera_for(body, p))[0])
    results = fit_frames(body, observations, video=True,
                         settings=FitSettings(iterations=150, silhouette_size=128, lifter=None))
    shapes = torch.cat([r.params.shape for r in results])
    assert torch.equal(shapes, shapes[:1].expand_as(shapes))
    # the heavy, tall body's weight is recovered better than the default guess
    assert abs(shapes[0, 3] - shape[0, 3]) < abs(0.5 - shape[0, 3])
    assert all(r.ok for r in results)


def test_a_lower_inside_weight_swells_the_body_less_into_the_clothes(body):
    """Clothes widen the person's mask beyond the body (here by 6 px): the uncovered
    pixels pull the body out into them, less so at a lower ``silhouette_inside_weight``."""
    import cv2

    truth = _pose(body, yaw=0.0)
    camera = _camera_for(body, truth)
    obs, _ = _observe(body, truth, camera)
    true_area = obs.mask.sum()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (13, 13))
    obs.mask = cv2.dilate(obs.mask.astype(np.uint8), kernel).astype(bool)
    area = {}
    for inside in (1.0, 0.25):
        settings = FitSettings(iterations=100, silhouette_size=128, lifter=None,
                               silhouette_inside_weight=inside)
        (res,) = fit_frames(body, [obs], video=False, settings=settings)
        assert res.ok, res.reason
        with torch.no_grad():
            v = body(res.params).vertices[0].numpy()
        area[inside] = RayCaster(v, body.faces.numpy(), size=SIZE).render(
            "front", res.camera).mask.sum()
    # measured: 10296 and 9221 px, the true body 8455 px, the widened mask 14357 px
    assert true_area < area[0.25] < area[1.0] - 0.05 * true_area < obs.mask.sum(), area


def test_fit_starts_from_the_prior_mean(body):
    """The shape starts at (and the prior pulls towards) the body's default shape, its
    population's mean or given values; a wrong one is refused by name."""
    truth = _pose(body)
    obs, _ = _observe(body, truth, _camera_for(body, truth))
    still = dict(iterations=1, lr=1e-12, silhouette_size=64, lifter=None)
    for mean, expected in ((None, body.default_shape), ("population", body.population_shape),
                           ((0.2, 0.9, 0.3, 0.6, 0.5, 0.4), None)):
        (res,) = fit_frames(body, [obs], video=False,
                            settings=FitSettings(**still, shape_prior_mean=mean))
        expected = torch.tensor(mean) if expected is None else expected
        torch.testing.assert_close(res.params.shape[0], expected, atol=1e-6, rtol=0)
    for bad, what in (((0.5,) * 5, "6 values"), ((0.5,) * 5 + (1.5,), "outside"),
                      ("adults", "names known")):
        with pytest.raises(ValueError, match=what):
            fit_frames(body, [obs], video=False,
                       settings=FitSettings(**still, shape_prior_mean=bad))


def test_fit_overrides_read_key_value_pairs():
    from icon.hps.observe import fit_overrides, fit_settings

    got = fit_overrides(["silhouette_inside_weight=0.5", "lifter=null", "w_bones = 8"])
    assert got == {"silhouette_inside_weight": 0.5, "lifter": None, "w_bones": 8}
    assert fit_settings(got).silhouette_inside_weight == 0.5
    with pytest.raises(ValueError, match="KEY=VALUE"):
        fit_overrides(["silhouette_inside_weight"])
    with pytest.raises(ValueError, match="unknown fit setting"):
        fit_settings(fit_overrides(["silhouette_weight=0.5"]))


def test_divergence_is_reported(body):
    truth = body.default_params(1)
    obs, _ = _observe(body, truth, _camera_for(body, truth))
    rng = np.random.default_rng(0)
    obs.keypoints_px = rng.uniform(0, SIZE, size=(33, 2))  # landmarks that fit no body
    (res,) = fit_frames(body, [obs], video=False,
                        settings=FitSettings(iterations=20, silhouette_size=64))
    assert not res.ok and "diverged" in res.reason


def test_observations_must_share_a_size(body):
    a, _ = _observe(body, body.default_params(1), OrthoCamera(image_size=SIZE, scale=0.9))
    b = Observation(a.keypoints_px, a.visibility, a.world, a.mask[:128, :128], 128)
    with pytest.raises(ValueError, match="share one crop size"):
        fit_frames(body, [a, b], video=False)


def _fitted_bytes(results) -> bytes:
    arrays = [t.numpy() for r in results for t in (r.params.shape, r.params.global_orient,
                                                   r.params.body_pose)]
    arrays += [np.array([r.camera.scale, *r.camera.translation]) for r in results]
    return b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)


def test_fit_is_bit_identical_run_after_run(body, two_threads):
    # 256 px silhouettes: the gathers of the silhouette's contour edges exceed torch's
    # GRAIN_SIZE, where, unguarded, their gradient scatter uses float atomics
    truth = _pose(body)
    obs, _ = _observe(body, truth, _camera_for(body, truth))
    settings = FitSettings(iterations=20, silhouette_size=256, bones_phase=0.1,
                           silhouette_phase=0.2, lifter=None)
    runs = {_fitted_bytes(fit_frames(body, [obs], video=False, settings=settings))
            for _ in range(2)}
    assert len(runs) == 1


@pytest.mark.parametrize("video", [False, True])
def test_of_two_readings_the_fit_keeps_the_one_the_mask_agrees_with(body, video):
    """A frame with two contradicting readings of its landmarks (the person as they are,
    and upside down: the 2D landmarks and the 3D ones turned by 180 degrees in the image
    plane): both are fitted and the one whose body fills the mask is kept, whichever
    came first; in a video, among frames of one reading."""
    import dataclasses

    truth = _pose(body, yaw=0.2)
    obs, coco_true = _observe(body, truth, _camera_for(body, truth))
    turned = dataclasses.replace(obs, keypoints_px=SIZE - obs.keypoints_px,
                                 world=obs.world * [-1.0, -1.0, 1.0], source="mirrored")
    if video:  # the upside-down reading first
        two = dataclasses.replace(turned, source="direct",
                                  alternative=dataclasses.replace(obs, source="mirrored"))
        frames, kept, lost = [obs, two, obs], "mirrored", "direct"
    else:
        frames, kept, lost = [dataclasses.replace(obs, alternative=turned)], "direct", "mirrored"
    settings = FitSettings(iterations=60, silhouette_size=128, lifter=None)
    results = fit_frames(body, frames, video=video, settings=settings)
    res = results[1 if video else 0]
    assert res.ok and res.losses["landmarks_2d"] == kept
    errors = res.losses["readings"]
    assert set(errors) == {"direct", "mirrored"}
    assert errors[kept] < 0.3 < errors[lost]
    with torch.no_grad():
        coco_fit = body.keypoints(body(res.params), "coco17")[0].numpy() @ res.camera.rotation.T
    err_mm = np.linalg.norm(procrustes_align(coco_fit, coco_true) - coco_true, axis=1).mean() * 1e3
    assert err_mm < 40.0
    # a frame with one reading says so, and has no readings record
    plain = results[0] if video else fit_frames(body, [obs], video=False, settings=settings)[0]
    assert plain.losses["landmarks_2d"] == "direct" and "readings" not in plain.losses


def test_a_frame_fits_the_same_alone_or_among_others(body):
    """Image mode: every term is a mean over the frames of each frame's own term (the shape
    prior's too, one shape per frame; the landmark terms' weighted means per frame), so a
    frame's fit does not depend on the frames that share its batch (Adam is invariant to
    the gradient's scale): here a frame alone, and the same frame between another person
    and a copy of it whose landmarks are half hidden and whose 3D landmarks are missing."""
    import dataclasses

    truth = _pose(body)
    obs, _ = _observe(body, truth, _camera_for(body, truth))
    other = body.default_params(1)
    other_obs, _ = _observe(body, other, _camera_for(body, other))
    hidden = obs.visibility.copy()
    hidden[::2] = 0.05
    partial = dataclasses.replace(other_obs, visibility=hidden, world=None)
    settings = FitSettings(iterations=30, silhouette_size=64, bones_phase=0.2,
                           silhouette_phase=0.5, lifter=None)
    (alone,) = fit_frames(body, [obs], video=False, settings=settings)
    among = fit_frames(body, [other_obs, obs, partial], video=False, settings=settings)[1]
    np.testing.assert_allclose(among.params.shape.numpy(), alone.params.shape.numpy(),
                               atol=1e-4)
    np.testing.assert_allclose(among.params.body_pose.numpy(), alone.params.body_pose.numpy(),
                               atol=1e-3)
