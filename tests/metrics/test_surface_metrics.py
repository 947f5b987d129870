"""Chamfer / P2S against analytic answers on concentric spheres, and their invariants."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.metrics.surface import (
    CM_PER_M,
    SurfaceMetrics,
    chamfer_cm,
    face_areas,
    p2s_cm,
    point_to_surface,
    sample_surface,
    surface_metrics,
)

RADIUS = 0.5  # metres
GAP = 0.02  # metres between the concentric spheres
N = 20_000
# an icosphere with 5 subdivisions lies inside its sphere by at most 2.85e-4 r (at the
# centres of its largest triangles)
FACETING_CM = 3e-4 * RADIUS * CM_PER_M


def _sphere(radius: float, center=(0.0, 0.0, 0.0), subdivisions: int = 5):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices) + np.asarray(center), np.asarray(m.faces)


@pytest.fixture(scope="module")
def spheres():
    return _sphere(RADIUS), _sphere(RADIUS + GAP)


def test_sample_surface_is_area_weighted_and_on_the_surface():
    # a unit square split into triangles of areas 1/8 and 7/8 (plus one degenerate)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.75, 0, 0]], dtype=float)
    f = np.array([[0, 4, 3], [4, 1, 2], [4, 2, 3], [0, 4, 4]])
    np.testing.assert_allclose(face_areas(v, f), [0.375, 0.125, 0.5, 0.0])
    pts = sample_surface(v, f, 40_000, np.random.default_rng(1))
    assert pts.shape == (40_000, 3) and pts.dtype == np.float64
    np.testing.assert_allclose(pts[:, 2], 0.0)
    # uniform on the square: each coordinate ~ U[0, 1]
    np.testing.assert_allclose(pts[:, :2].mean(0), [0.5, 0.5], atol=0.01)
    np.testing.assert_allclose(pts[:, :2].var(0), [1 / 12, 1 / 12], atol=0.003)
    # triangle 1 (x > 0.75, below the diagonal from (0.75, 0) to (1, 1)) gets 1/8 of them
    in_t1 = (pts[:, 0] > 0.75) & (pts[:, 1] < 4 * (pts[:, 0] - 0.75))
    assert abs(in_t1.mean() - 0.125) < 0.01
    # seeded: same seed, same points
    np.testing.assert_array_equal(pts, sample_surface(v, f, 40_000, np.random.default_rng(1)))


def test_point_to_surface_matches_the_analytic_sphere_distance(spheres):
    (v, f), _ = spheres
    rng = np.random.default_rng(0)
    d = rng.normal(size=(500, 3))
    pts = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.1, 1.5, (500, 1))
    exact = np.abs(np.linalg.norm(pts, axis=1) - RADIUS)
    np.testing.assert_allclose(point_to_surface(pts, v, f), exact, atol=FACETING_CM / CM_PER_M)


def test_concentric_spheres_give_the_gap(spheres):
    (v0, f0), (v1, f1) = spheres
    gap_cm = GAP * CM_PER_M
    tol = 0.02 * gap_cm + FACETING_CM
    p2s = p2s_cm(v0, f0, v1, f1, n=N)
    chamfer = chamfer_cm(v0, f0, v1, f1, n=N)
    assert abs(p2s - gap_cm) < tol
    assert abs(chamfer - gap_cm) < tol
    m = surface_metrics((v0, f0), trimesh.Trimesh(v1, f1, process=False), n=N)
    assert isinstance(m, SurfaceMetrics)
    assert m.p2s_cm == p2s and m.chamfer_cm == chamfer
    assert m.chamfer_cm == pytest.approx(0.5 * (m.p2s_cm + m.rec_to_gt_cm))


def test_a_mesh_against_itself_is_zero(spheres):
    (v, f), _ = spheres
    assert p2s_cm(v, f, v, f) < 1e-3
    assert chamfer_cm(v, f, v, f) < 1e-3
    # also with a different triangulation of the same shape (only faceting differs)
    v2, f2 = _sphere(RADIUS, subdivisions=6)
    assert chamfer_cm(v, f, v2, f2) < FACETING_CM


def test_chamfer_is_symmetric(spheres):
    (v0, f0), _ = spheres
    v1, f1 = _sphere(0.3, center=(0.4, 0.1, 0.0), subdivisions=4)
    ab = chamfer_cm(v0, f0, v1, f1, n=5000, seed=3)
    ba = chamfer_cm(v1, f1, v0, f0, n=5000, seed=3)
    assert ab == ba  # same seed for both surfaces: exactly symmetric
    assert ab > 1.0


def test_p2s_is_not_symmetric():
    """A reconstruction with an extra blob is not penalised by P2S; one missing it is."""
    sphere = _sphere(RADIUS, subdivisions=4)
    blob = _sphere(0.1, center=(0.0, 0.0, RADIUS + 0.2), subdivisions=3)
    with_blob = (np.concatenate([sphere[0], blob[0]]),
                 np.concatenate([sphere[1], blob[1] + len(sphere[0])]))
    missing_blob = p2s_cm(*with_blob, *sphere, n=N)  # gt has the blob, rec lacks it
    extra_blob = p2s_cm(*sphere, *with_blob, n=N)  # rec has a blob the gt lacks
    assert extra_blob < 1e-3
    # ~4 % of the gt area is the blob, about 25 cm from the sphere: ~1 cm on average
    assert missing_blob > 0.5
    chamfer = chamfer_cm(*with_blob, *sphere, n=N)
    assert chamfer == pytest.approx(0.5 * (missing_blob + extra_blob))


def test_shapes_are_checked(spheres):
    (v, f), _ = spheres
    with pytest.raises(ValueError):
        p2s_cm(v[:, :2], f, v, f)
    with pytest.raises(ValueError):
        chamfer_cm(v, f + len(v), v, f)
    with pytest.raises(ValueError):
        point_to_surface(np.zeros((3, 2)), v, f)
