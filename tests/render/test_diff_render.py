"""Differentiable renderer: agreement with the ray-caster, gradcheck, and optimisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from icon.render.camera import OrthoCamera
from icon.render.diff import DiffRenderer, coverage, rasterize
from icon.render.raycast import RayCaster


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def test_agrees_with_raycaster_on_posed_body(posed_body):
    v, f = posed_body
    cam = OrthoCamera.fit(v, image_size=512)
    front, back = RayCaster(v, f, size=512).render_pair(cam)
    maps = DiffRenderer(torch.from_numpy(f), size=512).render(cam.to_ndc(torch.from_numpy(v)))
    sil = maps.silhouette.numpy() > 0.5
    iou = (sil & front.mask).sum() / (sil | front.mask).sum()
    assert iou >= 0.99
    both = maps.mask.numpy() & front.mask
    assert _angle_deg(maps.normal_front.numpy()[both], front.normal[both]).mean() <= 1.0
    assert _angle_deg(maps.normal_back.numpy()[both], back.normal[both]).mean() <= 1.0
    # the same triangle wins almost everywhere (ties only on shared edges)
    assert (maps.face_front.numpy()[both] == front.face_id[both]).mean() > 0.99
    vis = maps.face_visibility(len(f)).numpy()
    np.testing.assert_array_equal(vis, RayCaster(v, f, size=512).face_visibility(
        RayCaster(v, f, size=512).render("front", cam)))


def test_rasterize_sphere_coverage():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    v = torch.tensor(m.vertices)
    f = torch.tensor(m.faces)
    front, back = rasterize(v, f, 64)
    assert torch.equal(front >= 0, back >= 0)
    facing = torch.linalg.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[:, 2]
    assert (facing[front[front >= 0]] > 0).all() and (facing[back[back >= 0]] < 0).all()


def test_coverage_is_the_rasterised_mask(posed_body):
    v, f = posed_body
    cam = OrthoCamera.fit(v, image_size=256)
    ndc, faces = cam.to_ndc(torch.from_numpy(v)).float(), torch.from_numpy(f).long()
    front, _ = rasterize(ndc, faces, 256)
    assert torch.equal(coverage(ndc, faces, 256), front >= 0)


def _small_mesh():
    m = trimesh.creation.icosphere(subdivisions=1, radius=0.45)
    g = torch.Generator().manual_seed(3)
    v = torch.tensor(m.vertices) * torch.tensor([1.0, 1.3, 0.8])
    v = v + 0.03 * torch.randn(v.shape, generator=g, dtype=torch.float64)
    v = v + torch.tensor([0.071, -0.043, 0.0])
    return v, torch.tensor(m.faces)


def test_gradcheck_float64():
    v, f = _small_mesh()
    renderer = DiffRenderer(f, size=24, sigma_px=1.0, band_px=3)

    def render(x):
        maps = renderer.render(x)
        return maps.normal_front, maps.normal_back, maps.silhouette

    x = v.clone().requires_grad_(True)
    out = render(x)
    # the silhouette must actually depend on the vertices at the boundary
    (g,) = torch.autograd.grad(out[2].sum(), x)
    assert g.abs().sum() > 0
    assert torch.autograd.gradcheck(render, (x,), eps=1e-6, atol=1e-5, rtol=1e-3)


def _body_render(body, camera, renderer, params):
    out = body(params)
    return renderer.render(camera.to_ndc(out.vertices[0]))


def test_silhouette_alone_recovers_a_shift(body):
    """Shift the body by 5% of the image width; the silhouette loss moves it back."""
    size = 256
    rest = body.default_params(1)
    with torch.no_grad():
        v0 = body(rest).vertices[0]
    cam = OrthoCamera.fit(v0.double().numpy(), image_size=size)
    caster = RayCaster(v0.numpy(), body.faces.numpy(), size=size)
    target = torch.from_numpy(caster.render("front", cam).mask).float()
    renderer = DiffRenderer(body.faces, size=size)
    shift_m = 0.05 * 2.0 / cam.scale  # 5% of the width (2 NDC units), in metres
    params = body.default_params(1)
    params.transl = torch.tensor([[shift_m, 0.0, 0.0]], requires_grad=True)
    opt = torch.optim.Adam([params.transl], lr=0.004)
    for _ in range(150):
        opt.zero_grad()
        maps = _body_render(body, cam, renderer, params)
        loss = (maps.silhouette - target).abs().mean()
        loss.backward()
        params.transl.grad[:, 1] = 0.0  # depth does not change an orthographic image
        opt.step()
    residual = abs(params.transl[0, 0].item()) * cam.scale / 2.0  # fraction of the width
    assert residual < 0.005, f"residual {residual:.4f} of the image width"
    assert abs(params.transl[0, 2].item()) * cam.scale / 2.0 < 0.005


def test_normal_loss_alone_corrects_a_rotation(body):
    """Turn the body by 10 degrees; the front+back normal loss turns it back."""
    size = 256
    rest = body.default_params(1)
    with torch.no_grad():
        v0 = body(rest).vertices[0]
    cam = OrthoCamera.fit(v0.double().numpy(), image_size=size)
    renderer = DiffRenderer(body.faces, size=size)
    with torch.no_grad():
        target = _body_render(body, cam, renderer, rest)
    params = body.default_params(1)
    params.global_orient = torch.tensor([[0.0, 0.0, math.radians(10.0)]], requires_grad=True)
    opt = torch.optim.Adam([params.global_orient], lr=0.01)
    for _ in range(80):
        opt.zero_grad()
        maps = _body_render(body, cam, renderer, params)
        loss = (maps.normal_front - target.normal_front).abs().mean() + \
            (maps.normal_back - target.normal_back).abs().mean()
        loss.backward()
        opt.step()
    err_deg = math.degrees(params.global_orient.detach().norm().item())
    assert err_deg < 1.0, f"{err_deg:.2f} degrees left of 10"


def test_bad_shape():
    with pytest.raises(ValueError, match="vertices_ndc"):
        DiffRenderer(torch.tensor([[0, 1, 2]]), size=8).render(torch.zeros(3, 2))
