"""Self-intersection of a posed body: how deep its parts reach into each other.

:func:`is_self_intersecting` closes each body part of :mod:`icon.body.parts` into a
watertight mesh (the part's faces plus a fan over each boundary loop,
:class:`PartVolumes`), and tests the vertices of every other, non-adjacent part for
occupancy in it with open3d's ``RaycastingScene``; the depth of the vertices found inside
is their signed distance. A pose whose deepest vertex is more than ``tol_m`` inside
another part is rejected, so contact (hands on hips, crossed arms) passes and
interpenetration does not. Parts joined at a joint (upper and lower arm, ...) are not
tested against each other; the torso and the parts joined to it (upper arms, thighs,
head) are tested against each other only with the vertices farther apart in the rest pose
than :data:`ADJACENT_MARGIN_M` (6 cm; 12 cm at the hip crease, which skinning collapses in
deep hip flexion). About 30 ms per pose on 2 CPU threads, plus the forward pass.

The pose sampler (:func:`icon.synth.poses.sample_pose`) rejects its drafts with
:func:`max_penetration`. open3d is imported inside the functions that cast rays: it is a
heavy import that the rest of the package does not need.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from icon.body.model import BodyModel, BodyOutput, BodyParams
from icon.body.parts import PART_NAMES, part_index

#: default penetration depth (metres) above which a pose counts as self-intersecting
DEFAULT_TOLERANCE_M = 0.015
#: for parts joined to the torso, only vertices farther than this (metres) from the other
#: part in the rest pose are tested against each other. The hip crease gets a wider margin:
#: deep hip flexion folds belly and thigh onto each other, and linear blend skinning
#: collapses that fold by a few centimetres in any body (a skinning artefact, not a pose
#: to reject); the margin still tests knees against the chest.
ADJACENT_MARGIN_M: dict[str, float] = {"head": 0.06, "upper_arm_l": 0.06, "upper_arm_r": 0.06,
                                       "upper_leg_l": 0.12, "upper_leg_r": 0.12}


#: parts joined at a joint: never tested against each other
_JOINED: tuple[tuple[str, str], ...] = (
    ("upper_arm_l", "lower_arm_l"), ("upper_arm_r", "lower_arm_r"),
    ("lower_arm_l", "hand_l"), ("lower_arm_r", "hand_r"),
    ("upper_leg_l", "lower_leg_l"), ("upper_leg_r", "lower_leg_r"),
    ("lower_leg_l", "foot_l"), ("lower_leg_r", "foot_r"),
)  # fmt: skip


def _boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) edges used by one face only, oriented as in that face."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, inverse, counts = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
    return edges[counts[inverse.reshape(-1)] == 1]


class PartVolumes:
    """Each body part closed into a watertight mesh: its faces (a face belongs to the part
    of at least two of its vertices, else of its first) plus a fan from every boundary
    loop to the loop's centroid (extra vertices appended after the body's)."""

    def __init__(self, faces: np.ndarray, labels: np.ndarray):
        n = len(labels)
        face_labels = labels[faces]
        face_part = np.where(face_labels[:, 1] == face_labels[:, 2], face_labels[:, 1],
                             face_labels[:, 0])
        self.labels = labels
        self.loops: list[np.ndarray] = []
        self.part_faces: list[np.ndarray] = []
        for p in range(len(PART_NAMES)):
            own = faces[face_part == p]
            edges = _boundary_edges(own)
            graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
            _, component = connected_components(graph, directed=False)
            caps = [own]
            for c in np.unique(component[edges[:, 0]]):
                loop_edges = edges[component[edges[:, 0]] == c]
                centre = n + len(self.loops)
                self.loops.append(np.unique(loop_edges))
                # the cap face runs the boundary edge backwards, keeping the outward winding
                caps.append(np.stack([loop_edges[:, 1], loop_edges[:, 0],
                                      np.full(len(loop_edges), centre)], axis=1))
            self.part_faces.append(np.concatenate(caps).astype(np.uint32))

    def closed_vertices(self, vertices: np.ndarray) -> np.ndarray:
        """(V + loops, 3) float32: the vertices plus every loop centroid."""
        centres = np.stack([vertices[loop].mean(axis=0) for loop in self.loops])
        return np.ascontiguousarray(np.concatenate([vertices, centres]), dtype=np.float32)


_VOLUMES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def part_volumes(body: BodyModel) -> PartVolumes:
    """The closed part meshes of ``body`` (made once per body)."""
    if body not in _VOLUMES:
        _VOLUMES[body] = PartVolumes(body.faces.cpu().numpy(), body.part_labels.cpu().numpy())
    return _VOLUMES[body]


def _test_sets(labels: np.ndarray, rest: np.ndarray, margins: Mapping[str, float]
               ) -> list[tuple[int, np.ndarray]]:
    """(part B, vertex indices to test inside B) for every part B."""
    joined = {frozenset((part_index(a), part_index(b))) for a, b in _JOINED}
    torso = part_index("torso")
    near_torso = {part_index(p): m for p, m in margins.items()}
    members = [np.flatnonzero(labels == p) for p in range(len(PART_NAMES))]
    trees: dict[int, cKDTree] = {}
    sets = []
    for b in range(len(PART_NAMES)):
        chosen = []
        for a in range(len(PART_NAMES)):
            if a == b or frozenset((a, b)) in joined:
                continue
            idx = members[a]
            if (a == torso and b in near_torso) or (b == torso and a in near_torso):
                if b not in trees:
                    trees[b] = cKDTree(rest[members[b]])
                dist, _ = trees[b].query(rest[idx])
                idx = idx[dist > near_torso[b if a == torso else a]]
            chosen.append(idx)
        sets.append((b, np.concatenate(chosen)))
    return sets


def penetration_depths(body: BodyModel, params: BodyParams,
                       margins_m: Mapping[str, float] | None = None
                       ) -> dict[tuple[str, str], float]:
    """How deep each part's vertices reach inside each other, tested part (see the module
    docstring for which pairs are tested).

    Args:
        params: a batch of ONE pose.
        margins_m: per part joined to the torso, the rest-pose distance (metres) from the
            torso below which its vertices are not tested (default
            :data:`ADJACENT_MARGIN_M`).

    Returns:
        {(part whose vertices are inside, part they are inside of): depth in metres} for
        the pairs with at least one vertex inside.
    """
    if params.batch_size != 1:
        raise ValueError(f"penetration_depths takes one pose, got a batch of "
                         f"{params.batch_size}")
    with torch.no_grad():
        out = body(params)
    margins = ADJACENT_MARGIN_M if margins_m is None else margins_m
    return _penetrations(body, out, out.vertices[0].double().cpu().numpy(), margins)


def _penetrations(body: BodyModel, out: BodyOutput, verts: np.ndarray,
                  margins: Mapping[str, float], stop_above: float | None = None
                  ) -> dict[tuple[str, str], float]:
    import open3d as o3d  # lazy: 0.6 s to import; see the module docstring

    volumes = part_volumes(body)
    rest = out.rest_vertices[0].double().cpu().numpy()
    closed = o3d.core.Tensor(volumes.closed_vertices(verts))
    points = np.ascontiguousarray(verts, dtype=np.float32)
    found: dict[tuple[str, str], float] = {}
    for b, idx in _test_sets(volumes.labels, rest, margins):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(closed, o3d.core.Tensor(volumes.part_faces[b]))
        inside = scene.compute_occupancy(o3d.core.Tensor(points[idx])).numpy() > 0
        if not inside.any():
            continue
        hits = idx[inside]
        depth = -scene.compute_signed_distance(o3d.core.Tensor(points[hits])).numpy()
        for a in np.unique(volumes.labels[hits]):
            d = float(depth[volumes.labels[hits] == a].max())
            if d > 0:
                found[(PART_NAMES[a], PART_NAMES[b])] = d
        if stop_above is not None and found and max(found.values()) > stop_above:
            break
    return found


def max_penetration(body: BodyModel, out: BodyOutput, verts: np.ndarray,
                    tol: float | None = None) -> float:
    """The deepest penetration (metres) of the posed ``verts`` (V, 3) (``out``'s, float64,
    body frame) over the tested part pairs; 0 if none. With ``tol``, the test stops at
    the first part found deeper than it (the value is then only known to exceed it)."""
    found = _penetrations(body, out, verts, ADJACENT_MARGIN_M, stop_above=tol)
    return max(found.values(), default=0.0)


def is_self_intersecting(body: BodyModel, params: BodyParams,
                         tol_m: float = DEFAULT_TOLERANCE_M) -> bool:
    """Whether some part reaches more than ``tol_m`` metres inside a non-adjacent part.

    Args:
        params: a batch of ONE pose (any shape, orientation and translation).
    """
    if params.batch_size != 1:
        raise ValueError(f"is_self_intersecting takes one pose, got a batch of "
                         f"{params.batch_size}")
    with torch.no_grad():
        out = body(params)
    verts = out.vertices[0].double().cpu().numpy()
    return max_penetration(body, out, verts, tol=tol_m) > tol_m
