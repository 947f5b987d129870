"""icon.geometry.texture: the UV atlas (xatlas), texel rasterisation and pull-push fill."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from icon.geometry.texture import fill_texture, rasterise_uv, uv_atlas, uv_to_obj


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


@pytest.fixture(scope="module")
def atlas(sphere):
    return uv_atlas(*sphere, size=256)


def test_atlas_maps_back_to_the_mesh(sphere, atlas):
    v, f = sphere
    assert atlas.size == 256
    # every atlas vertex is a mesh vertex, every mesh vertex has one, faces in order
    assert np.array_equal(atlas.vertex_map[atlas.faces], f)
    assert set(atlas.vertex_map.tolist()) == set(range(len(v)))
    assert len(atlas.uv) == len(atlas.vertex_map) > len(v)  # split at the seams
    assert atlas.uv.min() >= 0.0 and atlas.uv.max() <= 1.0
    # no triangle is flattened to nothing
    t = atlas.face_uvs().astype(np.float64)
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    assert (np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 1e-8).all()


def test_rasterise_gives_each_texel_its_triangle(atlas):
    face_id, bary = rasterise_uv(atlas.uv, atlas.faces, atlas.size)
    covered = face_id >= 0
    assert 0.3 < covered.mean() < 1.0
    assert np.allclose(bary[covered].sum(1), 1.0, atol=1e-5) and bary.min() >= 0.0
    # the barycentric point of each covered texel is its centre
    rows, cols = np.nonzero(covered)
    corner = atlas.face_uvs()[face_id[covered]].astype(np.float64)
    uv = np.einsum("nk,nkc->nc", bary[covered].astype(np.float64), corner)
    centre = np.stack([cols + 0.5, rows + 0.5], axis=1) / atlas.size
    assert np.abs(uv - centre).max() < 1e-4
    # a naive reference for one texel per 97: the point-in-triangle test of every face
    tri = atlas.face_uvs().astype(np.float64) * atlas.size
    for r, c in zip(rows[::97], cols[::97], strict=True):
        p = np.array([c + 0.5, r + 0.5])
        e = [(tri[:, (k + 1) % 3] - tri[:, k], p - tri[:, k]) for k in range(3)]
        d = np.stack([a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] for a, b in e], 1)
        inside = (d >= -1e-6).all(1) | (d <= 1e-6).all(1)
        assert inside[face_id[r, c]]


def test_one_triangle_rasterises_to_its_half_of_the_texture():
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    face_id, _ = rasterise_uv(uv, np.array([[0, 1, 2]]), 8)
    rows, cols = np.indices((8, 8))
    assert np.array_equal(face_id == 0, (rows + 0.5) + (cols + 0.5) <= 8)


def test_fill_keeps_the_known_texels_and_continues_them():
    rng = np.random.default_rng(0)
    values = rng.random((50, 50, 3))
    known = np.zeros((50, 50), dtype=bool)
    known[10:20, 5:45] = True
    values[known] = (0.2, 0.4, 0.6)
    out = fill_texture(values, known)
    assert np.array_equal(out[known], values[known])
    assert np.allclose(out, (0.2, 0.4, 0.6))  # one colour known: it fills everything
    # black on the left, white on the right: the gap between takes the nearer side's
    values[:, :25], values[:, 25:] = 0.0, 1.0
    known[:] = False
    known[:, :10], known[:, 40:] = True, True
    out = fill_texture(values, known)
    assert out[25, 12, 0] < 0.2 and out[25, 37, 0] > 0.8
    assert np.all(np.diff(out[25, :, 0]) >= -1e-9)  # and ramps between, monotonically
    assert np.array_equal(fill_texture(values, np.zeros_like(known)), np.zeros_like(values))


def test_obj_convention_flips_v():
    assert np.array_equal(uv_to_obj(np.array([[0.25, 0.0], [0.5, 1.0]])), [[0.25, 1.0], [0.5, 0.0]])
