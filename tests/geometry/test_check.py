"""icon.geometry.check: the one mesh-input check passes good meshes through and names what
is wrong with a bad one."""

from __future__ import annotations

import numpy as np
import pytest

from icon.geometry.check import check_mesh

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32)
F = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def test_a_good_mesh_comes_back_as_float64_and_int64() -> None:
    v, f = check_mesh(V, F)
    assert v.dtype == np.float64 and f.dtype == np.int64
    np.testing.assert_array_equal(v, V)
    np.testing.assert_array_equal(f, F)
    v64, f64 = V.astype(np.float64), F.astype(np.int64)
    v2, f2 = check_mesh(v64, f64)
    assert v2 is v64 and f2 is f64  # no copy when nothing changes
    v3, f3 = check_mesh(V.tolist(), F.tolist())  # nested lists too
    np.testing.assert_array_equal(f3, F)
    _, f4 = check_mesh(V, np.zeros((0, 3)))  # an empty face array of any dtype
    assert f4.shape == (0, 3) and f4.dtype == np.int64


@pytest.mark.parametrize(("vertices", "faces", "kwargs", "message"), [
    (V[:, :2], F, {}, r"vertices must be \(V, 3\), got shape \(4, 2\)"),
    (V, F[:, :2], {}, r"faces must be \(F, 3\), got shape \(2, 2\)"),
    (V, F.astype(np.float32), {}, "faces must be integer vertex indices, got dtype float32"),
    (V.astype(str), F, {}, "vertices must be numbers"),
    (V, F + 2, {}, r"faces index vertices that do not exist: indices span \[2, 5\], the mesh "
                   "has 4 vertices"),
    (V, F - 1, {}, "do not exist"),
    (np.where(np.arange(4)[:, None] == 2, np.nan, V), F, {},
     r"NaN or infinity \(1 of 4 vertices, the first at row 2\)"),
    (V, F[:0], {"allow_empty": False}, "faces must not be empty"),
    (V[:, :2], F, {"name": "gt"}, r"^gt: vertices must be"),
])
def test_a_bad_mesh_is_named_and_told_what_is_wrong(vertices, faces, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        check_mesh(vertices, faces, **kwargs)
