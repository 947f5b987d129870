"""The warp rasteriser against a brute-force reference in numpy (float64)."""

from __future__ import annotations

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from icon.render.raster import NEAREST_CELL, coverage, nearest_four, rasterize, to_pixels


def _reference(v: np.ndarray, f: np.ndarray, size: int):
    """Every (pixel centre, triangle) pair in float64: the nearest front-facing and the
    farthest back-facing covering triangle per pixel, the coverage, and the pixels whose
    answer is clear (no triangle's inside test within 1e-5 of an edge, no depth tie)."""
    uv = to_pixels(torch.from_numpy(v[:, :2]), size).numpy()
    c = np.arange(size) + 0.5
    p = np.stack(np.meshgrid(c, c, indexing="xy"), -1).reshape(-1, 1, 2)  # (P, 1, 2)
    a, b, cc = uv[f[:, 0]], uv[f[:, 1]], uv[f[:, 2]]

    def edge(s, t, q):
        return (t[..., 0] - s[..., 0]) * (q[..., 1] - s[..., 1]) - \
            (t[..., 1] - s[..., 1]) * (q[..., 0] - s[..., 0])

    area = edge(a, b, cc)
    w0, w1 = edge(b, cc, p) / area, edge(cc, a, p) / area
    lowest = np.minimum(np.minimum(w0, w1), 1 - w0 - w1)  # (P, F)
    inside = lowest >= 0
    clear = (np.abs(lowest) > 1e-5).all(1)
    depth = w0 * v[f[:, 0], 2] + w1 * v[f[:, 1], 2] + (1 - w0 - w1) * v[f[:, 2], 2]
    maps = []
    for facing, sign in ((area < 0, 1.0), (area > 0, -1.0)):
        d = np.where(inside & facing[None], sign * depth, -np.inf)
        top = np.sort(d, axis=1)
        clear &= ~np.isfinite(top[:, -1]) | (top[:, -1] - np.maximum(top[:, -2], -1e9) > 1e-5)
        maps.append(np.where(np.isfinite(top[:, -1]), d.argmax(1), -1))
    return maps[0], maps[1], inside.any(1), clear


def _mesh():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    rng = np.random.default_rng(4)
    v = m.vertices * [1.0, 1.2, 0.9] + 0.02 * rng.standard_normal(m.vertices.shape)
    return v.astype(np.float32).astype(np.float64), np.asarray(m.faces)


def test_matches_brute_force_reference():
    v, f = _mesh()
    size = 48
    front_ref, back_ref, covered, clear = _reference(v, f, size)
    front, back = rasterize(torch.from_numpy(v), torch.from_numpy(f), size)
    mask = coverage(torch.from_numpy(v), torch.from_numpy(f), size)
    assert clear.mean() > 0.9 and covered.sum() > 0.3 * size * size
    np.testing.assert_array_equal(mask.numpy()[clear], covered[clear])
    np.testing.assert_array_equal((front >= 0).numpy(), mask.numpy())
    np.testing.assert_array_equal(front.numpy()[clear], front_ref[clear])
    np.testing.assert_array_equal(back.numpy()[clear], back_ref[clear])


def test_ties_go_to_the_larger_index_and_devices_dtypes_agree():
    # two copies of one triangle at the same depth: the larger index wins both maps'
    tri = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.0, 0.5, 0.0]])
    v = torch.from_numpy(np.concatenate([tri, tri]))
    f = torch.tensor([[0, 1, 2], [3, 4, 5]])
    front, back = rasterize(v, f, 16)
    assert set(front[front >= 0].tolist()) == {1}
    assert (back < 0).all()  # both face the camera: nothing seen from behind
    f32 = rasterize(v.float(), f, 16)[0]
    assert torch.equal(front, f32)


def test_nearest_four_matches_a_kd_tree():
    """On a silhouette-like band (points on a curve, queries within a few pixels of it,
    two far from it, which the grid leaves to the k-d tree): the same four nearest as
    scipy's k-d tree, by distance."""
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 2 * np.pi, 900)
    points = np.stack([60 + 40 * np.cos(t), 64 + 50 * np.sin(t)], 1)
    s = rng.uniform(0, 2 * np.pi, 3000)
    r = rng.uniform(-3, 3, 3000)
    queries = np.stack([60 + (40 + r) * np.cos(s), 64 + (50 + r) * np.sin(s)], 1)
    queries = np.concatenate([queries, [[60.0, 64.0], [0.5, 0.5]]])  # two far from all
    got = nearest_four(torch.from_numpy(queries), torch.from_numpy(points), 256).numpy()
    dist, _ = cKDTree(points).query(queries, k=4)
    got_dist = np.linalg.norm(points[got] - queries[:, None], axis=-1)
    np.testing.assert_allclose(got_dist, dist, atol=1e-4)
    assert (dist[:-2, 3] < NEAREST_CELL * 256).mean() > 0.99  # the grid answered those
