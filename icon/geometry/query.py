"""Closest-point and inside/outside queries against a triangle mesh, for millions of points.

open3d's RaycastingScene does the work: ``compute_closest_points`` (~2.4 s per million
points on 2 cores for an anny body) and ``compute_occupancy`` (~0.1 s per million, by ray
parity, so the mesh should be closed). Signed distance = distance to the closest point,
negative inside.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import open3d as o3d

from icon.geometry.check import check_mesh


@dataclasses.dataclass
class ClosestPoints:
    """Answers for N query points (frame and units of the mesh).

    Attributes:
        points: (N, 3) float32 closest points on the surface.
        face: (N,) int64 triangle of the closest point.
        bary: (N, 3) float32 barycentric weights of that triangle's vertices.
        vertex: (N, 3) int64 the triangle's vertex indices.
        distance: (N,) float32 unsigned distance.
        inside: (N,) bool, the query point is inside the (closed) mesh; None if not asked.
    """

    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    vertex: np.ndarray
    distance: np.ndarray
    inside: np.ndarray | None

    @property
    def signed_distance(self) -> np.ndarray:
        """(N,) float32, negative inside (needs ``inside``)."""
        if self.inside is None:
            raise ValueError("signed distance needs the inside test (closest(..., sign=True))")
        return np.where(self.inside, -self.distance, self.distance)

    def subset(self, index: np.ndarray) -> ClosestPoints:
        """The answers of the queries ``index`` selects (an int or bool index into N)."""
        return ClosestPoints(points=self.points[index], face=self.face[index],
                             bary=self.bary[index], vertex=self.vertex[index],
                             distance=self.distance[index],
                             inside=None if self.inside is None else self.inside[index])

    def interpolate(self, attribute: np.ndarray) -> np.ndarray:
        """Barycentric interpolation of a per-vertex attribute (V, ...) at the closest points."""
        attribute = np.asarray(attribute)
        w = self.bary.reshape(self.bary.shape + (1,) * (attribute.ndim - 1))
        return (attribute[self.vertex] * w).sum(axis=1)


class MeshQuery:
    """Closest points and occupancy for one mesh; build once, query many times.

    Args:
        vertices: (V, 3) float, any frame (answers are in the same frame and units).
        faces: (F, 3) int, counter-clockwise = outward.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        v, f = check_mesh(vertices, faces)  # open3d takes out-of-range indices silently
        self.vertices = np.ascontiguousarray(v, dtype=np.float32)
        self.faces = np.ascontiguousarray(f)
        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(self.vertices),
                                 o3d.core.Tensor(self.faces.astype(np.uint32)))

    def _tensor(self, points: np.ndarray):
        pts = np.ascontiguousarray(points, dtype=np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"query points must be (N, 3), got {pts.shape}")
        return self._o3d.core.Tensor(pts), pts

    def occupancy(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: inside the mesh (ray parity; the mesh should be closed)."""
        t, _ = self._tensor(points)
        return self.scene.compute_occupancy(t).numpy() > 0.5

    def closest(self, points: np.ndarray, sign: bool = True) -> ClosestPoints:
        """Closest surface points of (N, 3) queries; with ``sign`` also inside/outside."""
        t, pts = self._tensor(points)
        ans = self.scene.compute_closest_points(t)
        closest = ans["points"].numpy()
        face = ans["primitive_ids"].numpy().astype(np.int64)
        uv = ans["primitive_uvs"].numpy()
        bary = np.empty((len(pts), 3), dtype=np.float32)
        bary[:, 1:] = uv  # open3d: p = (1 - u - v) v0 + u v1 + v v2
        bary[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
        distance = np.linalg.norm(pts - closest, axis=1).astype(np.float32)
        inside = self.scene.compute_occupancy(t).numpy() > 0.5 if sign else None
        return ClosestPoints(points=closest, face=face, bary=bary, vertex=self.faces[face],
                             distance=distance, inside=inside)
