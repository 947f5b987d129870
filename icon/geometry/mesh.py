"""Mesh quantities shared by both renderers (torch, differentiable)."""

from __future__ import annotations

import numpy as np
import torch
from scipy.sparse import coo_matrix


def face_normals(vertices: torch.Tensor, faces: torch.Tensor,
                 normalize: bool = True) -> torch.Tensor:
    """Face normals, counter-clockwise winding = outward.

    Args:
        vertices: (..., V, 3) float.
        faces: (F, 3) int64.
        normalize: unit length if True, else the cross product (2 x area).

    Returns:
        (..., F, 3) normals.
    """
    v0, v1, v2 = (vertices[..., faces[:, k], :] for k in range(3))
    n = torch.linalg.cross(v1 - v0, v2 - v0, dim=-1)
    return torch.nn.functional.normalize(n, dim=-1, eps=1e-12) if normalize else n


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted vertex normals (unit), differentiable.

    Args:
        vertices: (V, 3) float.
        faces: (F, 3) int64.

    Returns:
        (V, 3) unit normals; a vertex used by no face gets (0, 0, 0).
    """
    fn = face_normals(vertices, faces, normalize=False)  # area-weighted
    vn = torch.zeros_like(vertices).index_add(0, faces.reshape(-1),
                                              fn.repeat_interleave(3, dim=0))
    return torch.nn.functional.normalize(vn, dim=-1, eps=1e-12)


def vertex_normals_np(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """:func:`vertex_normals` for numpy arrays (same implementation)."""
    return vertex_normals(torch.from_numpy(np.asarray(vertices, dtype=np.float64)),
                          torch.from_numpy(np.asarray(faces, dtype=np.int64))).numpy()


def mesh_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and the faces on each side.

    Args:
        faces: (F, 3) int.

    Returns:
        edges: (E, 2) int64 vertex pairs (sorted within a pair).
        edge_faces: (E, 2) int64 face indices; -1 where an edge has one face (boundary).
            For non-manifold edges (3+ faces) the first two are kept.
    """
    faces = np.asarray(faces, dtype=np.int64)
    f = faces.shape[0]
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(f), 3)
    half.sort(axis=1)
    # one int64 key per edge: same edges, same (lexicographic) order as a row-wise
    # np.unique, ~10x faster
    stride = np.int64(half.max(initial=0) + 1)
    keys, inverse = np.unique(half[:, 0] * stride + half[:, 1], return_inverse=True)
    edges = np.stack([keys // stride, keys % stride], 1)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    sorted_inv = inverse[order]
    first = np.searchsorted(sorted_inv, np.arange(len(edges)), side="left")
    count = np.bincount(inverse, minlength=len(edges))
    edge_faces = np.full((len(edges), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = owner[order[first]]
    has_two = count >= 2
    edge_faces[has_two, 1] = owner[order[first[has_two] + 1]]
    return edges, edge_faces


def vertex_adjacency(faces: np.ndarray, num_vertices: int):
    """(V, V) scipy CSR matrix, 1 where two vertices share an edge."""
    edges, _ = mesh_edges(faces)
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    return coo_matrix((np.ones(len(i)), (i, j)), shape=(num_vertices, num_vertices)).tocsr()


def smooth_vertex_values(values: np.ndarray, faces: np.ndarray, iterations: int,
                         adjacency=None) -> np.ndarray:
    """Diffuse per-vertex values over the mesh: ``x <- (x + mean of neighbours) / 2``.

    Each iteration spreads a value by about one edge; ``iterations`` steps blur over
    roughly ``sqrt(iterations)`` edge lengths.

    Args:
        values: (V,) or (V, C) float.
        faces: (F, 3) int.
        adjacency: optional precomputed :func:`vertex_adjacency`.
    """
    values = np.asarray(values, dtype=np.float64)
    adjacency = adjacency if adjacency is not None else vertex_adjacency(faces, len(values))
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    inv_degree = 1.0 / np.maximum(degree, 1.0)
    x = values.reshape(len(values), -1)
    for _ in range(iterations):
        x = 0.5 * (x + (adjacency @ x) * inv_degree[:, None])
    return x.reshape(values.shape)
