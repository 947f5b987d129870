"""Normal integration against the depth of rendered shapes (the exact answer)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.geometry.integrate import integrate_normals
from icon.render.camera import OrthoCamera
from icon.render.raycast import RayCaster


def _maps(mesh, size=96):
    cam = OrthoCamera.fit(mesh.vertices, image_size=size, margin=0.25)
    return cam, *RayCaster(mesh.vertices, mesh.faces, size=size).render_pair(cam)


def test_a_sphere_is_recovered_from_its_normals_and_a_flat_prior():
    """Front and back maps of a sphere, anchored only by a plane at their mean depth:
    the shape comes from the normals alone (up to the constant, here the plane's)."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.3)
    _, front, back = _maps(sphere)
    for maps in (front, back):
        flat = np.where(maps.mask, np.nanmean(maps.depth), np.nan)
        z = integrate_normals(maps.normal, maps.mask, flat, prior_weight=1e-6)
        rel = (z - np.nanmean(z[maps.mask]))[maps.mask]
        truth = (maps.depth - np.nanmean(maps.depth[maps.mask]))[maps.mask]
        assert np.abs(rel - truth).mean() < 0.01 * np.ptp(truth)
        assert np.isnan(z[~maps.mask]).all()


def test_the_prior_sets_the_offset_and_the_normals_the_shape():
    """A prior that is the true depth pushed back by a constant and flattened: the result
    keeps the prior's mean offset and the sphere's relief; a stronger prior pulls the
    relief towards the prior's."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.3)
    _, front, _ = _maps(sphere)
    m = front.mask
    prior = np.where(m, 0.5 * (front.depth - np.nanmean(front.depth[m])) + np.nanmean(
        front.depth[m]) - 0.1, np.nan)  # half the relief, 0.1 NDC further back
    weak = integrate_normals(front.normal, m, prior, prior_weight=1e-6)
    strong = integrate_normals(front.normal, m, prior, prior_weight=1.0)
    assert abs(np.nanmean(weak[m]) - np.nanmean(prior[m])) < 1e-3

    def relief_error(z):
        return np.abs((z - np.nanmean(z[m])) - (front.depth - np.nanmean(front.depth[m])))[m].mean()

    assert relief_error(weak) < 0.2 * relief_error(strong)
    assert relief_error(strong) < relief_error(prior) + 1e-3


def test_a_slope_sign_convention():
    """A plane tilted towards the viewer on its right (depth growing with x) and on its
    top: integrated from its normal map alone it rises to the right and upwards."""
    size = 32
    n = np.zeros((size, size, 3))
    n[..., 0], n[..., 1], n[..., 2] = -0.3, -0.2, 1.0
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    mask = np.ones((size, size), bool)
    z = integrate_normals(n, mask, np.zeros((size, size)), prior_weight=1e-8)
    pitch = 2.0 / size
    assert np.allclose(np.diff(z, axis=1), 0.3 * pitch, atol=1e-6)   # +x: dz/dx = 0.3
    assert np.allclose(np.diff(z, axis=0), -0.2 * pitch, atol=1e-6)  # down the rows: -y


def test_bad_shapes_and_an_empty_mask():
    with pytest.raises(ValueError, match="share"):
        integrate_normals(np.zeros((4, 4, 3)), np.ones((4, 5), bool), np.zeros((4, 4)))
    z = integrate_normals(np.zeros((4, 4, 3)), np.zeros((4, 4), bool), np.zeros((4, 4)))
    assert np.isnan(z).all()


def test_the_prior_s_depth_steps_are_not_integrated_across():
    """A box before a sphere, and a prior that has both but flattened (the right offsets,
    no relief): across the box's outline the normals say "smooth" where the depth steps
    by 10 cm; integrated across, the step is smeared into the sphere around the box, cut
    at the prior's steps it stays."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.3)
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    box.apply_translation((0.0, -0.35, 0.15))
    cam, front, _ = _maps(trimesh.util.concatenate([sphere, box]), size=128)
    m = front.mask
    on_box = m & (front.depth > np.nanmax(front.depth[m]) - 0.01)
    prior = np.where(m, np.where(on_box, front.depth, np.nanmean(front.depth[m & ~on_box])),
                     np.nan)
    step = 0.05 * cam.scale  # 5 cm
    smeared = integrate_normals(front.normal, m, prior, prior_weight=1e-3)
    cut = integrate_normals(front.normal, m, prior, prior_weight=1e-3, prior_jump=step)

    def error_cm(z):
        return np.abs(z - front.depth)[m].mean() / cam.scale * 100

    assert error_cm(cut) < 0.5 * error_cm(smeared)
