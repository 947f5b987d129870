"""Fast surface localisation: mesh the level set of an implicit field coarse-to-fine.

ICON (after PIFu) meshes its occupancy network without querying every point of a
256^3 grid: it evaluates a coarse grid and then only refines near the surface. This module
is our version of that idea, for any field (a procedural garment layer around a body, an
analytic shape, the learned occupancy network).

Algorithm (:func:`extract_surface`)
-----------------------------------
Grid points ``(resolution + 1)^3`` span the closed box ``[bounds_min, bounds_max]``; the
coarse grid is every ``resolution / coarse_resolution``-th of them.

1. Evaluate the field at every point of the coarse grid ``(coarse_resolution + 1)^3``.
2. Repeat until the target resolution: double the grid. The new points are first filled
   by trilinear interpolation of the previous level; then every point of the cells around
   the surface (cells whose corners straddle the level, dilated by one cell so that a
   surface that dips between two grid points is still looked at; at the doublings after
   the first, by ``fine_dilation`` cells) is evaluated. Elsewhere
   the interpolated values are kept: they lie on the right side of the level because
   every corner of their coarse cell does, and that side is all marching cubes uses there.
3. Surface following, at every level: a cell that straddles the level but has a corner
   that was only interpolated has that corner evaluated, and so on until every
   straddling cell has exact corners. A surface that leaves the evaluated band (a limb
   that was thinner than a coarse cell) is thus traced to its end.
4. Marching cubes (scikit-image, Lewiner) on the final grid, scaled and offset back to
   the field's frame; the back-to-back duplicate triangles that exactly tied values can
   produce are removed.

Guarantee and limitation
------------------------
Every straddling cell of the final grid has exactly evaluated corners, so the mesh is
exactly a union of connected components of the mesh a dense evaluation gives (the same
vertices, bit for bit). What can be missed is a whole component that no grid point of
the coarse grid (plus, at each finer level, the band around the surface found so far)
sees on the inside: a blob or a separate thin sheet smaller than about one coarse cell,
``(bounds_max - bounds_min) / coarse_resolution``, lying away from the rest of the
surface. Raise ``coarse_resolution`` (more queries at step 1, ``(c + 1)^3``) to see
smaller isolated features, or pass ``dense=True`` for the reference result.

The dilation after the first doubling only helps find components (step 3 traces every
component it touches to the end), so ``fine_dilation=0`` gives the same components
wherever a component shows at the first doubling, with about half the queries; what it
can miss besides is a whole component that first straddles at a finer level (a blob or
sheet thinner than about two cells of the first doubling's grid, away from the rest).

Cost
----
Queries: ``(coarse_resolution + 1)^3`` plus a band a few voxels wide around the surface
at each level, about 1.1e6 for a human body at 256 (a dense grid is 257^3 = 17e6). Memory:
the final grid is held densely (float32 values and boolean masks, about 200 MB at 256,
1.2 GB at 512); the field sees at most ``batch_size`` points at a time.

Bounds
------
The box should enclose the surface. Where it does not, the grid is padded with one layer
of "outside" values mirroring the border values, which closes the surface with a flat cap
half a voxel outside the box, so the output is always a closed (watertight) mesh.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from scipy import ndimage
from skimage.measure import marching_cubes

#: a field: (N, 3) float32 points, same frame as the bounds -> (N,) values
Field = Callable[[np.ndarray], np.ndarray]

#: accepted values of ``inside``: which side of the level is the inside of the shape
INSIDE_SIDES = ("above", "below")
#: default number of points per field call (2^18 = 262144, ~3 MB of float32 points)
DEFAULT_BATCH_SIZE = 2**18
#: default coarse grid cells per axis: features smaller than ~1/32 of the box can be missed
DEFAULT_COARSE_RESOLUTION = 32
#: cells of dilation around the straddling cells before refining (see module docstring)
_DILATION_CELLS = 1
#: layers of padding around the final grid, filled with outside values
_PAD = 1
#: scikit-image's ``gradient_direction`` that winds faces outward for positive-inside values
_WINDING = "ascent"
#: padding value for a border point exactly on the level (strictly outside, tiny)
_PAD_EPS = np.float32(1e-30)


@dataclasses.dataclass
class SurfaceResult:
    """A triangle mesh of a level set, and what it cost.

    Attributes:
        vertices: (V, 3) float32, the field's frame (that of the bounds), its units.
        faces: (F, 3) int64, counter-clockwise seen from outside (normals point from the
            inside of the shape to the outside).
        queries: number of points the field was evaluated at.
        grid_shape: (3,) points per axis of the final grid, ``(resolution + 1,) * 3``.
        seconds: wall-clock time of the whole extraction.
        field_seconds: of which spent inside the field.
        queries_per_level: points evaluated at each level, coarse first (a dense
            extraction has one level).
    """

    vertices: np.ndarray
    faces: np.ndarray
    queries: int
    grid_shape: tuple[int, int, int]
    seconds: float
    field_seconds: float
    queries_per_level: tuple[int, ...]

    @property
    def dense_queries(self) -> int:
        """Queries a dense evaluation of the same grid needs."""
        return int(np.prod(self.grid_shape))


class _Evaluator:
    """Evaluates the field at grid indices, in batches, and keeps count.

    Values are stored sign-normalised: ``u = s * (field - level)`` with ``s = +1`` for
    inside="above", -1 for "below", so that ``u > 0`` is inside and the level is 0.
    """

    def __init__(self, field: Field, lo: np.ndarray, step: np.ndarray, level: float,
                 sign: float, batch_size: int):
        self.field = field
        self.lo = lo
        self.step = step
        self.level = level
        self.sign = sign
        self.batch_size = batch_size
        self.queries = 0
        self.seconds = 0.0

    def points(self, idx: np.ndarray) -> np.ndarray:
        """(N, 3) int grid indices -> (N, 3) float32 points in the field's frame."""
        return (self.lo + idx * self.step).astype(np.float32)

    def __call__(self, idx: np.ndarray) -> np.ndarray:
        """(N, 3) int grid indices (of the final grid) -> (N,) float32 normalised values."""
        out = np.empty(len(idx), dtype=np.float32)
        for start in range(0, len(idx), self.batch_size):
            chunk = idx[start:start + self.batch_size]
            pts = self.points(chunk)
            t0 = time.perf_counter()
            raw = self.field(pts)
            self.seconds += time.perf_counter() - t0
            vals = np.asarray(raw, dtype=np.float64).reshape(-1)
            if vals.shape[0] != len(chunk):
                raise ValueError(f"field returned {np.shape(raw)} values for "
                                 f"{len(chunk)} points; expected ({len(chunk)},)")
            if not np.all(np.isfinite(vals)):
                raise ValueError("field returned non-finite values")
            out[start:start + len(chunk)] = self.sign * (vals - self.level)
        self.queries += len(idx)
        return out


# --- separable grid operations (boolean masks over points and cells) -------------------

def _pairwise(a: np.ndarray, op: np.ufunc) -> np.ndarray:
    """Reduce every pair of neighbouring entries along each axis: (n0, n1, n2) points ->
    (n0-1, n1-1, n2-1) cells, ``op`` over the cell's 8 corners."""
    a = op(a[:-1], a[1:])
    a = op(a[:, :-1], a[:, 1:])
    return op(a[:, :, :-1], a[:, :, 1:])


def _straddling(u: np.ndarray) -> np.ndarray:
    """(n0, n1, n2) normalised values -> (n0-1, n1-1, n2-1) bool, the cell's corners are
    not all strictly on one side of the level (a corner on the level counts both ways)."""
    return _pairwise(u >= 0, np.logical_or) & _pairwise(u <= 0, np.logical_or)


def _cell_corners(cells: np.ndarray) -> np.ndarray:
    """(c0, c1, c2) bool cells -> (c0+1, c1+1, c2+1) bool, corners of the marked cells."""
    for axis in range(3):
        shape = list(cells.shape)
        shape[axis] += 1
        out = np.zeros(shape, dtype=bool)
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        out[tuple(lo)] |= cells
        out[tuple(hi)] |= cells
        cells = out
    return cells


def _dilate(cells: np.ndarray, radius: int) -> np.ndarray:
    """(c0, c1, c2) bool -> same shape, dilated by a (2 radius + 1)^3 cube."""
    out = cells.copy()
    for _ in range(radius):
        for axis in range(3):
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(0, -1), slice(1, None)
            grown = out.copy()
            grown[tuple(lo)] |= out[tuple(hi)]
            grown[tuple(hi)] |= out[tuple(lo)]
            out = grown
    return out


def _upsample_values(u: np.ndarray) -> np.ndarray:
    """(n0+1, n1+1, n2+1) point values -> (2n0+1, 2n1+1, 2n2+1) by trilinear
    interpolation, exact at the old points (which land on the even indices).

    Separable, in place in the output: along axis 0 on the old points, then axis 1 on
    every other plane, then axis 2 everywhere.
    """
    out = np.empty(tuple(2 * s - 1 for s in u.shape), dtype=u.dtype)
    out[::2, ::2, ::2] = u
    half = u.dtype.type(0.5)
    np.add(out[:-1:2, ::2, ::2], out[2::2, ::2, ::2], out=out[1::2, ::2, ::2])
    out[1::2, ::2, ::2] *= half
    np.add(out[:, :-1:2, ::2], out[:, 2::2, ::2], out=out[:, 1::2, ::2])
    out[:, 1::2, ::2] *= half
    np.add(out[:, :, :-1:2], out[:, :, 2::2], out=out[:, :, 1::2])
    out[:, :, 1::2] *= half
    return out


def _upsample_exact(exact: np.ndarray) -> np.ndarray:
    """(n+1,)^3 bool -> (2n+1,)^3 bool, true only at the old points that were true."""
    out = np.zeros(tuple(2 * s - 1 for s in exact.shape), dtype=bool)
    out[::2, ::2, ::2] = exact
    return out


def _refine_cells(cells: np.ndarray) -> np.ndarray:
    """(c,)^3 bool cells -> (2c,)^3, each cell split into its 2x2x2 children."""
    for axis in range(3):
        cells = np.repeat(cells, 2, axis=axis)
    return cells


# --- the algorithm ---------------------------------------------------------------------

#: (8, 3) index offsets of a cell's corners from its origin corner
_CORNER_OFFSETS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


class _Grid:
    """The values of one level: ``u`` (n,)^3 float32 normalised values and ``exact``
    (n,)^3 bool (evaluated, as opposed to interpolated). ``stride`` maps this level's
    indices to the final grid's."""

    def __init__(self, u: np.ndarray, exact: np.ndarray, stride: int):
        self.u = u
        self.exact = exact
        self.stride = stride

    def evaluate_at(self, idx: np.ndarray, evaluator: _Evaluator) -> None:
        """Evaluate the field at (N, 3) int indices of this level."""
        if len(idx):
            self.u[tuple(idx.T)] = evaluator(idx * self.stride)
            self.exact[tuple(idx.T)] = True

    def evaluate(self, mask: np.ndarray, evaluator: _Evaluator) -> None:
        """Evaluate the field where ``mask`` ((n,)^3 bool points) is set and not exact."""
        self.evaluate_at(np.argwhere(mask & ~self.exact), evaluator)

    def follow_surface(self, evaluator: _Evaluator) -> None:
        """Evaluate interpolated corners of straddling cells until there are none.

        The first pass scans the whole grid; later passes only look at the cells around
        the points evaluated in the previous pass (the front of the traced surface).
        """
        need = _straddling(self.u) & ~_pairwise(self.exact, np.logical_and)
        idx = np.argwhere(_cell_corners(need) & ~self.exact)
        n_cells = np.array(self.u.shape) - 1
        while len(idx):
            self.evaluate_at(idx, evaluator)
            cells = _cells_around(idx, n_cells)
            corners = cells[:, None, :] + _CORNER_OFFSETS[None, :, :]  # (K, 8, 3)
            cu = self.u[tuple(corners.transpose(2, 0, 1))]  # (K, 8)
            ce = self.exact[tuple(corners.transpose(2, 0, 1))]
            straddle = (cu >= 0).any(1) & (cu <= 0).any(1)
            todo = corners[straddle & ~ce.all(1)].reshape(-1, 3)
            todo = todo[~self.exact[tuple(todo.T)]]
            idx = _unique_rows(todo) if len(todo) else todo


def _cells_around(points: np.ndarray, n_cells: np.ndarray) -> np.ndarray:
    """(N, 3) point indices -> (K, 3) unique indices of the cells having them as corners."""
    cells = (points[:, None, :] - _CORNER_OFFSETS[None, :, :]).reshape(-1, 3)
    valid = np.all((cells >= 0) & (cells < n_cells), axis=1)
    return _unique_rows(cells[valid])


def _row_keys(rows: np.ndarray) -> np.ndarray | None:
    """(N, 3) non-negative ints -> (N,) int64 keys in the rows' lexicographic order (one
    number per row, base ``max + 1``), or None where they would overflow int64."""
    base = int(rows.max(initial=0)) + 1
    if base**3 >= 2**63:
        return None
    r = rows.astype(np.int64)
    return (r[:, 0] * base + r[:, 1]) * base + r[:, 2]


def _unique_rows(rows: np.ndarray) -> np.ndarray:
    """``np.unique(rows, axis=0)`` for (N, 3) non-negative ints, by one int64 key per row
    (several times faster than the row-wise unique)."""
    keys = _row_keys(rows)
    if keys is None:
        return np.unique(rows, axis=0)
    _, first = np.unique(keys, return_index=True)
    return rows[first]


def _levels(resolution: int, coarse_resolution: int) -> int:
    """Number of doublings from the coarse to the target resolution (checked)."""
    if coarse_resolution < 1 or resolution < coarse_resolution:
        raise ValueError(f"need 1 <= coarse_resolution <= resolution, got "
                         f"{coarse_resolution} and {resolution}")
    ratio, rest = divmod(resolution, coarse_resolution)
    if rest or ratio & (ratio - 1):
        raise ValueError(f"resolution ({resolution}) must be coarse_resolution "
                         f"({coarse_resolution}) times a power of two")
    return ratio.bit_length() - 1


def _dense_grid(resolution: int, evaluator: _Evaluator) -> np.ndarray:
    """(resolution+1,)^3 float32 normalised values, every point evaluated; built a slab
    of first-axis planes at a time (about one batch) so the index array stays small."""
    n = resolution + 1
    u = np.empty((n, n, n), dtype=np.float32)
    planes = max(1, evaluator.batch_size // (n * n))
    for i0 in range(0, n, planes):
        i1 = min(n, i0 + planes)
        idx = np.stack(np.meshgrid(np.arange(i0, i1), np.arange(n), np.arange(n),
                                   indexing="ij"), -1).reshape(-1, 3)
        u[i0:i1] = evaluator(idx).reshape(i1 - i0, n, n)
    return u


def _octree_grid(resolution: int, coarse_resolution: int, evaluator: _Evaluator,
                 per_level: list[int], fine_dilation: int = _DILATION_CELLS) -> np.ndarray:
    """(resolution+1,)^3 float32 normalised values, exact around the surface and
    interpolated elsewhere (see the module docstring); the band is dilated by
    :data:`_DILATION_CELLS` cells at the first doubling, ``fine_dilation`` after."""
    levels = _levels(resolution, coarse_resolution)
    stride = 2**levels
    n = coarse_resolution + 1
    grid = _Grid(np.empty((n, n, n), dtype=np.float32), np.zeros((n, n, n), dtype=bool),
                 stride)
    grid.evaluate(np.ones((n, n, n), dtype=bool), evaluator)
    per_level.append(evaluator.queries)
    for level in range(levels):
        near = _dilate(_straddling(grid.u), _DILATION_CELLS if level == 0 else fine_dilation)
        stride //= 2
        grid = _Grid(_upsample_values(grid.u), _upsample_exact(grid.exact), stride)
        before = evaluator.queries
        grid.evaluate(_cell_corners(_refine_cells(near)), evaluator)
        grid.follow_surface(evaluator)
        per_level.append(evaluator.queries - before)
    return grid.u


def _pad_outside(u: np.ndarray) -> np.ndarray:
    """Pad (normalised values) with one layer of strictly outside values that mirror the
    border: a border point inside at ``+a`` gets ``-a`` beyond it, so a surface cut by the
    box is closed by a flat cap half a voxel outside it."""
    padded = np.pad(u, _PAD, mode="edge")
    interior = tuple(slice(_PAD, -_PAD) for _ in range(3))
    border = np.ones(padded.shape, dtype=bool)
    border[interior] = False
    padded[border] = -np.maximum(np.abs(padded[border]), _PAD_EPS)
    return padded


def _remove_back_to_back_faces(faces: np.ndarray) -> np.ndarray:
    """(F, 3) -> (F', 3) without the pairs of faces on the same three vertices.

    With values exactly tied at an ambiguous configuration (binary occupancies, symmetric
    shapes), scikit-image's Lewiner tables can emit a triangle twice with opposite
    windings: a zero-volume sheet whose edges are shared by four faces. Dropping both
    copies leaves the surrounding surface closed and manifold.
    """
    key = np.sort(faces, axis=1)
    flat = _row_keys(key)
    if flat is None:
        _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    else:
        _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    return faces[counts[inverse.reshape(-1)] == 1]


def _compact(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop the vertices no face uses; (V, 3), (F, 3) -> (V', 3), (F, 3) reindexed."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if used.all():
        return vertices, faces
    new_index = np.cumsum(used) - 1
    return vertices[used], new_index[faces]


def _marching_cubes(u: np.ndarray, lo: np.ndarray, step: np.ndarray,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate ``u = 0`` (positive inside) of a (n0, n1, n2) grid -> vertices (V, 3)
    float32 in the field's frame, faces (F, 3) int64 oriented outward.

    Only the box around the inside points (``u >= 0``) grown by one point is meshed
    (:func:`_inside_box`): every cell beyond it has all corners strictly outside, so it
    holds no triangle, and the box's own border points are strictly outside too, which
    the padding keeps. A person fills about a tenth of its cube, so this is about ten
    times less grid for scikit-image to walk (the same triangles, in the same order)."""
    box = _inside_box(u)
    if box is None:  # nothing inside
        return np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.int64)
    origin = np.array([b.start for b in box], dtype=np.float64)
    padded = _pad_outside(u[box])
    if not padded.max() > 0:  # nothing strictly inside (the padding is strictly outside)
        return np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.int64)
    # the inside is where the values are larger; scikit-image's "ascent" winding then
    # gives counter-clockwise faces seen from outside (checked by the positive volume of
    # a sphere in the tests)
    verts, faces, _, _ = marching_cubes(padded, level=0.0, gradient_direction=_WINDING)
    verts, faces = _compact(verts, _remove_back_to_back_faces(faces.astype(np.int64)))
    verts = lo + (verts.astype(np.float64) + (origin - _PAD)) * step
    return verts.astype(np.float32), faces


def _inside_box(u: np.ndarray) -> tuple[slice, slice, slice] | None:
    """Slices of the smallest box of grid points that holds every point with ``u >= 0``
    and one more point on each side (within the grid); None when no point is inside."""
    inside = u >= 0
    box = []
    for axis in range(3):
        hit = np.flatnonzero(inside.any(axis=tuple(a for a in range(3) if a != axis)))
        if not len(hit):
            return None
        box.append(slice(max(int(hit[0]) - 1, 0), min(int(hit[-1]) + 2, u.shape[axis])))
    return tuple(box)


def thin_parts(inside: np.ndarray, radius_cells: int, axis: int | None = None) -> np.ndarray:
    """(n0, n1, n2) bool: the points of the (n0, n1, n2) bool grid ``inside`` that a binary
    opening removes, i.e. the parts of the shape that its structuring element fits in
    nowhere. ``axis`` None: a ball of ``radius_cells`` (sheets and rods thinner than about
    ``2 * radius_cells + 1`` cells go, and the rest's edges and corners are rounded to
    that radius); an axis: a segment of ``2 * radius_cells + 1`` points along it (only
    what is thinner than that along the axis goes: plates across the axis, the ends of
    everything else along it untouched). Computed on the box around the inside points
    only, grown by the radius; the grid's border counts as outside. 0 removes nothing."""
    inside = np.asarray(inside, dtype=bool)
    removed = np.zeros(inside.shape, dtype=bool)
    r = int(radius_cells)
    if r < 0:
        raise ValueError(f"radius_cells must be >= 0, got {radius_cells}")
    if axis is not None and axis not in (0, 1, 2):
        raise ValueError(f"axis must be None, 0, 1 or 2, got {axis}")
    if r == 0 or not inside.any():
        return removed
    hit = [np.flatnonzero(inside.any(axis=tuple(a for a in range(3) if a != ax)))
           for ax in range(3)]
    box = tuple(slice(max(int(h[0]) - r - 1, 0), min(int(h[-1]) + r + 2, n))
                for h, n in zip(hit, inside.shape, strict=True))
    grid = np.pad(inside[box], r + 1)  # the outside beyond the grid's border
    offsets = np.arange(-r, r + 1)
    if axis is None:  # the digital (Euclidean) ball
        element = (offsets[:, None, None]**2 + offsets[None, :, None]**2
                   + offsets[None, None, :]**2) <= r * r
    else:
        element = np.ones([2 * r + 1 if a == axis else 1 for a in range(3)], dtype=bool)
    opened = ndimage.binary_opening(grid, structure=element)
    inner = tuple(slice(r + 1, -(r + 1)) for _ in range(3))
    removed[box] = grid[inner] & ~opened[inner]
    return removed


def coarse_resolution_for(resolution: int) -> int:
    """A coarse grid for ``resolution``: halved while even and above 24 (160 -> 20,
    128 -> 16, 256 -> 16), so that ``resolution`` is it times a power of two."""
    coarse = resolution
    while coarse % 2 == 0 and coarse > 24:
        coarse //= 2
    return coarse


#: ``grid_filter(u, lo, step) -> u`` of :func:`extract_surface`
GridFilter = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def extract_surface(field: Field, bounds_min, bounds_max, resolution: int = 256,
                    level: float = 0.5, coarse_resolution: int = DEFAULT_COARSE_RESOLUTION,
                    batch_size: int = DEFAULT_BATCH_SIZE, inside: str = "above",
                    dense: bool = False, fine_dilation: int = _DILATION_CELLS,
                    grid_filter: GridFilter | None = None) -> SurfaceResult:
    """Mesh the level set ``field == level`` inside a box, coarse-to-fine.

    Args:
        field: callable (N, 3) float32 points (frame and units of the bounds) -> (N,)
            float values (anything ``np.asarray`` takes), e.g. an occupancy in [0, 1]
            (level 0.5, inside "above") or a signed distance, negative inside (level 0,
            inside "below"). Called with at most
            ``batch_size`` points at a time; must be deterministic (a point may be
            queried once only, and its value reused).
        bounds_min: (3,) float, the box's lowest corner.
        bounds_max: (3,) float, the box's highest corner. The box should enclose the
            surface (see the module docstring for what happens where it does not).
        resolution: grid cells per axis of the final grid (voxels may be anisotropic:
            ``(bounds_max - bounds_min) / resolution``). Must be ``coarse_resolution``
            times a power of two.
        level: the iso-value.
        coarse_resolution: grid cells per axis of the first, fully evaluated level. An
            isolated feature smaller than about one coarse cell may be missed.
        batch_size: the most points passed to one call of ``field``.
        inside: "above" if the inside of the shape is where ``field > level``, "below"
            if it is where ``field < level``. Decides the orientation of the faces.
        dense: evaluate every grid point (the reference, ``(resolution + 1)^3`` queries).
        fine_dilation: cells the band around the surface is grown by at the doublings
            after the first (the first grows it by one): 0 halves the queries and keeps
            every component seen at the first doubling (see the module docstring).
        grid_filter: called as ``grid_filter(u, lo, step)`` on the final grid before it
            is meshed: ``u`` (n, n, n) float32 values normalised so that ``u >= 0`` is
            inside (``sign * (field - level)``; exact around the surface, interpolated
            elsewhere), grid point ``(i, j, k)`` at ``lo + (i, j, k) * step``; returns
            the values to mesh (the same shape and sign convention), e.g.
            :func:`thin_parts` made outside.

    Returns:
        :class:`SurfaceResult`; empty vertices and faces where no grid point lies on the
        other side of the level from the rest.
    """
    t0 = time.perf_counter()
    lo = np.asarray(bounds_min, dtype=np.float64).reshape(-1)
    hi = np.asarray(bounds_max, dtype=np.float64).reshape(-1)
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError(f"bounds must be (3,), got {lo.shape} and {hi.shape}")
    if not np.all(hi > lo):
        raise ValueError(f"need bounds_max > bounds_min, got {lo} and {hi}")
    if inside not in INSIDE_SIDES:
        raise ValueError(f"inside must be one of {INSIDE_SIDES}, got {inside!r}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be positive, got {batch_size}")
    if resolution < 1:
        raise ValueError(f"resolution must be positive, got {resolution}")
    if fine_dilation < 0:
        raise ValueError(f"fine_dilation must be >= 0, got {fine_dilation}")
    step = (hi - lo) / resolution
    sign = 1.0 if inside == "above" else -1.0
    evaluator = _Evaluator(field, lo, step, float(level), sign, int(batch_size))

    per_level: list[int] = []
    if dense:
        u = _dense_grid(resolution, evaluator)
        per_level.append(evaluator.queries)
    else:
        u = _octree_grid(resolution, coarse_resolution, evaluator, per_level,
                         int(fine_dilation))
    if grid_filter is not None:
        u = np.asarray(grid_filter(u, lo, step), dtype=np.float32)
    vertices, faces = _marching_cubes(u, lo, step)
    return SurfaceResult(vertices=vertices, faces=faces, queries=evaluator.queries,
                         grid_shape=(resolution + 1,) * 3,
                         seconds=time.perf_counter() - t0, field_seconds=evaluator.seconds,
                         queries_per_level=tuple(per_level))
