"""The photographic look of synthetic views (icon.synth.look)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import RayCaster, interpolate, shade
from icon.synth.look import (
    SKIN,
    Material,
    ambient_occlusion,
    busy_backdrop,
    fabric_texture,
    garment_material,
    photo_shade,
)


def test_ambient_occlusion_darkens_creases_only():
    depth = np.zeros((64, 64), dtype=np.float32)
    mask = np.ones_like(depth, dtype=bool)
    np.testing.assert_allclose(ambient_occlusion(depth, mask), 1.0)
    depth[:, 30:34] = -0.05  # a groove, further from the viewer
    ao = ambient_occlusion(depth, mask)
    assert ao[:, 31].max() < 0.9 and ao[:, 5].min() == pytest.approx(1.0)
    assert ao.min() >= 0.3


def test_fabric_texture_modulates_around_one():
    pts = np.random.default_rng(0).uniform(-0.3, 0.3, (4000, 3))
    for kind in ("twill", "ribs", "weave"):
        t = fabric_texture(pts, Material(0.1, 10.0, kind, 0.004, 0.2), seed=1)
        assert abs(t.mean() - 1.0) < 0.03 and 0.02 < t.std() < 0.2
    np.testing.assert_array_equal(fabric_texture(pts, Material(0.1, 10.0), 1), 1.0)


def test_materials_and_backdrops_are_in_range():
    rng = np.random.default_rng(0)
    for kind in ("coat", "shirt", "shoes", "trousers_loose"):
        m = garment_material(kind, rng)
        assert 0 <= m.specular <= 1 and m.shininess > 1
    img = busy_backdrop(np.random.default_rng(2), 128)
    assert img.shape == (128, 128, 3) and img.min() >= 0 and img.max() <= 1 and img.std() > 0.05


def test_photo_shading_of_a_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    caster = RayCaster(v, f, size=96)
    camera = OrthoCamera.fit(v, rotation=yaw_view(0.0), image_size=96, margin=0.1)
    front = caster.render("front", camera)
    albedo = interpolate(front, f, np.full((len(v), 3), 0.6, dtype=np.float32))
    shiny = [Material(specular=0.9, shininess=60.0)]
    layers = np.zeros(len(v), dtype=np.int16)
    rgb = photo_shade(caster, front, camera, albedo, layers, shiny, seed=0,
                      rng=np.random.default_rng(3), shadows=False)
    assert rgb.shape == (96, 96, 3) and rgb.min() >= 0 and rgb.max() <= 1
    assert (rgb[~front.mask] == 0).all()
    lum = rgb.mean(-1)[front.mask]
    assert lum.std() > 0.05  # shaded, not flat
    skin = photo_shade(caster, front, camera, albedo, np.full(len(v), -1, np.int16), shiny,
                       seed=0, rng=np.random.default_rng(3), shadows=False)
    assert rgb.max() > skin.max()  # a shinier highlight than skin's (SKIN is nearly matte)
    assert SKIN.specular < shiny[0].specular
    plain = shade(front, albedo, (0.3, 0.5, 1.0)).astype(np.float32) / 255
    assert not np.allclose(plain[front.mask], rgb[front.mask], atol=0.02)
