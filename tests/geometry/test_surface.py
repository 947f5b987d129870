"""Coarse-to-fine surface extraction against dense extraction and analytic shapes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from icon.geometry.surface import coarse_resolution_for, extract_surface, thin_parts

#: the test box, [-1, 1]^3
LO, HI = np.full(3, -1.0), np.full(3, 1.0)
#: width of the occupancy sigmoid around the surface (box units)
SIGMOID_WIDTH = 0.02


def sphere_sdf(points: np.ndarray, center, radius: float) -> np.ndarray:
    """(N, 3) -> (N,) float64 signed distance to a sphere, negative inside."""
    return np.linalg.norm(points.astype(np.float64) - center, axis=1) - radius


def torus_sdf(points: np.ndarray, center, major: float, minor: float) -> np.ndarray:
    """(N, 3) -> (N,) signed distance to a torus around the y axis."""
    q = points.astype(np.float64) - center
    ring = np.hypot(q[:, 0], q[:, 2]) - major
    return np.hypot(ring, q[:, 1]) - minor


def box_sdf(points: np.ndarray, center, half_size) -> np.ndarray:
    """(N, 3) -> (N,) signed distance to an axis-aligned box."""
    q = np.abs(points.astype(np.float64) - center) - np.asarray(half_size)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(q.max(axis=1), 0.0)


def blobs_sdf(points: np.ndarray) -> np.ndarray:
    """Two spheres and a torus (union), a signed distance, negative inside."""
    return np.minimum.reduce([
        sphere_sdf(points, [0.3, 0.0, 0.0], 0.35),
        sphere_sdf(points, [-0.35, 0.1, 0.0], 0.25),
        torus_sdf(points, [0.0, -0.45, 0.1], 0.3, 0.08),
    ])


def blobs_occupancy(points: np.ndarray) -> np.ndarray:
    """The same shape as an occupancy in (0, 1): a sigmoid of the signed distance."""
    return 1.0 / (1.0 + np.exp(blobs_sdf(points) / SIGMOID_WIDTH))


def as_mesh(result) -> trimesh.Trimesh:
    return trimesh.Trimesh(result.vertices, result.faces, process=False)


def sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


def assert_same_mesh(a, b) -> None:
    assert len(a.vertices) == len(b.vertices) > 0
    assert len(a.faces) == len(b.faces)
    np.testing.assert_allclose(sorted_rows(a.vertices), sorted_rows(b.vertices), atol=1e-5)
    # same triangles, as sets of vertex positions
    tri_a = np.sort(a.vertices[a.faces].reshape(len(a.faces), -1), axis=1)
    tri_b = np.sort(b.vertices[b.faces].reshape(len(b.faces), -1), axis=1)
    np.testing.assert_allclose(sorted_rows(tri_a), sorted_rows(tri_b), atol=1e-5)


def assert_closed_outward(result) -> trimesh.Trimesh:
    mesh = as_mesh(result)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0
    return mesh


@pytest.mark.parametrize("kind", ["sdf", "occupancy"])
def test_octree_equals_dense(kind):
    field, level, inside = ((blobs_sdf, 0.0, "below") if kind == "sdf"
                            else (blobs_occupancy, 0.5, "above"))
    kw = dict(resolution=128, level=level, inside=inside)
    octree = extract_surface(field, LO, HI, coarse_resolution=16, **kw)
    dense = extract_surface(field, LO, HI, dense=True, **kw)
    assert dense.queries == dense.dense_queries == 129**3
    assert octree.grid_shape == dense.grid_shape == (129, 129, 129)
    assert octree.queries < 0.1 * dense.queries
    assert sum(octree.queries_per_level) == octree.queries
    assert len(octree.queries_per_level) == 4  # 16, 32, 64, 128
    assert_same_mesh(octree, dense)
    assert_closed_outward(octree)
    assert octree.vertices.dtype == np.float32 and octree.faces.dtype == np.int64


@pytest.mark.parametrize("kind", ["sdf", "occupancy"])
def test_no_fine_dilation_equals_dense_with_fewer_queries(kind):
    """fine_dilation=0: the surface following alone widens the band after the first
    doubling; the same mesh, fewer queries."""
    field, level, inside = ((blobs_sdf, 0.0, "below") if kind == "sdf"
                            else (blobs_occupancy, 0.5, "above"))
    kw = dict(resolution=128, level=level, inside=inside)
    lean = extract_surface(field, LO, HI, coarse_resolution=16, fine_dilation=0, **kw)
    full = extract_surface(field, LO, HI, coarse_resolution=16, **kw)
    assert_same_mesh(lean, extract_surface(field, LO, HI, dense=True, **kw))
    assert lean.queries_per_level[:2] == full.queries_per_level[:2]  # first doubling as before
    assert lean.queries < 0.7 * full.queries


def test_sphere_radius_and_volume():
    center, radius, resolution = np.array([0.05, -0.1, 0.02]), 0.6, 64
    voxel = 2.0 / resolution
    result = extract_surface(lambda p: sphere_sdf(p, center, radius), LO, HI,
                             resolution=resolution, level=0.0, inside="below",
                             coarse_resolution=16)
    r = np.linalg.norm(result.vertices - center, axis=1)
    assert np.abs(r - radius).max() < 0.05 * voxel
    mesh = assert_closed_outward(result)
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * radius**3, rel=0.01)
    # outward: every face normal points away from the centre
    assert np.all(np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center - center) > 0)


def test_inside_below_and_above_both_outward():
    """An SDF (inside below) and its negation (inside above) give the same mesh."""
    kw = dict(resolution=32, level=0.0, coarse_resolution=8)
    below = extract_surface(blobs_sdf, LO, HI, inside="below", **kw)
    above = extract_surface(lambda p: -blobs_sdf(p), LO, HI, inside="above", **kw)
    np.testing.assert_allclose(below.vertices, above.vertices, atol=1e-6)
    np.testing.assert_array_equal(below.faces, above.faces)
    assert as_mesh(below).volume > 0


def test_batches_bounded_and_points_queried_once():
    batch_size = 1000
    calls: list[np.ndarray] = []

    def field(points: np.ndarray) -> np.ndarray:
        assert points.dtype == np.float32 and points.ndim == 2 and points.shape[1] == 3
        calls.append(points.copy())
        return blobs_sdf(points)

    result = extract_surface(field, LO, HI, resolution=64, level=0.0, inside="below",
                             coarse_resolution=16, batch_size=batch_size)
    assert max(len(c) for c in calls) <= batch_size
    queried = np.concatenate(calls)
    assert len(queried) == result.queries
    assert len(np.unique(queried, axis=0)) == len(queried)
    # points are grid points of the final grid
    grid_index = (queried - LO) / (2.0 / 64)
    np.testing.assert_allclose(grid_index, np.rint(grid_index), atol=1e-4)


def test_feature_of_two_coarse_cells_is_found():
    """A ball two coarse cells across always contains a coarse grid point."""
    coarse, resolution = 16, 128
    cell = 2.0 / coarse
    big = ([0.4, 0.0, 0.0], 0.4)
    small = (np.array([-0.55, 0.37, -0.43]), cell)  # off-grid centre, diameter 2 cells

    def field(p):
        return np.minimum(sphere_sdf(p, *big), sphere_sdf(p, *small))

    kw = dict(resolution=resolution, level=0.0, inside="below")
    octree = extract_surface(field, LO, HI, coarse_resolution=coarse, **kw)
    assert_same_mesh(octree, extract_surface(field, LO, HI, dense=True, **kw))
    near_small = np.linalg.norm(octree.vertices - small[0], axis=1) < 1.5 * cell
    assert near_small.sum() > 50
    assert len(as_mesh(octree).split(only_watertight=True)) == 2


def test_thin_fin_attached_to_body_is_traced():
    """A fin thinner than a coarse cell, between two coarse grid planes, is found by
    following the surface out of the band around the sphere it is attached to."""
    coarse, resolution = 16, 128
    cell = 2.0 / coarse
    fin_center = [0.45, 0.0, cell / 2]  # z half-way between coarse planes z = 0 and cell
    fin_half = [0.45, 0.2, 0.2 * cell]  # 0.4 coarse cells thick, 3 fine voxels

    def field(p):
        return np.minimum(sphere_sdf(p, [0.0, 0.0, 0.0], 0.4), box_sdf(p, fin_center, fin_half))

    kw = dict(resolution=resolution, level=0.0, inside="below")
    octree = extract_surface(field, LO, HI, coarse_resolution=coarse, **kw)
    dense = extract_surface(field, LO, HI, dense=True, **kw)
    assert_same_mesh(octree, dense)
    assert octree.vertices[:, 0].max() > 0.85  # the fin's tip, well outside the sphere
    assert_closed_outward(octree)
    lean = extract_surface(field, LO, HI, coarse_resolution=coarse, fine_dilation=0, **kw)
    assert_same_mesh(lean, dense)


def test_isolated_thin_plate_is_missed_at_coarse_resolution():
    """The documented limitation: a separate plate between coarse grid planes is not seen
    by a coarse grid; a finer coarse grid (or dense=True) finds it."""
    coarse, resolution = 8, 64
    cell = 2.0 / coarse
    plate = ([0.0, 0.0, cell / 2], [0.5, 0.5, 0.1 * cell])

    def field(p):
        return np.minimum(sphere_sdf(p, [0.0, 0.0, -0.6], 0.2), box_sdf(p, *plate))

    kw = dict(resolution=resolution, level=0.0, inside="below")
    missed = extract_surface(field, LO, HI, coarse_resolution=coarse, **kw)
    found = extract_surface(field, LO, HI, coarse_resolution=resolution // 2, **kw)
    dense = extract_surface(field, LO, HI, dense=True, **kw)
    assert len(as_mesh(missed).split(only_watertight=False)) == 1
    assert_same_mesh(found, dense)
    assert len(as_mesh(dense).split(only_watertight=False)) == 2


def test_binary_occupancy_ties_stay_watertight():
    """Exactly tied values (binary voxels) are ambiguous for marching cubes; the result
    is still closed and outward, and also where the shape touches the box (capped)."""
    size = 6
    for seed in range(40):
        table = np.random.default_rng(seed).random((size, size, size)) < 0.5

        def field(p, table=table):
            return table[tuple(np.rint(p).astype(int).T)].astype(np.float32)

        result = extract_surface(field, np.zeros(3), np.full(3, size - 1.0),
                                 resolution=size - 1, coarse_resolution=size - 1)
        assert_closed_outward(result)


def test_surface_cut_by_the_box_is_capped():
    center, radius = np.zeros(3), 0.6
    lo, hi = np.array([-1.0, -1.0, 0.0]), np.ones(3)  # cuts the sphere at z = 0
    resolution = 32
    result = extract_surface(lambda p: sphere_sdf(p, center, radius), lo, hi,
                             resolution=resolution, level=0.0, inside="below",
                             coarse_resolution=8)
    mesh = assert_closed_outward(result)
    half_voxel = 0.5 / resolution
    assert result.vertices[:, 2].min() == pytest.approx(-half_voxel, abs=1e-6)
    # the half sphere plus the slab between the box face and the cap
    assert mesh.volume == pytest.approx(2 / 3 * np.pi * radius**3
                                        + np.pi * radius**2 * half_voxel, rel=0.01)


def test_meshing_the_inside_box_equals_meshing_the_whole_grid():
    """Marching cubes walks only the box around the inside points: the same triangles, in
    the same order, as the whole grid padded and meshed (vertices to float rounding)."""
    from skimage.measure import marching_cubes

    from icon.geometry import surface

    n = 65
    axis = np.linspace(-1.0, 1.0, n)
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    u = -blobs_sdf(points).reshape(n, n, n).astype(np.float32)  # positive inside
    assert surface._inside_box(u) != (slice(0, n),) * 3  # the box is smaller than the grid
    step = np.full(3, 2.0 / (n - 1))
    verts, faces = surface._marching_cubes(u, LO, step)
    whole_v, whole_f, _, _ = marching_cubes(surface._pad_outside(u), level=0.0,
                                            gradient_direction="ascent")
    whole_v, whole_f = surface._compact(whole_v, surface._remove_back_to_back_faces(
        whole_f.astype(np.int64)))
    np.testing.assert_array_equal(faces, whole_f)
    np.testing.assert_allclose(verts, LO + (whole_v - 1) * step, atol=1e-6)
    assert surface._inside_box(-np.ones((4, 4, 4), np.float32)) is None


def test_no_surface_gives_empty_mesh():
    result = extract_surface(lambda p: np.ones(len(p)), LO, HI, resolution=16,
                             level=0.0, inside="below", coarse_resolution=8)
    assert result.vertices.shape == (0, 3) and result.faces.shape == (0, 3)
    assert result.queries == 9**3


@pytest.mark.parametrize("kwargs", [
    dict(resolution=48, coarse_resolution=32),  # not a power-of-two multiple
    dict(resolution=16, coarse_resolution=32),
    dict(inside="left"),
    dict(batch_size=0),
    dict(fine_dilation=-1),
])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        extract_surface(blobs_sdf, LO, HI, level=0.0, **kwargs)


def test_field_with_wrong_output_is_rejected():
    with pytest.raises(ValueError, match="expected"):
        extract_surface(lambda p: np.zeros(len(p) + 1), LO, HI, resolution=8,
                        coarse_resolution=8)
    with pytest.raises(ValueError, match="non-finite"):
        extract_surface(lambda p: np.full(len(p), np.nan), LO, HI, resolution=8,
                        coarse_resolution=8)


def test_coarse_resolution_for_halves_while_even_and_above_24() -> None:
    resolutions = (160, 128, 256, 40, 24, 20, 7)
    assert [coarse_resolution_for(r) for r in resolutions] == [20, 16, 16, 20, 24, 20, 7]
    for r in resolutions:  # a coarse level extract_surface accepts: r = coarse * 2^k
        ratio = r // coarse_resolution_for(r)
        assert r % coarse_resolution_for(r) == 0 and ratio & (ratio - 1) == 0


def _reference_thin_parts(inside: np.ndarray, r: int) -> np.ndarray:
    """scipy's opening on the whole grid, padded with outside: the reference."""
    o = np.arange(-r, r + 1)
    ball = (o[:, None, None]**2 + o[None, :, None]**2 + o[None, None, :]**2) <= r * r
    padded = np.pad(inside, r + 1)
    opened = ndimage.binary_opening(padded, structure=ball)[(slice(r + 1, -(r + 1)),) * 3]
    return inside & ~opened


@pytest.mark.parametrize("radius", [1, 2, 3])
def test_thin_parts_is_the_opening_on_the_whole_grid(radius):
    """Cropping to the inside box changes nothing: the same points as scipy's opening of
    the whole grid (padded with outside), for a random shape that touches the border."""
    rng = np.random.default_rng(radius)
    inside = np.zeros((40, 36, 44), dtype=bool)
    inside[5:30, 8:20, 10:40] = True
    inside[0:12, 0:5, 30:44] = True  # against three borders
    inside |= rng.random(inside.shape) < 0.02  # specks
    np.testing.assert_array_equal(thin_parts(inside, radius),
                                  _reference_thin_parts(inside, radius))


def test_thin_parts_removes_sheets_and_keeps_bulk():
    inside = np.zeros((48, 48, 48), dtype=bool)
    inside[10:30, 10:30, 10:30] = True  # a 20-cell cube
    inside[30:45, 18:20, 12:28] = True  # a sheet 2 cells thick sticking out of it
    removed = thin_parts(inside, 2)  # a ball 5 cells across fits nowhere in the sheet
    assert removed[31:45, 18:20, 12:28].all()
    assert not removed[12:28, 12:28, 12:28].any()  # the cube's core stays
    assert removed.sum() < inside[30:45].sum() + 6 * 20 * 20  # sheet, cube's skin at most
    assert not thin_parts(inside, 0).any()
    assert not thin_parts(np.zeros((4, 4, 4), dtype=bool), 2).any()
    with pytest.raises(ValueError):
        thin_parts(inside, -1)


def test_grid_filter_sees_the_final_grid_and_decides_the_mesh():
    """The filter gets the normalised grid (inside >= 0) with its corner and step, and what
    it returns is meshed: the identity gives the same mesh, a plate made outside goes."""
    seen = {}

    def identity(u, lo, step):
        seen.update(shape=u.shape, lo=lo.copy(), step=step.copy(), inside=(u >= 0).sum())
        return u

    def field(p):
        return np.minimum(sphere_sdf(p, [0.0, 0.0, 0.0], 0.4),
                          box_sdf(p, [0.6, 0.0, 0.0], [0.3, 0.3, 0.02]))

    kw = dict(resolution=64, coarse_resolution=16, level=0.0, inside="below")
    plain = extract_surface(field, LO, HI, **kw)
    same = extract_surface(field, LO, HI, grid_filter=identity, **kw)
    assert_same_mesh(plain, same)
    assert seen["shape"] == (65, 65, 65)
    np.testing.assert_allclose(seen["lo"], LO)
    np.testing.assert_allclose(seen["step"], (HI - LO) / 64)

    def drop_plate(u, lo, step):
        u = u.copy()
        removed = thin_parts(u >= 0, 2)
        u[removed] = -1e-3
        return u

    opened = extract_surface(field, LO, HI, grid_filter=drop_plate, **kw)
    assert plain.vertices[:, 0].max() > 0.85  # the plate, 0.04 thick (1.3 cells)
    assert opened.vertices[:, 0].max() < 0.45  # gone; the sphere stays
    assert_closed_outward(opened)


def test_thin_parts_along_an_axis_removes_only_what_is_thin_along_it():
    inside = np.zeros((40, 40, 40), dtype=bool)
    inside[5:35, 5:35, 5:12] = True  # a slab, 7 cells thick along axis 2
    inside[18:20, 10:30, 12:35] = True  # a wall on it, 2 cells thick along axis 0
    inside[5:35, 5:35, 30:32] = True  # a plate, 2 cells thick along axis 2
    removed = thin_parts(inside, 2, axis=2)  # segments of 5 cells along axis 2
    assert removed[:, :, 30:32].sum() == inside[:, :, 30:32].sum() - (
        inside[18:20, 10:30, 30:32].sum())  # the plate, except where the wall holds it
    assert not removed[:, :, 5:30].any()  # slab and wall are long along axis 2
    assert thin_parts(inside, 2, axis=0)[18:20, 10:30, 13:29].all()  # the wall, along 0
    with pytest.raises(ValueError):
        thin_parts(inside, 1, axis=3)
