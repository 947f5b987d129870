"""Ray-cast renderer against analytic answers on a sphere, and its conventions."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.render.camera import OrthoCamera, pixel_centers_ndc, yaw_view
from icon.render.raycast import (
    RayCaster,
    albedo_from_vertex_colors,
    interpolate,
    sample_texture,
    shade,
    vertex_visibility,
)

R = 0.6


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=5, radius=R)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def test_sphere_front_and_back(sphere):
    v, f = sphere
    size = 128
    front, back = RayCaster(v, f, size=size).render_pair()
    xy = pixel_centers_ndc(size)
    inside = (xy**2).sum(-1) < (R - 0.02) ** 2
    outside = (xy**2).sum(-1) > (R + 0.02) ** 2
    assert front.mask[inside].all() and not front.mask[outside].any()
    np.testing.assert_array_equal(front.mask, back.mask)
    # analytic depth and normals
    zs = np.sqrt(np.clip(R**2 - (xy**2).sum(-1), 0, None))
    np.testing.assert_allclose(front.depth[inside], zs[inside], atol=2e-3)
    np.testing.assert_allclose(back.depth[inside], -zs[inside], atol=2e-3)
    n_front = np.dstack([xy, zs]) / R
    n_back = np.dstack([xy, -zs]) / R
    assert _angle_deg(front.normal[inside], n_front[inside]).mean() < 0.3
    assert _angle_deg(back.normal[inside], n_back[inside]).mean() < 0.3
    assert (back.normal[inside][:, 2] < 0).all(), "back normals are in the FRONT camera frame"
    assert (front.face_id[~front.mask] == -1).all()
    assert np.allclose(front.bary[front.mask].sum(-1), 1.0, atol=1e-5)


def test_back_map_is_pixel_aligned(sphere):
    """A point on the back surface projects to the pixel where the back map shows it."""
    v, f = sphere
    v = v + [0.2, -0.1, 0.0]  # off-centre, so a mirrored map would not match
    size = 96
    caster = RayCaster(v, f, size=size)
    back = caster.render("back")
    point = np.array([0.2 + 0.3, -0.1 + 0.2, -np.sqrt(R**2 - 0.3**2 - 0.2**2)])
    u = int((point[0] + 1) * size / 2)
    row = int((1 - point[1]) * size / 2)
    assert back.mask[row, u]
    assert abs(back.depth[row, u] - point[2]) < 0.02


def test_camera_moves_rays_not_mesh(sphere):
    v, f = sphere
    ellipsoid = v * [1.0, 0.5, 0.8]
    cam = OrthoCamera.fit(ellipsoid, rotation=np.eye(3)[[1, 2, 0]], image_size=64)
    a = RayCaster(ellipsoid, f, size=64).render("front", cam)
    b = RayCaster(cam.to_ndc(ellipsoid), f, size=64).render("front")
    np.testing.assert_array_equal(a.mask, b.mask)
    assert _angle_deg(a.normal[a.mask], b.normal[a.mask]).max() < 0.1  # float32 rounding
    np.testing.assert_allclose(a.depth[a.mask], b.depth[a.mask], atol=1e-5)
    with pytest.raises(ValueError, match="camera renders"):
        RayCaster(ellipsoid, f, size=32).render("front", cam)


def test_face_visibility():
    """Pixel-based: a face counts as visible if some pixel centre sees it, so faces must be
    larger than pixels for the answer to be complete."""
    m = trimesh.creation.icosphere(subdivisions=3, radius=R)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    caster = RayCaster(v, f, size=256)
    vis = caster.face_visibility()
    centre_z = v[f].mean(1)[:, 2]
    assert vis[centre_z > 0.1].mean() > 0.99
    assert not vis[centre_z < -0.05].any()


def test_vertex_visibility_sees_the_front_of_a_sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    camera = OrthoCamera.fit(v, rotation=yaw_view(0.0), image_size=128)  # the front, from -Y
    seen = vertex_visibility(v, f, camera)
    assert seen[v[:, 1] < -0.1].all()
    assert not seen[v[:, 1] > 0.1].any()


def test_shading_texture_and_shadow(sphere):
    v, f = sphere
    caster = RayCaster(v, f, size=64)
    maps = caster.render("front")
    albedo = interpolate(maps, f, np.full((len(v), 3), 0.8))
    rgb = shade(maps, albedo, light_dir=(1.0, 0.0, 0.0), ambient=0.2)
    xy = pixel_centers_ndc(64)
    lit = maps.mask & (xy[..., 0] > 0.3)
    dark = maps.mask & (xy[..., 0] < -0.3)
    assert rgb[lit].mean() > rgb[dark].mean() + 60
    # texture: u < 0.5 red, u >= 0.5 blue; UV = (x > 0) per corner
    tex = np.zeros((4, 4, 3), np.uint8)
    tex[:, :2] = (255, 0, 0)
    tex[:, 2:] = (0, 0, 255)
    corner_u = np.where(v[f][..., 0] > 0, 0.8, 0.2)
    face_uvs = np.stack([corner_u, np.full_like(corner_u, 0.5)], -1)
    alb = sample_texture(maps, face_uvs, tex)
    right = maps.mask & (xy[..., 0] > 0.2)
    left = maps.mask & (xy[..., 0] < -0.2)
    assert alb[right][:, 2].mean() > 0.95 and alb[left][:, 0].mean() > 0.95
    # a plane in front of the sphere's right half shadows it from a frontal light
    plane = trimesh.creation.box(extents=(0.6, 0.6, 0.02))
    plane.apply_translation((0.35, 0.0, 0.9))
    both = trimesh.util.concatenate([trimesh.Trimesh(v, f), plane])
    c2 = RayCaster(both.vertices, both.faces, size=64)
    behind = c2.render("back")  # the sphere's back, seen from behind; light from +z
    m = c2.render("front")
    s = c2.shadow(m, (0.0, 0.0, 1.0))
    assert s[m.mask].min() == 1.0  # front-most surfaces see the light
    assert behind.mask.any()


def test_bad_inputs():
    with pytest.raises(ValueError, match="vertices must be"):
        RayCaster(np.zeros((3, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="faces index"):
        RayCaster(np.zeros((3, 3)), np.array([[0, 1, 5]]))
    with pytest.raises(ValueError, match="side"):
        RayCaster(np.eye(3), np.array([[0, 1, 2]])).render("top")


def test_albedo_from_vertex_colors(sphere):
    v, f = sphere
    maps = RayCaster(v, f, size=32).render("front")
    # red on the right half, blue on the left: uint8 + alpha and float agree
    rgb8 = np.where(v[:, :1] > 0, [[255, 0, 0]], [[0, 0, 255]]).astype(np.uint8)
    rgba8 = np.concatenate([rgb8, np.full((len(v), 1), 7, np.uint8)], axis=1)
    a = albedo_from_vertex_colors(maps, f, rgba8)
    b = albedo_from_vertex_colors(maps, f, rgb8.astype(np.float32) / 255.0)
    np.testing.assert_allclose(a, b, atol=1e-6)
    xy = pixel_centers_ndc(32)
    right = maps.mask & (xy[..., 0] > 0.3)
    assert np.allclose(a[right], [1.0, 0.0, 0.0], atol=1e-5)
    assert np.all(a[~maps.mask] == 0)
    grey = albedo_from_vertex_colors(maps, f, None, grey=(0.1, 0.2, 0.3))
    assert grey.shape == (32, 32, 3) and np.allclose(grey, [0.1, 0.2, 0.3])
