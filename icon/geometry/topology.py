"""Topology of triangle meshes on plain arrays: edge counts and holes
(:func:`mesh_topology`), connected pieces (:func:`face_components`,
:func:`largest_component`) and sub-meshes (:func:`keep_faces`).

Computed here once for the project. Meshes are numpy arrays: vertices (V, 3) float (any
frame and unit; body frame, metres, in this project), faces (F, 3) int, counter-clockwise
= outward.

Watertight, here, means closed, edge-manifold and consistently oriented: every
undirected edge belongs to exactly two faces that traverse it in opposite directions
(:func:`mesh_topology`, our own edge counting). That is what an inside/outside test,
a signed distance or a 3D print needs; trimesh's ``is_watertight`` (edges in exactly two
faces) plus ``is_winding_consistent`` is the same property.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class MeshTopology:
    """Edge counts of a triangle mesh (see :func:`mesh_topology`).

    Attributes:
        boundary_edges: undirected edges with one face.
        non_manifold_edges: undirected edges with three or more faces.
        misoriented_edges: edges whose two faces traverse them in the same direction.
        holes: boundary loops (connected pieces of the boundary edges).
    """

    boundary_edges: int
    non_manifold_edges: int
    misoriented_edges: int
    holes: int

    @property
    def watertight(self) -> bool:
        return self.boundary_edges == 0 and self.non_manifold_edges == 0 \
            and self.misoriented_edges == 0

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "watertight": self.watertight}


def mesh_topology(faces: np.ndarray) -> MeshTopology:
    """Count boundary, non-manifold and misoriented edges and the holes of a mesh.

    Args:
        faces: (F, 3) int triangles, counter-clockwise = outward.
    """
    # lazy: the Snakefile's parse imports this module (icon.stages.reconstruct); scipy
    # would add 0.3 s to every dry run
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return MeshTopology(0, 0, 0, 0)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    n = int(hi.max()) + 1
    # one int64 key per undirected edge (1-D unique is much faster than unique(axis=0))
    keys, inverse, count = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    # a consistently oriented manifold edge is traversed once each way: +1 and -1
    forward = np.where(directed[:, 0] < directed[:, 1], 1, -1)
    balance = np.bincount(inverse.reshape(-1), weights=forward, minlength=len(keys))
    two = count == 2
    single = keys[count == 1]
    boundary = np.stack([single // n, single % n], axis=1)
    holes = 0
    if len(boundary):
        ids, local = np.unique(boundary, return_inverse=True)
        local = local.reshape(-1, 2)
        graph = coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])),
                           shape=(len(ids), len(ids)))
        holes = int(connected_components(graph, directed=False)[0])
    return MeshTopology(boundary_edges=int((count == 1).sum()),
                        non_manifold_edges=int((count > 2).sum()),
                        misoriented_edges=int((two & (balance != 0)).sum()), holes=holes)


def face_components(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, int]:
    """Connected pieces of a mesh (faces sharing a vertex are connected).

    Args:
        faces: (F, 3) int.
        num_vertices: V.

    Returns:
        label: (F,) int64 piece of each face, pieces numbered by decreasing face count
            (0 = the largest; ties by first face).
        count: number of pieces (vertices used by no face form none).
    """
    # lazy: not at Snakefile parse time (see mesh_topology)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros(0, dtype=np.int64), 0
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                       shape=(num_vertices, num_vertices))
    _, vertex_label = connected_components(graph, directed=False)
    raw = vertex_label[f[:, 0]]
    used, raw = np.unique(raw, return_inverse=True)
    sizes = np.bincount(raw)
    first = np.full(len(used), len(f))
    np.minimum.at(first, raw, np.arange(len(f)))
    order = np.lexsort((first, -sizes))  # by size, descending; then by first face
    rank = np.empty(len(used), dtype=np.int64)
    rank[order] = np.arange(len(used))
    return rank[raw.reshape(-1)], len(used)


def keep_faces(vertices: np.ndarray, faces: np.ndarray,
               keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sub-mesh of the faces where ``keep`` is True, without unused vertices.

    Returns:
        vertices: (V', 3), faces: (F', 3) re-indexed, and ``index`` (V',) int64: the
        original index of each kept vertex (to carry per-vertex data along).
    """
    f = np.asarray(faces, dtype=np.int64)[np.asarray(keep, dtype=bool)]
    index = np.unique(f)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[index] = np.arange(len(index))
    return np.asarray(vertices)[index], remap[f], index


def largest_component(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The connected piece with the most faces, vertices re-indexed.

    Args:
        vertices: (V, 3); faces: (F, 3) int.

    Returns:
        (V', 3) vertices (same dtype), (F', 3) int64 faces.
    """
    label, n = face_components(faces, len(vertices))
    if n <= 1:
        v, f, _ = keep_faces(vertices, faces, np.ones(len(faces), dtype=bool))
        return v, f
    v, f, _ = keep_faces(vertices, faces, label == 0)
    return v, f
