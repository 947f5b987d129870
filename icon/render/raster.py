"""Which triangle a pixel sees, and which contour edges a pixel is near: the passes of
:mod:`icon.render.diff` that need no gradient, in warp.

Which triangle covers a pixel is piecewise constant in the vertex positions, so it runs
as a compiled kernel, one thread per triangle enumerating the pixel centres of its
bounding box (:mod:`icon.render._raster_kernels`), on the device of the vertices (the
pipeline's are on the CPU; the CUDA path has not been run). In torch the same
enumeration cost 6.6 ms of a 256^2 body mask, mostly in gathers of the per-(triangle,
pixel) lists; here 1.2 ms. :func:`nearest_four` finds the soft silhouette's candidate
contour edges.

For a closed mesh (anny's is) the nearest surface along a ray faces the camera and the
farthest faces away, so the front map's depth test sees only the front-facing triangles,
the back map's only the others, and the coverage mask is that of the front-facing ones.
Depths are compared in float32 whatever the vertices' dtype.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import torch

from icon.paths import warp_cache_dir


@functools.cache
def _kernels():
    """warp and the kernel module, with warp's kernel cache in the project's cache (the
    first use compiles the kernel, about 3 s, once per cache)."""
    os.environ.setdefault("WARP_CACHE_PATH", str(warp_cache_dir()))
    import warp  # lazy: warp reads WARP_CACHE_PATH when it starts; most jobs never rasterise

    from icon.render import _raster_kernels  # lazy: imports warp

    warp.init()
    return warp, _raster_kernels


def compile_kernels() -> None:
    """Compile the kernel into the cache now (set-up does, so that parallel jobs find it)."""
    wp, k = _kernels()
    wp.load_module(k, device="cpu")


def to_pixels(xy: torch.Tensor, size: int) -> torch.Tensor:
    """NDC (..., 2) -> continuous pixel (u, v) (same convention as :mod:`camera`)."""
    half = size / 2.0
    return torch.stack([(xy[..., 0] + 1.0) * half, (1.0 - xy[..., 1]) * half], dim=-1)


def _arrays(vertices_ndc: torch.Tensor, faces: torch.Tensor, size: int):
    wp, _ = _kernels()
    v = vertices_ndc.detach().float()
    uv = to_pixels(v[:, :2], size).contiguous()
    return (wp.from_torch(uv), wp.from_torch(v[:, 2].contiguous()),
            wp.from_torch(faces.to(device=v.device, dtype=torch.long).contiguous()))


def _launch(arrays, size: int, side: int, mode: int, zbuf, out) -> None:
    wp, k = _kernels()
    uv, z, faces = arrays
    wp.launch(k.raster_pass, dim=faces.shape[0], device=uv.device,
              inputs=[uv, z, faces, size, side, mode, wp.from_torch(zbuf),
                      wp.from_torch(out)])


@torch.no_grad()
def rasterize(vertices_ndc: torch.Tensor, faces: torch.Tensor,
              size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Visible triangle per pixel, seen from the front and from the back.

    Args:
        vertices_ndc: (V, 3) NDC camera frame (z towards the camera).
        faces: (F, 3) int64, counter-clockwise = outward.
        size: image size in pixels.

    Returns:
        face_front, face_back: (size * size,) int64 triangle index per pixel (row-major),
        -1 where no triangle covers the pixel centre; ties in depth go to the larger index.
    """
    _, k = _kernels()
    arrays = _arrays(vertices_ndc, faces, size)
    device = vertices_ndc.device
    out = []
    for side in (1, -1):
        zbuf = torch.full((size * size,), -torch.inf, dtype=torch.float32, device=device)
        ids = torch.full((size * size,), -1, dtype=torch.int32, device=device)
        _launch(arrays, size, side, k.DEPTH, zbuf, ids)
        _launch(arrays, size, side, k.WINNER, zbuf, ids)
        out.append(ids.long())
    return out[0], out[1]


@torch.no_grad()
def coverage(vertices_ndc: torch.Tensor, faces: torch.Tensor, size: int) -> torch.Tensor:
    """(size * size,) bool, row-major: a front-facing triangle covers the pixel centre (for
    a closed mesh, the pixels any triangle covers: ``rasterize(...)[0] >= 0`` without the
    depth test)."""
    _, k = _kernels()
    mask = torch.zeros(size * size, dtype=torch.int32, device=vertices_ndc.device)
    zbuf = torch.empty(1, dtype=torch.float32, device=vertices_ndc.device)
    _launch(_arrays(vertices_ndc, faces, size), size, 1, k.COVER, zbuf, mask)
    return mask.bool()


#: side of the grid cells of :func:`nearest_four`, as a fraction of the image's side (8
#: pixels at 256^2). The answer does not depend on it; the time does. At 256^2 the full
#: body's contour has about 1,400 edges, the fit's coarse body's about 700, 2-5 pixels
#: apart, so with 4-pixel cells (1 / 64) the fourth nearest was beyond the nine cells for
#: two thirds of the coarse body's queries (all sent to the k-d tree): per call 4.4 ->
#: 3.4 ms (coarse) and 3.9 -> 3.3 ms (full) with 1 / 32, 3.1 and 3.8 with 1 / 24
NEAREST_CELL = 1 / 32


@torch.no_grad()
def nearest_four(queries: torch.Tensor, points: torch.Tensor, size: int) -> torch.Tensor:
    """(N, 4) int64 indices of the four ``points`` (M, 2) nearest to each of ``queries``
    (N, 2), nearest first; both in the pixel frame of a ``size``^2 image. The soft
    silhouette's candidate contour edges (:class:`icon.render.diff.DiffRenderer`), where
    queries and points both lie within a few pixels of the mask's boundary.

    The same answer as a k-d tree (scipy's, which did this before), from a warp kernel
    over a uniform grid of cells of side ``NEAREST_CELL * size``: each query looks in its
    own cell and the eight around it, which hold the true four nearest whenever the
    fourth is within one cell side; the few queries where it is not are answered by the
    k-d tree (scipy's). A 256^2 body's band (about 5,000-7,000 queries): 3.3 ms.
    """
    wp, k = _kernels()
    q = queries.detach().float().contiguous()
    pts = points.detach().float().contiguous()
    if len(pts) == 0 or len(q) == 0:
        raise ValueError("nearest_four needs points and queries")
    side = NEAREST_CELL * size
    cells = max(1, math.ceil(size / side))
    cell_xy = (pts / side).floor().long().clamp(0, cells - 1)
    cell_id = cell_xy[:, 1] * cells + cell_xy[:, 0]
    order = torch.argsort(cell_id, stable=True)
    bounds = torch.arange(cells * cells + 1, device=pts.device)
    cell_start = torch.searchsorted(cell_id[order], bounds)
    out = torch.empty(len(q), 4, dtype=torch.int32, device=q.device)
    wp.launch(k.nearest_four, dim=len(q), device=wp.device_from_torch(q.device),
              inputs=[wp.from_torch(q), wp.from_torch(pts), wp.from_torch(order),
                      wp.from_torch(cell_start), side, cells, wp.from_torch(out)])
    out = out.long()
    missing = torch.nonzero(out[:, 0] < 0).squeeze(1)
    if len(missing):
        from scipy.spatial import cKDTree  # lazy: only for the queries the grid leaves

        kk = min(4, len(pts))
        _, idx = cKDTree(pts.cpu().numpy()).query(q[missing].cpu().numpy(), k=kk)
        idx = torch.from_numpy(np.asarray(idx).reshape(len(missing), kk)).to(out.device)
        out[missing] = idx[:, [min(i, kk - 1) for i in range(4)]]
    return out
