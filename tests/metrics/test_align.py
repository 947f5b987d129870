"""Similarity alignment (Umeyama) and point-to-surface ICP recover known transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from icon.metrics.align import (
    SimilarityTransform,
    icp_align,
    initial_similarity,
    similarity_align,
)
from icon.metrics.surface import point_to_surface

MM = 1e-3  # metres


def _true_transform() -> SimilarityTransform:
    axis = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    r = Rotation.from_rotvec(math.radians(20.0) * axis).as_matrix()
    return SimilarityTransform(scale=1.1, rotation=r, translation=np.array([0.3, -0.2, 0.5]))


@pytest.fixture(scope="module")
def box_and_ball():
    """A non-symmetric mesh, metres: a finely meshed box joined with a sphere."""
    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    bv, bf = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.02)
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.12)
    ball.apply_translation((0.25, 0.1, 0.12))
    m = trimesh.util.concatenate([trimesh.Trimesh(bv, bf), ball])
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_transform_algebra():
    t = _true_transform()
    p = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(t.inverse().apply(t.apply(p)), p, atol=1e-12)
    np.testing.assert_allclose(t.compose(t.inverse()).matrix(), np.eye(4), atol=1e-12)
    homog = np.c_[p, np.ones(len(p))] @ t.matrix().T
    np.testing.assert_allclose(homog[:, :3], t.apply(p), atol=1e-12)
    np.testing.assert_allclose(t.compose(t).apply(p), t.apply(t.apply(p)), atol=1e-12)


def test_similarity_align_is_exact_on_correspondences():
    t = _true_transform()
    x = np.random.default_rng(1).normal(size=(200, 3))
    fit = similarity_align(x, t.apply(x))
    assert fit.scale == pytest.approx(1.1)
    np.testing.assert_allclose(fit.rotation, t.rotation, atol=1e-10)
    np.testing.assert_allclose(fit.translation, t.translation, atol=1e-10)
    rigid = similarity_align(x, t.apply(x), with_scale=False)
    assert rigid.scale == 1.0
    np.testing.assert_allclose(rigid.rotation, t.rotation, atol=1e-10)


def test_similarity_align_never_reflects():
    x = np.random.default_rng(2).normal(size=(100, 3))
    mirrored = x * np.array([-1.0, 1.0, 1.0])
    fit = similarity_align(x, mirrored)
    assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(fit.rotation @ fit.rotation.T, np.eye(3), atol=1e-12)


def test_initial_similarity_matches_centroid_and_spread(box_and_ball):
    v, _ = box_and_ball
    rec = _true_transform().apply(v)
    init = initial_similarity(rec, v)
    moved = init.apply(rec)
    np.testing.assert_allclose(moved.mean(0), v.mean(0), atol=1e-12)
    assert init.scale == pytest.approx(1 / 1.1)


def test_icp_recovers_a_known_similarity(box_and_ball):
    v, f = box_and_ball
    true = _true_transform()
    rec = true.apply(v)  # the "reconstruction": the ground truth in another frame
    aligned, fit = icp_align(rec, v, f)  # defaults: 30 steps
    assert np.linalg.norm(aligned - v, axis=1).max() < 1 * MM
    assert fit.scale == pytest.approx(1 / 1.1, rel=1e-3)
    # run to convergence (tolerance 1e-6 m on the mean distance): far below a millimetre
    aligned, fit = icp_align(rec, v, f, iterations=100)
    assert np.linalg.norm(aligned - v, axis=1).max() < 0.1 * MM
    assert point_to_surface(aligned, v, f).mean() < 0.01 * MM
    np.testing.assert_allclose(fit.compose(true).matrix(), np.eye(4), atol=1e-3)


def test_icp_rigid_and_given_init(box_and_ball):
    v, f = box_and_ball
    r = Rotation.from_euler("z", 10, degrees=True).as_matrix()
    rigid = SimilarityTransform(1.0, r, np.array([0.05, 0.0, -0.02]))
    rec = rigid.apply(v)
    aligned, fit = icp_align(rec, v, f, with_scale=False, iterations=60)
    assert fit.scale == 1.0
    assert np.linalg.norm(aligned - v, axis=1).max() < 0.1 * MM
    # starting at the answer, it stays there
    aligned, fit = icp_align(rec, v, f, init=rigid.inverse(), iterations=5)
    assert np.linalg.norm(aligned - v, axis=1).max() < 0.01 * MM


def test_through_image_maps_one_camera_frame_onto_another() -> None:
    from icon.metrics.align import through_image
    from icon.render.camera import OrthoCamera, yaw_view

    a = OrthoCamera(rotation=yaw_view(0.3), scale=1.2, translation=np.array([0.1, -0.3, 0.05]))
    b = OrthoCamera(rotation=yaw_view(-1.1), scale=0.8, translation=np.array([-0.2, 0.4, 0.0]))
    x = np.random.default_rng(3).normal(size=(20, 3))
    t = through_image(a, b)
    np.testing.assert_allclose(b.to_ndc(t.apply(x)), a.to_ndc(x), atol=1e-12)
    assert t.scale == pytest.approx(1.2 / 0.8)


@pytest.fixture(scope="module")
def capsule_and_partial_copy():
    """A capsule (a limb, metres) and a shrunken, turned, shifted copy of its front part
    (faces whose normal is not towards +y: what one view reconstructs, the back missing)."""
    cap = trimesh.creation.capsule(height=0.5, radius=0.1, count=[32, 32])
    v, f = np.asarray(cap.vertices), np.asarray(cap.faces)
    keep = cap.face_normals[:, 1] < 0.3
    used = np.unique(f[keep])
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    true = SimilarityTransform(0.7, Rotation.from_euler("z", 5, degrees=True).as_matrix(),
                               np.array([0.03, -0.04, 0.02]))
    return v, f, true.apply(v[used]), remap[f[keep]], true


def test_two_way_icp_recovers_the_scale_where_one_way_shrinks(capsule_and_partial_copy):
    v, f, rec_v, rec_f, true = capsule_and_partial_copy
    start = SimilarityTransform.identity()  # the copy sits inside the capsule
    _, one_way = icp_align(rec_v, v, f, init=start, iterations=60)
    _, two_way = icp_align(rec_v, v, f, init=start, iterations=60, symmetric=True, rec_f=rec_f)
    true_scale = 1.0 / true.scale
    # one-way: every copy point finds the capsule's surface close by from the inside, and
    # the copy collapses towards the axis (measured: 0.38 of the true scale)
    assert one_way.scale < 0.6 * true_scale
    # two-way: the capsule's points pull it back out (measured: within 0.1 %)
    assert two_way.scale == pytest.approx(true_scale, rel=0.01)
    # the capsule's uncovered back pulls the copy a few mm backwards (measured: 5.7 mm)
    assert point_to_surface(two_way.apply(rec_v), v, f).mean() < 10 * MM


def test_two_way_icp_is_exact_on_a_full_copy_and_needs_faces(box_and_ball):
    v, f = box_and_ball
    true = _true_transform()
    aligned, fit = icp_align(true.apply(v), v, f, symmetric=True, rec_f=f, iterations=60)
    assert np.linalg.norm(aligned - v, axis=1).max() < 0.1 * MM
    assert fit.scale == pytest.approx(1 / 1.1, rel=1e-4)
    with pytest.raises(ValueError, match="rec_f"):
        icp_align(v, v, f, symmetric=True)
