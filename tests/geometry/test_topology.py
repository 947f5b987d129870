"""Mesh topology on plain arrays (icon.geometry.topology): edge counts, holes, pieces."""

from __future__ import annotations

import numpy as np
from mesh_helpers import join, sphere, trimesh_watertight

from icon.geometry.topology import face_components, keep_faces, largest_component, mesh_topology


def test_mesh_topology_counts_match_trimesh() -> None:
    v, f = sphere(2)
    closed = mesh_topology(f)
    assert closed.watertight and closed.holes == 0
    # open a hole: the fan of faces around vertex 0 (5 or 6 faces, one boundary loop)
    fan = np.any(f == 0, axis=1)
    hv, hf, _ = keep_faces(v, f, ~fan)
    holed = mesh_topology(hf)
    assert holed.boundary_edges == fan.sum() and holed.holes == 1 and not holed.watertight
    # one face flipped: its three edges are traversed twice the same way
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert mesh_topology(flipped).misoriented_edges == 3
    # a third face on an edge
    extra = np.concatenate([f, [[f[0, 0], f[0, 1], len(v)]]])
    assert mesh_topology(extra).non_manifold_edges == 1
    for faces, verts in ((f, v), (hf, hv), (flipped, v)):
        assert mesh_topology(faces).watertight == trimesh_watertight(verts, faces)


def test_face_components_are_ordered_by_size() -> None:
    small = sphere(1, 0.1, (2.0, 0, 0))
    big = sphere(3, 0.5)
    mid = sphere(2, 0.3, (-2.0, 0, 0))
    v, f = join(small, big, mid)
    label, n = face_components(f, len(v))
    assert n == 3
    sizes = np.bincount(label)
    assert list(sizes) == sorted(sizes, reverse=True)
    np.testing.assert_array_equal(label[: len(small[1])], 2)
    lv, lf = largest_component(v, f)
    np.testing.assert_allclose(lv, big[0])
    np.testing.assert_array_equal(lf, big[1])
    # keep_faces carries the original indices along
    kv, kf, index = keep_faces(v, f, label == 1)
    np.testing.assert_array_equal(kv, v[index])
    np.testing.assert_array_equal(index[kf], f[label == 1])
