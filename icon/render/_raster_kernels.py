"""The warp kernel of :mod:`icon.render.raster` (imported by it once warp's kernel cache
is configured; see there for what it computes).

One thread per triangle of a projected mesh: ``uv`` (V, 2) continuous pixel coordinates
(pixel ``(i, j)`` has its centre at ``(i + 0.5, j + 0.5)``), ``z`` (V,) NDC depth (larger
is nearer), ``faces`` (F, 3). A triangle covers the pixel centres whose three barycentric
weights are all >= 0 (edges shared by two triangles count for both), and its depth there
is the barycentric interpolation of its corners' depths.
"""

from __future__ import annotations

import warp as wp

#: what :func:`raster_pass` writes: 1 where a triangle covers a pixel; the largest signed
#: depth per pixel; the largest triangle index whose signed depth equals that largest one
COVER, DEPTH, WINNER = 0, 1, 2


@wp.func
def _edge(ax: float, ay: float, bx: float, by: float, px: float, py: float):
    """2D cross product (b - a) x (p - a): twice the signed area of (a, b, p)."""
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


@wp.kernel
def raster_pass(uv: wp.array2d(dtype=wp.float32), z: wp.array(dtype=wp.float32),
                faces: wp.array2d(dtype=wp.int64), size: int, side: int, mode: int,
                zbuf: wp.array(dtype=wp.float32), out: wp.array(dtype=wp.int32)):
    """For the triangles of ``side`` (1 those facing the camera: negative pixel-space
    area, as the pixel frame's v axis points down; -1 those facing away), at each pixel
    ``p`` they cover, with ``d = side * depth`` (the front map keeps the nearest, the back
    map the farthest): ``mode`` COVER
    ``out[p] = 1``; DEPTH ``zbuf[p] = max(zbuf[p], d)``; WINNER, after a DEPTH pass with
    the same arguments (the same arithmetic), ``out[p] = max(out[p], f)`` where
    ``d == zbuf[p]``."""
    f = wp.tid()
    i0 = faces[f, 0]
    i1 = faces[f, 1]
    i2 = faces[f, 2]
    ax = uv[i0, 0]
    ay = uv[i0, 1]
    bx = uv[i1, 0]
    by = uv[i1, 1]
    cx = uv[i2, 0]
    cy = uv[i2, 1]
    area = _edge(ax, ay, bx, by, cx, cy)
    sign = float(side)
    if sign * area >= -1.0e-12:  # the other side, or degenerate
        return
    inv = 1.0 / area
    x0 = wp.max(int(wp.ceil(wp.min(wp.min(ax, bx), cx) - 0.5)), 0)
    x1 = wp.min(int(wp.floor(wp.max(wp.max(ax, bx), cx) - 0.5)), size - 1)
    y0 = wp.max(int(wp.ceil(wp.min(wp.min(ay, by), cy) - 0.5)), 0)
    y1 = wp.min(int(wp.floor(wp.max(wp.max(ay, by), cy) - 0.5)), size - 1)
    for py in range(y0, y1 + 1):
        for px in range(x0, x1 + 1):
            qx = float(px) + 0.5
            qy = float(py) + 0.5
            b0 = _edge(bx, by, cx, cy, qx, qy) * inv
            b1 = _edge(cx, cy, ax, ay, qx, qy) * inv
            b2 = 1.0 - b0 - b1
            if b0 >= 0.0 and b1 >= 0.0 and b2 >= 0.0:
                p = py * size + px
                if mode == 0:
                    out[p] = 1
                else:
                    d = sign * (b0 * z[i0] + b1 * z[i1] + b2 * z[i2])
                    if mode == 1:
                        wp.atomic_max(zbuf, p, d)
                    elif d == zbuf[p]:
                        wp.atomic_max(out, p, wp.int32(f))


@wp.kernel
def nearest_four(queries: wp.array2d(dtype=wp.float32), points: wp.array2d(dtype=wp.float32),
                 order: wp.array(dtype=wp.int64), cell_start: wp.array(dtype=wp.int64),
                 cell: float, cells: int, out: wp.array2d(dtype=wp.int32)):
    """The four ``points`` nearest to each query among those in the query's cell and
    the eight around it (a uniform grid of ``cells`` x ``cells`` cells of side
    ``cell``; ``order`` sorts the points by cell, row-major, and ``cell_start`` (cells^2
    + 1) delimits each cell's run), nearest first. Every point beyond those nine cells is
    farther than ``cell`` from the query, so the answer is exact when the fourth is
    within ``cell``; otherwise (or with fewer than four found) the row starts with -1."""
    q = wp.tid()
    qx = queries[q, 0]
    qy = queries[q, 1]
    cx = wp.clamp(int(qx / cell), 0, cells - 1)
    cy = wp.clamp(int(qy / cell), 0, cells - 1)
    d0 = wp.float32(1.0e30)
    d1 = wp.float32(1.0e30)
    d2 = wp.float32(1.0e30)
    d3 = wp.float32(1.0e30)
    i0 = wp.int32(-1)
    i1 = wp.int32(-1)
    i2 = wp.int32(-1)
    i3 = wp.int32(-1)
    for gy in range(wp.max(cy - 1, 0), wp.min(cy + 2, cells)):
        for gx in range(wp.max(cx - 1, 0), wp.min(cx + 2, cells)):
            c = gy * cells + gx
            for j in range(int(cell_start[c]), int(cell_start[c + 1])):
                m = wp.int32(order[j])
                dx = points[m, 0] - qx
                dy = points[m, 1] - qy
                d = dx * dx + dy * dy
                if d < d3:
                    if d < d2:
                        d3 = d2
                        i3 = i2
                        if d < d1:
                            d2 = d1
                            i2 = i1
                            if d < d0:
                                d1 = d0
                                i1 = i0
                                d0 = d
                                i0 = m
                            else:
                                d1 = d
                                i1 = m
                        else:
                            d2 = d
                            i2 = m
                    else:
                        d3 = d
                        i3 = m
    if d3 > cell * cell:  # the true fourth may lie beyond the nine cells: not answered
        i0 = wp.int32(-1)
    out[q, 0] = i0
    out[q, 1] = i1
    out[q, 2] = i2
    out[q, 3] = i3
