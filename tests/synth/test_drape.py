"""Cloth over the body: hull gaps, the membrane, compression and folds (icon.synth.drape)."""

from __future__ import annotations

import math

import numpy as np
import trimesh

from icon.geometry.mesh import vertex_adjacency, vertex_normals_np
from icon.synth.drape import (
    compression_folds,
    drape_thickness,
    fold_profile,
    hull_gap,
    principal_compression,
)


def _ring_points(radius, heights, n=90, groove_depth=0.0, groove_deg=20.0):
    """Points on horizontal circles of ``radius`` at ``heights`` (z), with an optional
    V-shaped groove of ``groove_depth`` metres centred at azimuth 0."""
    theta = np.linspace(-math.pi, math.pi, n, endpoint=False)
    w = math.radians(groove_deg)
    r = radius - groove_depth * np.clip(1.0 - np.abs(theta) / w, 0.0, 1.0)
    pts = [np.stack([r * np.cos(theta), r * np.sin(theta), np.full(n, z)], 1) for z in heights]
    return np.concatenate(pts), theta


def test_hull_gap_is_zero_on_a_convex_part_and_the_depth_in_a_groove():
    z = np.arange(0.0, 0.3, 0.015) + 0.0075
    pts, theta = _ring_points(0.15, z, groove_depth=0.02)
    gap = hull_gap(pts, np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, -1.0]))
    theta = np.tile(theta, len(z))
    far = np.abs(theta) > math.radians(40)
    assert gap[far].max() < 1e-3  # on the hull (up to the chord of the polygon)
    bottom = np.abs(theta) < 1e-6
    # the groove's bottom lies 0.02 m inside the circle; the chord across the groove's
    # mouth is a little inside the circle too
    chord_sag = 0.15 * (1 - math.cos(math.radians(20)))
    np.testing.assert_allclose(gap[bottom], 0.02 - chord_sag, atol=2e-3)


def test_hanging_fabric_falls_plumb_from_a_wide_part():
    top = np.arange(0.0, 0.15, 0.015) + 0.0075  # a wide part above a narrow one (z down)
    wide, _ = _ring_points(0.2, -top)
    low = np.arange(0.15, 0.3, 0.015) + 0.0075
    narrow, _ = _ring_points(0.1, -low)
    pts = np.concatenate([wide, narrow])
    origin, down = np.zeros(3), np.array([0.0, 0.0, -1.0])
    lower = np.arange(len(pts)) >= len(wide)
    no_hang = hull_gap(pts, origin, down)
    assert no_hang[lower].max() < 1e-3
    plumb = hull_gap(pts, origin, down, slope=0.0)
    np.testing.assert_allclose(plumb[lower], 0.1, atol=3e-3)  # the wide hull carried down
    steep = hull_gap(pts, origin, down, slope=2.0)  # 3 cm in per 1.5 cm slice
    depth = -pts[lower, 2] - 0.15  # below the step
    expected = np.clip(0.1 - 2.0 * (np.round(depth / 0.015 + 0.5)) * 0.015, 0.0, None)
    np.testing.assert_allclose(steep[lower], expected, atol=6e-3)
    assert steep[lower].mean() < plumb[lower].mean()


def test_stretched_fabric_bridges_a_crease_from_below():
    heights = np.arange(0.0, 0.3, 0.015) + 0.0075
    radius = np.where(np.abs(heights - 0.15) < 0.02, 0.12, 0.15)  # a crease across the part
    pts = np.concatenate([_ring_points(r, [-z])[0] for r, z in zip(radius, heights, strict=True)])
    crease = np.repeat(np.abs(heights - 0.15) < 0.02, 90)
    origin, down = np.zeros(3), np.array([0.0, 0.0, -1.0])
    only_down = hull_gap(pts, origin, down, slope=1.0)
    both = hull_gap(pts, origin, down, slope=1.0, rise=1.0)
    assert (both >= only_down - 1e-9).all()
    assert both[crease].min() > 0.01  # carried in from above and below
    assert both[~crease].max() < 1e-3


def _dented_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.2)
    v = np.asarray(sphere.vertices, dtype=np.float64)
    f = np.asarray(sphere.faces)
    up = v[:, 2] / 0.2
    dent = np.clip((up - 0.9) / 0.1, 0.0, 1.0) ** 2  # a pit at the top pole, 3 cm deep
    v = v * (1.0 - 0.25 * dent)[:, None]
    return v, f, dent


def test_the_membrane_bridges_a_dent_and_rests_on_the_convex_part():
    v, f, dent = _dented_sphere()
    normals = vertex_normals_np(v, f)
    adjacency = vertex_adjacency(f, len(v))
    base = np.full(len(v), 0.005)
    covered = v[:, 2] > -0.1
    h = drape_thickness(v, normals, base, covered, adjacency, span_m=0.1)
    assert (h >= base - 1e-12).all()
    np.testing.assert_array_equal(h[~covered], base[~covered])
    assert h[dent > 0.9].mean() > base[0] + 0.01  # fills the dimple
    equator = (np.abs(v[:, 2]) < 0.03) & covered
    assert np.median(h[equator] - base[equator]) < 1e-3  # rests on the sphere
    off = drape_thickness(v, normals, base, covered, adjacency, span_m=0.0)
    np.testing.assert_array_equal(off, base)


def test_gravity_lifts_fabric_off_downward_faces_only():
    v, f, _ = _dented_sphere()
    normals = vertex_normals_np(v, f)
    adjacency = vertex_adjacency(f, len(v))
    base = np.full(len(v), 0.005)
    covered = np.ones(len(v), dtype=bool)
    still = drape_thickness(v, normals, base, covered, adjacency, span_m=0.05)
    hung = drape_thickness(v, normals, base, covered, adjacency, span_m=0.05, sag_m=0.02)
    under = normals[:, 2] < -0.7
    over = normals[:, 2] > 0.7
    assert (hung[under] - still[under]).mean() > 0.003
    assert (hung[under] - still[under]).mean() > 5 * abs((hung[over] - still[over]).mean())


def test_principal_compression_finds_the_axis_and_amount():
    box = trimesh.creation.box(extents=(0.3, 0.3, 0.3))
    box = box.subdivide().subdivide()
    rest = np.asarray(box.vertices, dtype=np.float64)
    f = np.asarray(box.faces)
    amount, _ = principal_compression(rest, rest.copy(), f)
    assert amount.max() < 1e-9
    squashed = rest * np.array([1.0, 1.0, 0.8])  # shortened by 20% along z
    amount, direction = principal_compression(rest, squashed, f, smoothing=0)
    side = np.abs(rest[:, 0]) > 0.149  # the x faces: their edges run along y and z
    np.testing.assert_allclose(np.abs(direction[side, 2]), 1.0, atol=0.05)
    assert np.all(direction[side, 2] > 0)  # one sign for all
    assert 0.12 < np.median(amount[side]) < 0.3


def test_folds_need_compression_and_stay_within_the_slack():
    rng = np.random.default_rng(0)
    rest = rng.uniform(-0.2, 0.2, (500, 3))
    direction = np.tile([0.0, 0.0, 1.0], (500, 1))
    none = compression_folds(rest, np.zeros(500), direction, wavelength_m=0.05, ease_m=0.01,
                             seed=0)
    assert np.all(none == 0)
    folds = compression_folds(rest, np.full(500, 0.3), direction, wavelength_m=0.05,
                              ease_m=0.002, seed=0)
    assert folds.max() <= 0.002 + 0.004 + 1e-12 and folds.min() >= 0.0
    assert folds.std() > 1e-3
    np.testing.assert_allclose(fold_profile(np.array([0.0, math.pi, 2 * math.pi])), [1, 0, 1],
                               atol=1e-12)
