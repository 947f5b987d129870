"""The body fitted inside a clothed scan; orthographic triangulation of landmarks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.geometry.query import MeshQuery
from icon.hps.scan_fit import ScanFitSettings, fit_body_to_scan, triangulate
from icon.render.camera import OrthoCamera, yaw_view


def _cameras() -> list[OrthoCamera]:
    return [OrthoCamera(rotation=yaw_view(np.radians(a)), scale=1.0 + 0.1 * i,
                        translation=np.array([0.05 * i, -0.1, 0.0]), image_size=512)
            for i, a in enumerate((0.0, 45.0, -45.0, 90.0))]


def test_triangulate_recovers_points_and_discounts_a_wrong_view() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.5, 0.5, size=(12, 3))
    cams = _cameras()
    px = np.stack([c.to_pixels(points) for c in cams])
    weights = np.ones((4, 12))
    got, support = triangulate(cams, px, weights)
    np.testing.assert_allclose(got, points, atol=1e-9)
    np.testing.assert_allclose(support, 4.0)
    # one view swaps two points (as MediaPipe's left and right): the others outvote it
    bad = px.copy()
    bad[1, [0, 1]] = bad[1, [1, 0]]
    got, _ = triangulate(cams, bad, weights)
    assert np.linalg.norm(got[:2] - points[:2], axis=1).max() < 0.01  # metres
    # a point seen in one view only is not constrained
    weights[1:, 5] = 0.0
    _, support = triangulate(cams, px, weights)
    assert support[5] == 0.0 and support[4] == 4.0


@pytest.fixture(scope="module")
def clothed_subject(body):
    from icon.synth.generate import subject_views

    view, = subject_views(body, "test-fp", 0, 0)  # loose trousers
    return view.subject


def _outside(mesh_vertices, mesh_faces, vertices, margin_m: float) -> float:
    from icon.hps.scan_fit import _face_normals

    hit = MeshQuery(mesh_vertices, mesh_faces).closest(vertices, sign=False)
    d = ((vertices - hit.points) * _face_normals(mesh_vertices, mesh_faces)[hit.face]).sum(-1)
    return float((d > margin_m).mean())


@pytest.mark.slow  # a synthetic subject (~10 s) and 100 fit iterations (~12 s)
def test_scan_fit_recovers_the_body_under_synthetic_clothes(body, clothed_subject) -> None:
    from icon.body.perturb import perturb_params

    subject = clothed_subject
    with torch.no_grad():
        out = body(subject.params)
        true_v = out.vertices[0].double().numpy()
        keypoints = body.keypoints(out, "mediapipe33")[0].double().numpy()
    rng = np.random.default_rng(0)
    start = perturb_params(body, subject.params, rng, scale=1.0)  # the paper's noise
    with torch.no_grad():
        start_err = np.linalg.norm(body(start).vertices[0].numpy() - true_v, axis=1).mean()
    noisy = keypoints + rng.normal(scale=0.02, size=keypoints.shape)  # triangulation-like
    fit = fit_body_to_scan(body, subject.mesh_vertices, subject.mesh_faces, start,
                           keypoints=noisy, settings=ScanFitSettings(iterations=100))
    err = np.linalg.norm(fit.vertices - true_v, axis=1).mean()
    # measured: 12.0 cm -> 1.10 cm per vertex
    assert start_err > 0.1
    assert err < 0.02, f"mean vertex error {100 * err:.2f} cm"
    # the body is inside the clothes (where skin shows, the clothed surface is the skin)
    assert _outside(subject.mesh_vertices, subject.mesh_faces, fit.vertices, 0.01) < 0.01
    assert fit.params.shape.shape == (1, body.num_shape)
