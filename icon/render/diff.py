"""Differentiable rendering in torch: front and back normal maps and a soft silhouette.

For the refinement loop, whose losses compare the body's rendered normals and silhouette
with predicted clothed normals and the person mask. Works in the NDC camera frame of
:mod:`icon.render.camera` (apply the camera in torch first, so that gradients reach the
camera and body parameters).

How it works, and why
---------------------
1. **Visibility (not differentiable)**: a rasteriser (:mod:`icon.render.raster`, a warp
   kernel). Every triangle enumerates the pixel centres in its bounding box, keeps those
   inside it, and a max (front) / min (back) over NDC depth picks the visible triangle per
   pixel. Which triangle covers a pixel is piecewise constant in the vertex positions, so
   nothing is lost by doing this without gradients.
2. **Normals (differentiable)**: for each covered pixel the barycentric coordinates of its
   centre are recomputed in torch from the current vertex positions, and the area-weighted
   vertex normals are interpolated with them and normalised. Gradients reach the vertices
   through both the barycentrics and the vertex normals, as in "hard rasterisation with
   differentiable barycentric interpolation".
3. **Silhouette (differentiable at the boundary)**: a hard mask has no useful gradient,
   so pixels within ``band_px`` of the mask boundary get a soft value
   ``sigmoid(signed_distance / sigma_px)``, where the signed distance (pixels, + inside)
   is measured from the pixel centre to the nearest projected *contour edge* of the mesh
   (an edge between a front-facing and a back-facing triangle, or a boundary edge)
   that lies on the outer silhouette. The distance is a differentiable function of the
   edge's two projected vertices, so moving the mesh moves the soft boundary: a
   distance-field formulation of the silhouette, exact in the limit sigma -> 0, and cheap
   because only the boundary band is soft (unlike soft rasterisers that blend every
   triangle into every pixel). Pixels outside the band are exactly 0 or 1.

Which contour edge is nearest is decided without gradients (the four edges whose
midpoints are nearest, :func:`icon.render.raster.nearest_four`), which like visibility is
piecewise constant.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from icon.geometry.mesh import mesh_edges, vertex_normals
from icon.render.raster import coverage, nearest_four, rasterize, to_pixels

__all__ = ["DiffMaps", "DiffRenderer", "coverage", "front_facing", "rasterize", "to_pixels"]


@dataclasses.dataclass
class DiffMaps:
    """Differentiable render of one mesh (H = W = size).

    Attributes:
        normal_front: (H, W, 3) unit normals, front camera frame; 0 on background.
        normal_back: (H, W, 3) back map, pixel-aligned with the front, front camera frame.
        silhouette: (H, W) in [0, 1]; soft within the boundary band.
        mask: (H, W) bool hard coverage (same for front and back).
        face_front: (H, W) int64 visible triangle from the front, -1 on background.
        face_back: (H, W) int64 visible triangle from the back, -1 on background.
    """

    normal_front: torch.Tensor
    normal_back: torch.Tensor
    silhouette: torch.Tensor
    mask: torch.Tensor
    face_front: torch.Tensor
    face_back: torch.Tensor

    def face_visibility(self, num_faces: int) -> torch.Tensor:
        """(F,) bool: the triangle is seen in at least one front pixel."""
        vis = torch.zeros(num_faces, dtype=torch.bool, device=self.face_front.device)
        ids = self.face_front[self.face_front >= 0]
        vis[ids] = True
        return vis


def _edge(a: torch.Tensor, b: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """2D cross product (b - a) x (p - a): twice the signed area of (a, b, p)."""
    return (b[..., 0] - a[..., 0]) * (p[..., 1] - a[..., 1]) - \
        (b[..., 1] - a[..., 1]) * (p[..., 0] - a[..., 0])


def front_facing(vertices_ndc: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(F,) bool: the triangle faces the camera (the z of its unnormalised NDC normal,
    the cross product of its projected edges, is positive)."""
    tri = vertices_ndc[faces]  # (F, 3, 3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0


def _dilate(mask: torch.Tensor, radius: int) -> torch.Tensor:
    """Binary dilation of an (H, W) bool mask by a (2r+1)^2 square (Chebyshev radius r)."""
    if mask.device.type == "cpu":
        kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
        out = cv2.dilate(mask.numpy().astype(np.uint8), kernel)
        return torch.from_numpy(out.astype(bool))
    x = mask[None, None].float()
    return F.max_pool2d(x, 2 * radius + 1, stride=1, padding=radius)[0, 0] > 0


def _erode(mask: torch.Tensor, radius: int) -> torch.Tensor:
    """Binary erosion (pixels beyond the image count as background)."""
    return ~_dilate(~mask, radius)


class DiffRenderer:
    """Differentiable front/back normal maps and silhouette of meshes sharing one topology.

    Args:
        faces: (F, 3) int64 triangles (counter-clockwise = outward).
        size: image size in pixels.
        sigma_px: softness of the silhouette boundary, pixels.
        band_px: half-width of the soft band around the boundary, pixels; the sigmoid
            reaches 1 - 1e-2 at 4.6 sigma, so ``band_px >= 4 * sigma_px`` is sensible.
    """

    def __init__(self, faces: torch.Tensor, size: int = 512, sigma_px: float = 0.75,
                 band_px: int = 3):
        self.faces = torch.as_tensor(faces, dtype=torch.long)
        self.size = int(size)
        self.sigma_px = float(sigma_px)
        self.band_px = int(band_px)
        edges, edge_faces = mesh_edges(self.faces.cpu().numpy())
        self.edges = torch.from_numpy(edges).to(self.faces.device)
        self.edge_faces = torch.from_numpy(edge_faces).to(self.faces.device)
        c = torch.arange(self.size, dtype=torch.float64) + 0.5
        self._pixel_uv = torch.stack(torch.meshgrid(c, c, indexing="xy"), -1).reshape(-1, 2)

    def to(self, device) -> DiffRenderer:
        self.faces, self.edges = self.faces.to(device), self.edges.to(device)
        self.edge_faces = self.edge_faces.to(device)
        self._pixel_uv = self._pixel_uv.to(device)
        return self

    # ------------------------------------------------------------------------------
    def _interpolate_normals(self, vertices: torch.Tensor, vn: torch.Tensor,
                             face_ids: torch.Tensor) -> torch.Tensor:
        """(H*W, 3) normals for pixels whose visible face is ``face_ids`` (-1: none)."""
        pix = torch.nonzero(face_ids >= 0).squeeze(1)
        tri_idx = self.faces[face_ids[pix]]  # (N, 3)
        uv = to_pixels(vertices[:, :2], self.size)
        a, b, c = uv[tri_idx[:, 0]], uv[tri_idx[:, 1]], uv[tri_idx[:, 2]]
        p = self._pixel_uv[pix].to(uv.dtype)
        inv_area = 1.0 / _edge(a, b, c)
        w0 = _edge(b, c, p) * inv_area
        w1 = _edge(c, a, p) * inv_area
        w2 = 1.0 - w0 - w1
        n = w0[:, None] * vn[tri_idx[:, 0]] + w1[:, None] * vn[tri_idx[:, 1]] + \
            w2[:, None] * vn[tri_idx[:, 2]]
        n = F.normalize(n, dim=-1, eps=1e-12)
        out = torch.zeros(self.size * self.size, 3, dtype=vertices.dtype, device=vertices.device)
        return out.index_put((pix,), n)

    def _silhouette(self, vertices: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(H*W,) soft silhouette; see the module docstring."""
        n, r = self.size, self.band_px
        m = mask.reshape(n, n)
        band = (_dilate(m, r) & ~_erode(m, r)).reshape(-1)
        sil = m.reshape(-1).to(vertices.dtype)
        band_pix = torch.nonzero(band).squeeze(1)
        if len(band_pix) == 0:
            return sil
        # contour edges on the outer silhouette
        uv = to_pixels(vertices[:, :2], n)
        with torch.no_grad():
            facing = front_facing(vertices, self.faces)
            f0, f1 = self.edge_faces[:, 0], self.edge_faces[:, 1]
            boundary = f1 < 0
            contour = boundary | (facing[f0] != facing[f1.clamp(min=0)])
            ring = _dilate(_dilate(m, 1) & ~_erode(m, 1), 1).reshape(-1)
            e = self.edges[contour]
            mid = 0.5 * (uv[e[:, 0]] + uv[e[:, 1]])
            cell = mid.floor().long()
            on_image = (cell >= 0).all(1) & (cell < n).all(1)
            keep = torch.zeros_like(on_image)
            keep[on_image] = ring[cell[on_image, 1] * n + cell[on_image, 0]]
            e, mid = e[keep], mid[keep]
        if len(e) == 0:
            return sil
        p = self._pixel_uv[band_pix].to(uv.dtype)
        nearest = nearest_four(p, mid, n)  # (N, 4)
        a, b = uv[e[nearest, 0]], uv[e[nearest, 1]]  # (N, 4, 2)
        ab, ap = b - a, p[:, None, :] - a
        t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp(min=1e-12)).clamp(0.0, 1.0)
        closest = a + t[..., None] * ab
        dist = torch.sqrt(((p[:, None, :] - closest) ** 2).sum(-1) + 1e-12).amin(dim=1)
        sign = torch.where(mask.reshape(-1)[band_pix], 1.0, -1.0).to(dist.dtype)
        return sil.index_put((band_pix,), torch.sigmoid(sign * dist / self.sigma_px))

    def silhouette(self, vertices_ndc: torch.Tensor) -> torch.Tensor:
        """(H, W) soft silhouette alone (no normal maps): for fitting to a mask."""
        if vertices_ndc.ndim != 2 or vertices_ndc.shape[1] != 3:
            raise ValueError(f"vertices_ndc must be (V, 3), got {tuple(vertices_ndc.shape)}")
        mask = coverage(vertices_ndc, self.faces, self.size)
        sil = self._silhouette(vertices_ndc, mask)
        return sil.reshape(self.size, self.size)

    def render(self, vertices_ndc: torch.Tensor) -> DiffMaps:
        """Render one mesh.

        Args:
            vertices_ndc: (V, 3) float, NDC camera frame (differentiable).

        Returns:
            :class:`DiffMaps`.
        """
        if vertices_ndc.ndim != 2 or vertices_ndc.shape[1] != 3:
            raise ValueError(f"vertices_ndc must be (V, 3), got {tuple(vertices_ndc.shape)}")
        n = self.size
        face_front, face_back = rasterize(vertices_ndc.detach(), self.faces, n)
        vn = vertex_normals(vertices_ndc, self.faces)
        front = self._interpolate_normals(vertices_ndc, vn, face_front)
        back = self._interpolate_normals(vertices_ndc, vn, face_back)
        mask = face_front >= 0
        sil = self._silhouette(vertices_ndc, mask)
        return DiffMaps(normal_front=front.reshape(n, n, 3), normal_back=back.reshape(n, n, 3),
                        silhouette=sil.reshape(n, n), mask=mask.reshape(n, n),
                        face_front=face_front.reshape(n, n), face_back=face_back.reshape(n, n))
