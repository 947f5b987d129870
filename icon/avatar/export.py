"""Rigged avatars as glTF 2.0 binary files (``.glb``) that Blender and game engines open and pose.

A file holds one triangle mesh in its bind (rest) pose, skinned to a skeleton of J joint
nodes: ``JOINTS_0`` / ``WEIGHTS_0`` (the 4 largest weights per vertex, renormalised; 8 in
two sets on request, which Blender reads but many engines ignore), inverse bind matrices,
optional linear ``COLOR_0``. It is written by hand (GLB is a 12-byte header, a JSON chunk
and a BIN chunk; pygltflib is not a project dependency) and read back through trimesh's
glTF loader, with the skin read by a separate, spec-following accessor decoder that is
cross-checked against trimesh's decoding.

Frames. The body frame (metres, Z up, the body faces -Y, the subject's left +X) becomes
the glTF frame (metres, Y up, the model faces +Z, its left +X) by the rotation
:data:`~icon.render.camera.GLTF_FROM_BODY` (-90 degrees about X):
``p_gltf = GLTF_FROM_BODY @ p_body``. It is baked into the vertices and joint positions,
so the file needs no correcting root node. A rotation ``R_body`` becomes
``GLTF_FROM_BODY @ R_body @ GLTF_FROM_BODY.T``, i.e. the same angle about the rotated axis
(:func:`gltf_rotation_from_body_rotvec`).

Skeleton. Joint node ``c`` has translation ``p_c - p_parent`` (``p`` the zero-pose joint
positions; the root's own position) and scale 1. By default its rotation is identity, so
every joint frame is aligned with the model axes at rest and its inverse bind matrix is a
pure translation by ``-p_c``. A mesh bound in another pose (the avatar's canonical
"Da-pose", :func:`rigged_avatar_glb`) stores that pose's node rotations instead, and the
inverse bind matrices are the inverses of the joints' world matrices in that pose; node
rotations still mean what ``body_pose`` means, so :func:`gltf_pose_from_body_params`
poses both kinds of file.

How :class:`~icon.body.model.BodyParams` map onto node rotations. In anny's pose
parameterisation ("local-ref", ``anny.utils.kinematics.forward_kinematic``) a bone's posed
pose is ``W_c = W_p [U_p^T | 0] [I | j_c - j_p] [D_c U_c | 0]`` (``U`` its reference
orientation, ``D_c`` the delta). The frame ``G_c = W_c [U_c^T | 0]``, whose axes are
aligned with the body frame in the zero pose, therefore follows

    G_c = G_parent @ [I | j_c - j_parent] @ [R(body_pose_c) | 0],
    G_root = [R(global_orient) | j_root + transl]   (anny: U_root = I, j_root = 0),

with ``j`` the joint positions of the zero pose and ``R(a)`` the rotation of axis-angle
``a`` (identity for bones that are not posable). That is exactly glTF's node composition
(global = parent global @ T @ R @ S) for the skeleton above: a ``body_pose`` axis-angle
("about axes aligned with the body frame when the parent chain is at rest") is the node's
local rotation, after the change of frame. :func:`gltf_pose_from_body_params` does it.

Animation. A file may carry one glTF animation (:class:`JointAnimation`): per driven joint
node one LINEAR sampler of its local rotation (quaternions, consecutive keys on one
hemisphere so that every slerp takes the short way), and one of the root's translation,
all on one time axis (keyframe ``k`` at ``k / fps`` seconds).
:func:`gltf_animation_from_body_params` turns a :class:`~icon.body.model.BodyParams`
sequence into one, with the meaning of :func:`gltf_pose_from_body_params` per keyframe;
:func:`read_rigged_glb` reads it back and :meth:`JointAnimation.frame` gives a keyframe's
node values for :func:`pose_glb_skin`.

The bind mesh written by :func:`rigged_body_glb` is the body in its zero pose (what the
body forward returns for zero pose parameters, pelvis at the origin), not anny's internal
rest mesh. anny's zero pose is itself a slight skinning of that internal mesh (its
"reference orientations" turn pelvis, leg and toe bones by up to ~2.6 degrees), which no
single bind pose reproduces, so a glTF pose differs from the body's own by up to ~2 mm
even with all influences kept; keeping 4 of anny's up to 9 influences per vertex adds more
(see ``tests/test_avatar_export.py`` for the measured figures).
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from icon.geometry.check import check_mesh
from icon.image import linear_to_srgb, srgb_to_linear
from icon.io import atomic_path, decode_image, encode_png
from icon.render.camera import GLTF_FROM_BODY

#: joints per vertex by default: one ``JOINTS_0`` / ``WEIGHTS_0`` set, the one every viewer
#: reads (more go to ``JOINTS_1`` / ``WEIGHTS_1``, ..., 4 per set)
DEFAULT_INFLUENCES = 4

# glTF enums (glTF 2.0 specification, section 5)
_FLOAT, _UNSIGNED_BYTE, _UNSIGNED_SHORT, _UNSIGNED_INT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_TRIANGLES = 4
_COMPONENT_DTYPE = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
                    5125: np.uint32, 5126: np.float32}
_TYPE_SIZE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
# GLB container (section 4.4)
_GLB_MAGIC, _GLB_VERSION = 0x46546C67, 2  # b"glTF"
_CHUNK_JSON, _CHUNK_BIN = 0x4E4F534A, 0x004E4942  # b"JSON", b"BIN\0"
_WEIGHT_SUM_TOL = 1e-5
#: animation channel paths read and written here, and the width of their values
_ANIMATED_PATHS = {"rotation": 4, "translation": 3}
_LINEAR = "LINEAR"
# sampler enums (section 5.26)
_LINEAR_FILTER, _LINEAR_MIPMAP_LINEAR, _CLAMP_TO_EDGE = 9729, 9987, 33071


@dataclasses.dataclass(frozen=True)
class JointAnimation:
    """Keyframed motion of a rigged file's joint nodes: one glTF animation, LINEAR.

    Attributes:
        times: (T,) float seconds, strictly increasing (keyframe ``k`` at ``k / fps``).
        rotations: joint name -> (T, 4) node-local quaternions ``(x, y, z, w)``, glTF
            frame; joints not named keep their stored rotation.
        translations: joint name -> (T, 3) node-local translations, metres, glTF frame.
        name: the animation's name.
    """

    times: np.ndarray
    rotations: Mapping[str, np.ndarray]
    translations: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    name: str = "motion"

    @property
    def frames(self) -> int:
        """The number of keyframes T."""
        return len(self.times)

    def frame(self, k: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Keyframe ``k``'s node rotations and translations by joint name, as
        :func:`joint_global_matrices` and :func:`pose_glb_skin` take them."""
        return ({n: np.asarray(v[k], dtype=np.float64) for n, v in self.rotations.items()},
                {n: np.asarray(v[k], dtype=np.float64) for n, v in self.translations.items()})


# ---- small pure helpers --------------------------------------------------------------
def quaternion_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle (radians) -> (..., 4) unit quaternion, glTF order ``(x, y, z, w)``."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    # sin(angle / 2) / angle, smooth at 0 (np.sinc(x) = sin(pi x) / (pi x))
    xyz = rotvec * 0.5 * np.sinc(angle / (2.0 * np.pi))
    return np.concatenate([xyz, np.cos(angle / 2.0)], axis=-1)


def quaternion_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion ``(x, y, z, w)`` (normalised here) -> (..., 3, 3) rotation."""
    q = np.asarray(quat, dtype=np.float64)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    rows = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def gltf_rotation_from_body_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Body-frame axis-angle (..., 3) -> glTF node rotation (..., 4) ``(x, y, z, w)``.

    ``GLTF_FROM_BODY @ R(a) @ GLTF_FROM_BODY.T`` is the rotation by the same angle about
    the axis ``GLTF_FROM_BODY @ a`` (a proper rotation maps axes to axes).
    """
    return quaternion_from_rotvec(np.asarray(rotvec, dtype=np.float64) @ GLTF_FROM_BODY.T)


def top_influences(weights: np.ndarray,
                   k: int = DEFAULT_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """Keep the ``k`` largest skinning weights per vertex and renormalise them.

    Args:
        weights: (V, J) dense, non-negative.

    Returns:
        joints (V, k) int64, largest weight first (unused slots: joint 0, as the glTF
        spec recommends), and weights (V, k) float64 summing to 1 per row.
    """
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 2:
        raise ValueError(f"skinning weights must be (V, J), got shape {weights.shape}")
    if (weights < -1e-6).any():
        raise ValueError("skinning weights must be non-negative")
    weights = np.clip(weights, 0.0, None)
    k_eff = min(k, weights.shape[1])
    top = np.argsort(-weights, axis=1, kind="stable")[:, :k_eff]
    w = np.take_along_axis(weights, top, axis=1)
    total = w.sum(axis=1, keepdims=True)
    if (total <= 0).any():
        bad = np.flatnonzero(total[:, 0] <= 0)
        raise ValueError(f"{bad.size} vertices have no skinning weight (first: {bad[0]})")
    w = w / total
    top = np.where(w > 0, top, 0)
    if k_eff < k:
        pad = k - k_eff
        top = np.pad(top, ((0, 0), (0, pad)))
        w = np.pad(w, ((0, 0), (0, pad)))
    return top.astype(np.int64), w


def skeleton_order(parents: Sequence[int]) -> list[int]:
    """Joints ordered parents first; checks that ``parents`` is one tree.

    Args:
        parents: (J,) parent index per joint, -1 for the (single) root.

    Raises:
        ValueError: an index out of range, not exactly one root, or a cycle.
    """
    parents = [int(p) for p in parents]
    n = len(parents)
    if n == 0:
        raise ValueError("a skeleton needs at least one joint")
    bad = [j for j, p in enumerate(parents) if p < -1 or p >= n or p == j]
    if bad:
        raise ValueError(f"joint parents out of range or self-parented at joints {bad[:10]}")
    roots = [j for j, p in enumerate(parents) if p == -1]
    if len(roots) != 1:
        raise ValueError(f"a skeleton must have exactly one root, found {len(roots)}: {roots[:10]}")
    children: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    order, stack = [], [roots[0]]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    if len(order) != n:
        missing = sorted(set(range(n)) - set(order))
        raise ValueError(f"joint parents contain a cycle (joints {missing[:10]} unreachable)")
    return order


def _trs_matrix(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``T @ R @ S`` from translations (N, 3), quaternions (N, 4) xyzw, scales (N, 3)."""
    m = np.zeros((len(t), 4, 4))
    m[:, :3, :3] = quaternion_to_matrix(q) * np.asarray(s)[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


# ---- writing -------------------------------------------------------------------------
class _BinaryBuffer:
    """Accumulates the BIN chunk, its bufferViews and accessors (each view 4-byte aligned)."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.length = 0
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(self, array: np.ndarray, component: int, kind: str, target: int | None = None,
            normalized: bool = False, min_max: bool = False) -> int:
        """Append ``array`` (tightly packed, little-endian) as one view + accessor; returns
        the accessor index."""
        dtype = np.dtype(_COMPONENT_DTYPE[component]).newbyteorder("<")
        data = np.ascontiguousarray(array, dtype=dtype)
        raw = data.tobytes()
        view: dict[str, Any] = {"buffer": 0, "byteOffset": self.length, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.chunks.append(raw + b"\0" * (-len(raw) % 4))
        self.length += len(raw) + (-len(raw) % 4)
        rows = data.reshape(len(data), -1)
        accessor: dict[str, Any] = {"bufferView": len(self.views) - 1, "componentType": component,
                                    "count": len(data), "type": kind}
        if normalized:
            accessor["normalized"] = True
        if min_max:  # required for POSITION; exact values of the stored data
            accessor["min"] = rows.min(axis=0).tolist()
            accessor["max"] = rows.max(axis=0).tolist()
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def add_bytes(self, raw: bytes) -> int:
        """Append raw bytes (an image) as one bufferView without a target; returns the
        view's index."""
        self.views.append({"buffer": 0, "byteOffset": self.length, "byteLength": len(raw)})
        self.chunks.append(raw + b"\0" * (-len(raw) % 4))
        self.length += len(raw) + (-len(raw) % 4)
        return len(self.views) - 1

    def data(self) -> bytes:
        return b"".join(self.chunks)


def _glb_bytes(header: Mapping[str, Any], binary: bytes) -> bytes:
    """Pack a glTF JSON header and its BIN chunk into a GLB container."""
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)  # the JSON chunk is padded with spaces
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<II", len(text), _CHUNK_JSON) + text
    if binary:
        chunks += struct.pack("<II", len(binary), _CHUNK_BIN) + binary
    return struct.pack("<III", _GLB_MAGIC, _GLB_VERSION, 12 + len(chunks)) + chunks


def write_rigged_glb(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
                     skin_weights: np.ndarray, joint_names: Sequence[str],
                     joint_parents: Sequence[int], joint_rest_positions: np.ndarray,
                     colours: np.ndarray | None = None, *, name: str = "avatar",
                     influences: int = DEFAULT_INFLUENCES,
                     joint_rest_rotations: np.ndarray | None = None,
                     animation: JointAnimation | None = None,
                     uvs: np.ndarray | None = None, texture: np.ndarray | None = None
                     ) -> Path:
    """Write a skinned mesh and its skeleton as a glTF 2.0 binary file, atomically.

    Args:
        path: output ``.glb`` file.
        vertices: (V, 3) float, metres, body frame, in the rest (bind) pose.
        faces: (F, 3) int triangles, counter-clockwise seen from outside.
        skin_weights: (V, J) dense non-negative weights (rows need not sum to 1); the
            ``influences`` largest per vertex are kept and renormalised.
        joint_names: (J,) unique names (the joint nodes' names).
        joint_parents: (J,) parent index per joint, -1 for the single root.
        joint_rest_positions: (J, 3) float, metres, body frame: the joints' heads in the
            rest pose (the centres their node rotations turn about).
        colours: optional (V, 3) or (V, 4) sRGB vertex colours, float in [0, 1] or uint8;
            stored linear as ``COLOR_0`` (the glTF convention), alpha unchanged.
        name: the mesh and its node's name.
        influences: joints kept per vertex, a multiple of 4 (one ``JOINTS_n`` /
            ``WEIGHTS_n`` set per 4); default :data:`DEFAULT_INFLUENCES`.
        joint_rest_rotations: optional (J, 3) axis-angles (radians, body frame): each
            joint node's local rotation in the pose ``vertices`` are bound in, with the
            meaning of ``body_pose`` (see the module docstring). None: identity (the
            joint positions' own pose).
        animation: optional keyframed motion of the joint nodes (names of
            ``joint_names``), written as one glTF animation (see the module docstring).
        uvs: optional (V, 2) texture coordinates in [0, 1], glTF convention (v down,
            :mod:`icon.geometry.texture`), stored as ``TEXCOORD_0``; with ``texture``.
        texture: optional (T, T, 3) uint8 sRGB image, embedded as a PNG and used as the
            material's ``baseColorTexture``. glTF multiplies the texture by ``COLOR_0``,
            so a textured file normally has no ``colours``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    vertices, faces = check_mesh(vertices, faces, allow_empty=False)
    skin_weights = np.asarray(skin_weights)
    rest = np.asarray(joint_rest_positions, dtype=np.float64)
    names = [str(n) for n in joint_names]
    n_vert, n_joint = len(vertices), len(names)
    if skin_weights.shape != (n_vert, n_joint):
        raise ValueError(f"skin_weights must be (V, J) = ({n_vert}, {n_joint}), "
                         f"got {skin_weights.shape}")
    if rest.shape != (n_joint, 3) or len(joint_parents) != n_joint:
        raise ValueError(f"joint_rest_positions must be (J, 3) and joint_parents (J,) with "
                         f"J = {n_joint}, got {rest.shape} and {len(joint_parents)}")
    if len(set(names)) != n_joint:
        raise ValueError("joint names must be unique")
    if n_joint > 65536:
        raise ValueError(f"at most 65536 joints fit JOINTS_0, got {n_joint}")
    if influences < 4 or influences % 4:
        raise ValueError(f"influences must be a positive multiple of 4, got {influences}")
    if not np.isfinite(rest).all():
        raise ValueError("joint positions must be finite")
    if joint_rest_rotations is None:
        quats = np.tile([0.0, 0.0, 0.0, 1.0], (n_joint, 1))
    else:
        rot = np.asarray(joint_rest_rotations, dtype=np.float64)
        if rot.shape != (n_joint, 3) or not np.isfinite(rot).all():
            raise ValueError(f"joint_rest_rotations must be finite (J, 3) = ({n_joint}, 3), "
                             f"got {rot.shape}")
        quats = gltf_rotation_from_body_rotvec(rot)
        quats[np.linalg.norm(rot, axis=1) == 0.0] = (0.0, 0.0, 0.0, 1.0)
    parents = [int(p) for p in joint_parents]
    order = skeleton_order(parents)
    root = order[0]

    positions = (vertices @ GLTF_FROM_BODY.T).astype(np.float32)
    rest_g = rest @ GLTF_FROM_BODY.T
    translations = np.array([rest_g[j] - (rest_g[parents[j]] if parents[j] >= 0 else 0.0)
                             for j in range(n_joint)])
    joints, weights = top_influences(skin_weights, influences)

    buf = _BinaryBuffer()
    attributes = {"POSITION": buf.add(positions, _FLOAT, "VEC3", _ARRAY_BUFFER, min_max=True)}
    joint_component = _UNSIGNED_BYTE if n_joint <= 256 else _UNSIGNED_SHORT
    for k in range(influences // 4):
        cols = slice(4 * k, 4 * k + 4)
        attributes[f"JOINTS_{k}"] = buf.add(joints[:, cols], joint_component, "VEC4",
                                            _ARRAY_BUFFER)
        attributes[f"WEIGHTS_{k}"] = buf.add(weights[:, cols].astype(np.float32), _FLOAT, "VEC4",
                                             _ARRAY_BUFFER)
    if colours is not None:
        c = np.asarray(colours)
        if c.ndim != 2 or c.shape[0] != n_vert or c.shape[1] not in (3, 4):
            raise ValueError(f"colours must be (V, 3) or (V, 4), got {c.shape}")
        c = c / 255.0 if c.dtype == np.uint8 else np.clip(c.astype(np.float64), 0.0, 1.0)
        c = np.concatenate([srgb_to_linear(c[:, :3]), c[:, 3:]], axis=1)
        attributes["COLOR_0"] = buf.add(c.astype(np.float32), _FLOAT, f"VEC{c.shape[1]}",
                                        _ARRAY_BUFFER)
    material: dict[str, Any] = {"name": "skin", "pbrMetallicRoughness": {
        "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
        "roughnessFactor": 0.8}}
    textured: dict[str, Any] = {}
    if (uvs is None) != (texture is None):
        raise ValueError("uvs and texture come together")
    if uvs is not None:
        uv = np.asarray(uvs, dtype=np.float32)
        if uv.shape != (n_vert, 2) or not np.isfinite(uv).all():
            raise ValueError(f"uvs must be finite (V, 2) = ({n_vert}, 2), got {uv.shape}")
        attributes["TEXCOORD_0"] = buf.add(uv, _FLOAT, "VEC2", _ARRAY_BUFFER)
        image = buf.add_bytes(encode_png(texture))
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        textured = {"images": [{"bufferView": image, "mimeType": "image/png"}],
                    "samplers": [{"magFilter": _LINEAR_FILTER,
                                  "minFilter": _LINEAR_MIPMAP_LINEAR,
                                  "wrapS": _CLAMP_TO_EDGE, "wrapT": _CLAMP_TO_EDGE}],
                    "textures": [{"sampler": 0, "source": 0}]}
    # indices must not use the component type's maximum (primitive restart value)
    index_component = _UNSIGNED_SHORT if n_vert < 65535 else _UNSIGNED_INT
    indices = buf.add(faces.reshape(-1), index_component, "SCALAR", _ELEMENT_ARRAY_BUFFER)

    # joint nodes 0..J-1 (node index == joint index), at their bind rotations
    nodes: list[dict[str, Any]] = []
    for j in range(n_joint):
        node: dict[str, Any] = {"name": names[j], "translation": translations[j].tolist()}
        if not np.array_equal(quats[j], (0.0, 0.0, 0.0, 1.0)):
            node["rotation"] = quats[j].tolist()
        kids = [c for c in range(n_joint) if parents[c] == j]
        if kids:
            node["children"] = kids
        nodes.append(node)
    rest_globals = np.zeros((n_joint, 4, 4))
    local = _trs_matrix(translations, quats, np.ones((n_joint, 3)))
    for j in order:
        rest_globals[j] = local[j] if parents[j] < 0 else rest_globals[parents[j]] @ local[j]
    inverse_bind = np.linalg.inv(rest_globals)
    inverse_bind[:, 3, :] = (0.0, 0.0, 0.0, 1.0)  # exact, as the spec requires
    # glTF matrices are column-major: store each matrix transposed
    ibm = buf.add(inverse_bind.transpose(0, 2, 1).astype(np.float32), _FLOAT, "MAT4")
    animations = [] if animation is None else [_add_animation(buf, animation, names)]

    mesh_node = n_joint  # a scene root beside the skeleton, never a joint's descendant
    nodes.append({"name": name, "mesh": 0, "skin": 0})
    header = {
        "asset": {"version": "2.0", "generator": "icon.avatar.export",
                  "extras": {"source_frame": "icon body frame (metres, Z up, faces -Y) "
                                             "rotated -90 deg about X into glTF's Y up"}},
        "scene": 0,
        "scenes": [{"name": name, "nodes": [root, mesh_node]}],
        "nodes": nodes,
        "meshes": [{"name": name, "primitives": [
            {"attributes": attributes, "indices": indices, "mode": _TRIANGLES, "material": 0}]}],
        # the default glTF material is fully metallic; a matte dielectric reads better
        "materials": [material],
        **textured,
        "skins": [{"name": f"{name}_skeleton", "joints": list(range(n_joint)),
                   "skeleton": root, "inverseBindMatrices": ibm}],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": buf.length}],
    }
    if animations:
        header["animations"] = animations
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(_glb_bytes(header, buf.data()))
    return path


def continuous_quaternions(quats: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions, each sign chosen on the hemisphere of the one before
    (``q`` and ``-q`` are one rotation; a slerp between keys on opposite hemispheres would
    take the long way round)."""
    q = np.array(quats, dtype=np.float64, copy=True)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for k in range(1, len(q)):
        if np.dot(q[k - 1], q[k]) < 0.0:
            q[k] = -q[k]
    return q


def _add_animation(buf: _BinaryBuffer, animation: JointAnimation,
                   joint_names: Sequence[str]) -> dict[str, Any]:
    """Append ``animation``'s keys to ``buf``; returns its glTF ``animations`` entry
    (one shared time accessor, one LINEAR sampler and channel per animated node path)."""
    times = np.asarray(animation.times, dtype=np.float64)
    if times.ndim != 1 or len(times) < 1 or not np.isfinite(times).all():
        raise ValueError(f"animation times must be a finite (T,) array with T >= 1, got shape "
                         f"{times.shape}")
    if (times < 0).any() or (np.diff(times.astype(np.float32)) <= 0).any():
        raise ValueError("animation times must be >= 0 and strictly increasing (in float32)")
    slot = {n: j for j, n in enumerate(joint_names)}
    t_accessor = buf.add(times.astype(np.float32), _FLOAT, "SCALAR", min_max=True)
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []
    for path, tracks in (("rotation", animation.rotations),
                         ("translation", animation.translations)):
        width = _ANIMATED_PATHS[path]
        for joint, values in tracks.items():
            if joint not in slot:
                raise ValueError(f"animation {path} of unknown joint {joint!r}")
            v = np.asarray(values, dtype=np.float64)
            if v.shape != (len(times), width) or not np.isfinite(v).all():
                raise ValueError(f"animation {path} of {joint!r} must be finite "
                                 f"({len(times)}, {width}), got {v.shape}")
            if path == "rotation":
                if (np.linalg.norm(v, axis=1) < 1e-6).any():
                    raise ValueError(f"animation rotation of {joint!r} has a zero quaternion")
                v = continuous_quaternions(v)
            output = buf.add(v.astype(np.float32), _FLOAT, f"VEC{width}")
            samplers.append({"input": t_accessor, "output": output, "interpolation": _LINEAR})
            channels.append({"sampler": len(samplers) - 1,
                             "target": {"node": slot[joint], "path": path}})
    if not channels:
        raise ValueError("an animation needs at least one rotation or translation track")
    return {"name": animation.name, "samplers": samplers, "channels": channels}


# ---- the body as a rigged mesh -------------------------------------------------------
def body_joint_parents(body) -> list[int]:
    """(J_all,) parent index per joint of ``body.all_joint_names`` (-1 for the root).

    Uses ``body.joint_parents`` where a backend provides it, else anny's bone hierarchy
    (``body._anny.bone_parents``).
    """
    parents = getattr(body, "joint_parents", None)
    if parents is None:
        parents = getattr(getattr(body, "_anny", None), "bone_parents", None)
    if parents is None:
        raise ValueError(f"{getattr(body, 'name', type(body).__name__)} body exposes no joint "
                         "hierarchy (joint_parents or _anny.bone_parents)")
    parents = [int(p) for p in parents]
    if len(parents) != len(body.all_joint_names):
        raise ValueError(f"{len(parents)} joint parents for {len(body.all_joint_names)} joints")
    return parents


def zero_pose(body, shape):
    """The body's forward output (B = 1) for shape ``shape`` (S,) in its zero pose."""
    import torch  # lazy: writing, reading and checking a GLB need no torch, only the body helpers

    params = body.default_params(1)
    params.shape = torch.as_tensor(shape, dtype=body.dtype, device=body.device).reshape(1, -1)
    with torch.no_grad():
        return body(params)


def rigged_body_glb(body, params_shape, path: str | os.PathLike,
                    colours: np.ndarray | None = None, *,
                    influences: int = DEFAULT_INFLUENCES) -> Path:
    """Write the body of shape ``params_shape`` as a rigged ``.glb``, bound in its zero pose.

    All of the body's joints (``body.all_joint_names``, 104 for anny, zero-weight ones
    included) become joint nodes, so that the skeleton is the model's whole tree and node
    names match the body's joint names; :func:`gltf_pose_from_body_params` poses it.

    Args:
        body: a :class:`~icon.body.model.BodyModel` (anny).
        params_shape: (S,) or (1, S) shape coefficients (anny: 6 phenotypes in [0, 1]).
        path: output ``.glb`` file.
        colours: optional (V, 3) sRGB vertex colours (see :func:`write_rigged_glb`).
        influences: joints kept per vertex (see :func:`write_rigged_glb`; anny has up to 9).
    """
    out = zero_pose(body, params_shape)

    def as_numpy(t):
        return t.detach().cpu().double().numpy()

    return write_rigged_glb(path, as_numpy(out.vertices[0]), body.faces.cpu().numpy(),
                            as_numpy(body.skinning_weights), body.all_joint_names,
                            body_joint_parents(body), as_numpy(out.joints[0]), colours,
                            name=getattr(body, "name", "body"), influences=influences)


def body_node_rotations(body, body_pose, global_orient=None) -> np.ndarray:
    """(J_all, 3) node-local axis-angles (body frame) of every joint of
    ``body.all_joint_names`` for one pose: ``body_pose`` (J, 3) on the posable joints,
    ``global_orient`` (3,) (default zero) on the root, zero elsewhere; what
    :func:`gltf_pose_from_body_params` sets, as an array."""
    names = list(body.all_joint_names)
    out = np.zeros((len(names), 3))
    pose = np.asarray(body_pose, dtype=np.float64).reshape(len(body.joint_names), 3)
    for i, joint in enumerate(body.joint_names):
        out[names.index(joint)] = pose[i]
    out[body_joint_parents(body).index(-1)] = (0.0, 0.0, 0.0) if global_orient is None \
        else np.asarray(global_orient, dtype=np.float64).reshape(3)
    return out


def rigged_avatar_glb(avatar, body, vertices: np.ndarray, faces: np.ndarray,
                      path: str | os.PathLike, colours: np.ndarray | None = None, *,
                      influences: int = DEFAULT_INFLUENCES,
                      animation: JointAnimation | None = None,
                      atlas=None, texture: np.ndarray | None = None) -> Path:
    """Write a trained avatar's canonical mesh as a rigged ``.glb``, bound in its canonical pose.

    The mesh (:func:`icon.avatar.animate.canonical_mesh`) is bound where it was learned,
    in the body's canonical "Da-pose": joint nodes carry the canonical pose's rotations
    (:func:`body_node_rotations`) and the inverse bind matrices undo them, so the file
    opens in the Da-pose and the glTF skin of a pose ``theta`` is
    ``sum_j w_j G_j(theta) G_j(canonical)^-1 x`` — the avatar's own forward skinning
    (``A_j = T_j(theta) T_j(canonical)^-1``, :mod:`icon.avatar.canonical`) with the
    learned forward weights ``w_fwd`` at each vertex (the ``influences`` largest kept).
    Pose it with :func:`gltf_pose_from_body_params` (the avatar's shape).

    Args:
        avatar: a trained :class:`~icon.avatar.animate.Avatar`.
        body: the body model it was trained with.
        vertices: (V, 3) canonical vertices, metres; faces: (F, 3).
        path: output ``.glb``; colours: optional (V, 3) sRGB (see :func:`write_rigged_glb`).
        animation: optional motion (:func:`gltf_animation_from_body_params` with the
            avatar's shape), written as the file's glTF animation.
        atlas, texture: optional :class:`~icon.geometry.texture.UVAtlas` of the mesh and
            its (T, T, 3) uint8 sRGB texture: the file then holds the atlas's vertices
            (the mesh's, split at the seams; ``colours`` follow them) with their UVs.
    """
    import torch  # lazy: writing, reading and checking a GLB need no torch, only the body helpers

    x = torch.as_tensor(np.asarray(vertices), dtype=torch.float32, device=avatar.device)
    weights = []
    with torch.no_grad():
        for start in range(0, len(x), 65536):
            weights.append(avatar.skinning.forward_weights(x[None, start:start + 65536])[0][0])
    w = torch.cat(weights).double().cpu().numpy()
    zero = zero_pose(body, avatar.body_shape[0])
    rest = body_node_rotations(body, avatar.canonical_pose.detach().cpu().numpy())
    uvs = None
    if atlas is not None:
        if not np.array_equal(atlas.vertex_map[atlas.faces], np.asarray(faces)):
            raise ValueError("the atlas is not one of this mesh (its faces differ)")
        keep = atlas.vertex_map
        vertices, faces, w, uvs = np.asarray(vertices)[keep], atlas.faces, w[keep], atlas.uv
        colours = None if colours is None else np.asarray(colours)[keep]
    return write_rigged_glb(path, vertices, faces, w, body.all_joint_names,
                            body_joint_parents(body),
                            zero.joints[0].detach().cpu().double().numpy(), colours,
                            name="avatar", influences=influences, joint_rest_rotations=rest,
                            animation=animation, uvs=uvs, texture=texture)


def gltf_pose_from_body_params(body, params, index: int = 0
                               ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Node rotations and translations that pose a :func:`rigged_body_glb` file like ``params``.

    ``body_pose`` and ``global_orient`` axis-angles are already node-local rotations (see
    the module docstring); they only change frame. ``transl`` moves the root node, which
    ``global_orient`` turns about its own rest position (the pelvis, at the origin).

    Args:
        body: the body the file was written from.
        params: :class:`~icon.body.model.BodyParams`; entry ``index`` of the batch is used
            (its shape must be the one the file was written with).

    Returns:
        rotations: joint name -> (4,) quaternion ``(x, y, z, w)``, glTF frame;
        translations: root joint name -> (3,) node translation, metres, glTF frame.
    """
    pose = params.body_pose[index].detach().cpu().double().numpy()
    rotations = {name: gltf_rotation_from_body_rotvec(pose[i])
                 for i, name in enumerate(body.joint_names)}
    parents = body_joint_parents(body)
    root = body.all_joint_names[parents.index(-1)]
    rotations[root] = gltf_rotation_from_body_rotvec(
        params.global_orient[index].detach().cpu().double().numpy())
    rest_root = zero_pose(body, params.shape[index]).joints[0, parents.index(-1)]
    offset = rest_root.detach().cpu().double().numpy() + \
        params.transl[index].detach().cpu().double().numpy()
    return rotations, {root: GLTF_FROM_BODY @ offset}


def gltf_animation_from_body_params(body, params, fps: float,
                                    name: str = "motion") -> JointAnimation:
    """A motion (:class:`~icon.body.model.BodyParams`, B = T frames) as the glTF animation
    of a file written from ``body``: keyframe ``k`` at ``k / fps`` seconds holds
    :func:`gltf_pose_from_body_params` of frame ``k`` (the posable joints' and the root's
    rotations, the root's translation).

    Args:
        fps: keyframes per second, > 0.
    """
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    poses = [gltf_pose_from_body_params(body, params, k) for k in range(params.batch_size)]
    if not poses:
        raise ValueError("a motion needs at least one frame")
    return JointAnimation(
        times=np.arange(len(poses), dtype=np.float64) / float(fps),
        rotations={n: np.stack([p[0][n] for p in poses]) for n in poses[0][0]},
        translations={n: np.stack([p[1][n] for p in poses]) for n in poses[0][1]},
        name=name)


# ---- reading -------------------------------------------------------------------------
def _parse_glb(blob: bytes) -> tuple[dict[str, Any], bytes]:
    """GLB container -> (JSON header, BIN chunk); raises ValueError on a malformed file."""
    if len(blob) < 20:
        raise ValueError("file too short for a GLB container")
    magic, version, length = struct.unpack_from("<III", blob, 0)
    if magic != _GLB_MAGIC or version != _GLB_VERSION:
        raise ValueError(f"not a glTF 2.0 binary file (magic {magic:#x}, version {version})")
    if length != len(blob):
        raise ValueError(f"GLB header says {length} bytes, file has {len(blob)}")
    offset, chunks = 12, []
    while offset < length:
        if offset + 8 > length:
            raise ValueError("truncated GLB chunk header")
        size, kind = struct.unpack_from("<II", blob, offset)
        if size % 4 or offset + 8 + size > length:
            raise ValueError(f"GLB chunk at byte {offset} is unaligned or runs past the end")
        chunks.append((kind, blob[offset + 8:offset + 8 + size]))
        offset += 8 + size
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        raise ValueError("the first GLB chunk must be JSON")
    header = json.loads(chunks[0][1].decode("utf-8"))
    binary = next((data for kind, data in chunks[1:] if kind == _CHUNK_BIN), b"")
    return header, binary


def _read_accessor(header: Mapping[str, Any], binary: bytes, index: int) -> np.ndarray:
    """Decode accessor ``index`` (byte offsets, strides, normalisation; no sparse)."""
    acc = header["accessors"][index]
    if "sparse" in acc:
        raise NotImplementedError("sparse accessors are not read here")
    dtype = np.dtype(_COMPONENT_DTYPE[acc["componentType"]]).newbyteorder("<")
    width, count = _TYPE_SIZE[acc["type"]], acc["count"]
    if "bufferView" not in acc:
        out = np.zeros((count, width), dtype=dtype)
    else:
        view = header["bufferViews"][acc["bufferView"]]
        if view.get("buffer", 0) != 0 or "uri" in header["buffers"][view["buffer"]]:
            raise NotImplementedError("only the GLB's own BIN chunk is read")
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        element = width * dtype.itemsize
        stride = view.get("byteStride", element)
        end = start + (count - 1) * stride + element if count else start
        if end > view.get("byteOffset", 0) + view["byteLength"] or end > len(binary):
            raise ValueError(f"accessor {index} runs past its bufferView")
        raw = np.frombuffer(binary, dtype=np.uint8, count=end - start, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (count, element), (stride, 1))
        out = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
    if acc.get("normalized"):
        out = out.astype(np.float64) / np.iinfo(dtype).max
        if dtype.kind == "i":
            out = np.maximum(out, -1.0)
    if acc["type"].startswith("MAT"):  # column-major -> (count, n, n) row-major
        n = int(round(width ** 0.5))
        out = out.reshape(count, n, n).transpose(0, 2, 1)
    return out


def _skin_attributes(header: Mapping[str, Any], binary: bytes,
                     attr: Mapping[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """All ``JOINTS_n`` / ``WEIGHTS_n`` sets of a primitive, side by side: (V, 4 n) each."""
    joints, weights, k = [], [], 0
    while f"JOINTS_{k}" in attr and f"WEIGHTS_{k}" in attr:
        joints.append(_read_accessor(header, binary, attr[f"JOINTS_{k}"]).astype(np.int64))
        weights.append(np.asarray(_read_accessor(header, binary, attr[f"WEIGHTS_{k}"]),
                                  dtype=np.float64))
        k += 1
    if not k:
        raise ValueError("a skinned primitive needs JOINTS_0 and WEIGHTS_0")
    return np.concatenate(joints, axis=1), np.concatenate(weights, axis=1)


def _read_base_texture(header: Mapping[str, Any], binary: bytes,
                       material: int | None) -> np.ndarray | None:
    """(H, W, 3) uint8 image of a material's ``baseColorTexture`` (embedded), or None."""
    if material is None:
        return None
    ref = header["materials"][material].get("pbrMetallicRoughness", {}).get("baseColorTexture")
    if ref is None:
        return None
    view = header["bufferViews"][header["images"][header["textures"][ref["index"]]["source"]]
                                 ["bufferView"]]
    start = view.get("byteOffset", 0)
    return decode_image(binary[start:start + view["byteLength"]])


def read_rigged_glb(path: str | os.PathLike) -> dict[str, Any]:
    """Read a rigged ``.glb`` (one skinned mesh, one skin) back, glTF frame.

    Geometry and the rest pose of the node hierarchy come from trimesh's glTF loader (an
    implementation independent of the writer); the skin, colours and node TRS from this
    module's accessor decoder, which is checked against trimesh's positions and faces.

    Returns:
        A dict with:

        - ``vertices`` (V, 3) float64, metres, glTF frame; ``faces`` (F, 3) int64;
        - ``joints`` (V, K) int64 skin-joint indices; ``weights`` (V, K) float64 (K = 4
          per ``JOINTS_n`` / ``WEIGHTS_n`` set);
        - ``colours`` (V, 3|4) sRGB float in [0, 1], or None;
        - ``uvs`` (V, 2) float64 ``TEXCOORD_0`` (glTF convention), or None; ``texture``
          (T, T, 3) uint8 sRGB, the base colour texture's image, or None;
        - ``joint_names`` list of J names; ``joint_parents`` (J,) int64 skin-joint index
          of each joint's parent joint (-1 for the root); ``skeleton`` the root's index;
        - ``translations`` (J, 3), ``rotations`` (J, 4) xyzw, ``scales`` (J, 3): the joint
          nodes' local TRS as stored;
        - ``inverse_bind_matrices`` (J, 4, 4) row-major;
        - ``rest_globals_trimesh`` (J, 4, 4): each joint node's world matrix at rest, as
          trimesh's scene graph composes it;
        - ``animation``: the file's :class:`JointAnimation` (joint names as keys), or None;
        - ``header``: the glTF JSON.
    """
    import trimesh  # lazy: 0.3 s, for reading back only

    path = Path(path)
    header, binary = _parse_glb(path.read_bytes())
    skinned = [i for i, n in enumerate(header.get("nodes", [])) if "skin" in n and "mesh" in n]
    if len(skinned) != 1 or len(header.get("skins", [])) != 1:
        raise ValueError(f"{path}: expected one skinned mesh node and one skin")
    node = header["nodes"][skinned[0]]
    prim = header["meshes"][node["mesh"]]["primitives"]
    if len(prim) != 1:
        raise ValueError(f"{path}: expected one primitive, found {len(prim)}")
    attr, skin = prim[0]["attributes"], header["skins"][node["skin"]]
    joints, weights = _skin_attributes(header, binary, attr)

    positions = _read_accessor(header, binary, attr["POSITION"]).astype(np.float64)
    faces = _read_accessor(header, binary, prim[0]["indices"]).reshape(-1, 3).astype(np.int64)
    colours = None
    if "COLOR_0" in attr:
        c = np.asarray(_read_accessor(header, binary, attr["COLOR_0"]), dtype=np.float64)
        colours = np.concatenate([linear_to_srgb(c[:, :3]), c[:, 3:]], axis=1)

    uvs = (np.asarray(_read_accessor(header, binary, attr["TEXCOORD_0"]), dtype=np.float64)
           if "TEXCOORD_0" in attr else None)
    texture = _read_base_texture(header, binary, prim[0].get("material"))

    # cross-check against trimesh's independent decoding of the same file
    scene = trimesh.load_scene(str(path), file_type="glb")
    geometry = list(scene.geometry.values())
    if len(geometry) != 1:
        raise ValueError(f"{path}: trimesh found {len(geometry)} meshes, expected 1")
    if not (np.array_equal(np.asarray(geometry[0].vertices, dtype=np.float64), positions)
            and np.array_equal(np.asarray(geometry[0].faces), faces)):
        raise ValueError(f"{path}: trimesh and this reader disagree on the geometry")

    joint_nodes = [int(j) for j in skin["joints"]]
    parent_node: dict[int, int] = {}
    for i, n in enumerate(header["nodes"]):
        for c in n.get("children", []):
            parent_node[c] = i
    slot = {n: k for k, n in enumerate(joint_nodes)}
    joint_parents = np.array([slot.get(parent_node.get(n, -1), -1) for n in joint_nodes])
    names = [header["nodes"][n].get("name", str(n)) for n in joint_nodes]
    trs = [header["nodes"][n] for n in joint_nodes]
    if any("matrix" in n for n in trs):
        raise NotImplementedError("joint nodes with a matrix instead of TRS are not read here")
    # trimesh names nodes by their name (made unique), so joint names map to graph frames
    rest_globals = np.stack([np.asarray(scene.graph[name][0], dtype=np.float64) for name in names])
    ibm = (_read_accessor(header, binary, skin["inverseBindMatrices"]).astype(np.float64)
           if "inverseBindMatrices" in skin else np.tile(np.eye(4), (len(joint_nodes), 1, 1)))
    return {
        "vertices": positions,
        "faces": faces,
        "joints": joints,
        "weights": weights,
        "colours": colours,
        "uvs": uvs,
        "texture": texture,
        "joint_names": names,
        "joint_parents": joint_parents,
        "skeleton": slot.get(skin.get("skeleton", joint_nodes[0]), 0),
        "translations": np.array([n.get("translation", [0.0, 0.0, 0.0]) for n in trs], dtype=float),
        "rotations": np.array([n.get("rotation", [0.0, 0.0, 0.0, 1.0]) for n in trs], dtype=float),
        "scales": np.array([n.get("scale", [1.0, 1.0, 1.0]) for n in trs], dtype=float),
        "inverse_bind_matrices": ibm,
        "rest_globals_trimesh": rest_globals,
        "animation": _read_animation(header, binary, dict(zip(joint_nodes, names, strict=True))),
        "header": header,
    }


def _read_animation(header: Mapping[str, Any], binary: bytes,
                    joint_names: Mapping[int, str]) -> JointAnimation | None:
    """The file's one animation (LINEAR rotation / translation channels of joint nodes,
    ``joint_names``: node index -> name), or None without one."""
    animations = header.get("animations", [])
    if not animations:
        return None
    if len(animations) > 1:
        raise NotImplementedError(f"{len(animations)} animations; one is read here")
    anim = animations[0]
    times, tracks = None, {path: {} for path in _ANIMATED_PATHS}
    for channel in anim["channels"]:
        sampler = anim["samplers"][channel["sampler"]]
        target, path = channel["target"].get("node"), channel["target"]["path"]
        if sampler.get("interpolation", _LINEAR) != _LINEAR or path not in _ANIMATED_PATHS:
            raise NotImplementedError(f"{sampler.get('interpolation')} {path} channels are "
                                      "not read here (LINEAR rotation / translation only)")
        if target not in joint_names:
            raise NotImplementedError(f"a channel animates node {target}, not a joint")
        t = _read_accessor(header, binary, sampler["input"]).astype(np.float64).reshape(-1)
        if times is None:
            times = t
        elif not np.array_equal(t, times):
            raise NotImplementedError("channels on different time axes are not read here")
        tracks[path][joint_names[target]] = \
            _read_accessor(header, binary, sampler["output"]).astype(np.float64)
    if times is None:
        raise ValueError("an animation without channels")
    return JointAnimation(times=times, rotations=tracks["rotation"],
                          translations=tracks["translation"], name=anim.get("name", "motion"))


# ---- posing what was read ------------------------------------------------------------
def _per_joint(data: Mapping[str, Any], values, key: str, width: int) -> np.ndarray:
    """Stored node values ``data[key]`` (J, width) with overrides by name, index or array."""
    out = np.array(data[key], dtype=np.float64, copy=True)
    if values is None:
        return out
    if isinstance(values, Mapping):
        names = list(data["joint_names"])
        for joint, value in values.items():
            out[names.index(joint) if isinstance(joint, str) else int(joint)] = value
        return out
    values = np.asarray(values, dtype=np.float64)
    if values.shape != out.shape or values.shape[1] != width:
        raise ValueError(f"{key} overrides must be (J, {width}) = {out.shape}, got {values.shape}")
    return values


def joint_global_matrices(data: Mapping[str, Any], joint_rotations=None,
                          joint_translations=None) -> np.ndarray:
    """(J, 4, 4) world matrices of the joint nodes: ``global = parent @ T @ R @ S``.

    Args:
        data: from :func:`read_rigged_glb`.
        joint_rotations: node-local rotations replacing the stored ones: a mapping joint
            name (or index) -> (4,) quaternion ``(x, y, z, w)``, or a (J, 4) array.
        joint_translations: likewise node-local translations, (3,) metres.
    """
    rot = _per_joint(data, joint_rotations, "rotations", 4)
    trans = _per_joint(data, joint_translations, "translations", 3)
    local = _trs_matrix(trans, rot, np.asarray(data["scales"], dtype=np.float64))
    parents = [int(p) for p in data["joint_parents"]]
    globals_ = np.zeros_like(local)
    for j in skeleton_order(parents):
        globals_[j] = local[j] if parents[j] < 0 else globals_[parents[j]] @ local[j]
    return globals_


def pose_glb_skin(data: Mapping[str, Any], joint_rotations=None,
                  joint_translations=None) -> np.ndarray:
    """Linear blend skinning as glTF specifies it, from what :func:`read_rigged_glb` read.

    ``v' = sum_k w_k * (G[j_k] @ IBM[j_k]) @ v`` over all ``JOINTS_n`` / ``WEIGHTS_n``
    slots ``(j_k, w_k)``, with ``G`` from
    :func:`joint_global_matrices` (the skinned mesh node's own transform is ignored, as
    the spec says).

    Returns:
        (V, 3) float64 posed vertices, metres, glTF frame.
    """
    skinning = joint_global_matrices(data, joint_rotations, joint_translations) @ \
        np.asarray(data["inverse_bind_matrices"], dtype=np.float64)  # (J, 4, 4)
    blended = np.einsum("vk,vkrc->vrc", data["weights"], skinning[data["joints"]][:, :, :3, :])
    v = np.asarray(data["vertices"], dtype=np.float64)
    return np.einsum("vrc,vc->vr", blended[:, :, :3], v) + blended[:, :, 3]


# ---- structural validation -----------------------------------------------------------
def validate_glb(path: str | os.PathLike) -> None:
    """Check a ``.glb`` against the glTF 2.0 JSON schema and the spec rules a schema cannot
    express (the ones a skinned mesh depends on).

    Checked: container layout; bufferViews inside the buffer; accessors inside their
    views and aligned; POSITION min/max present and equal to the data; vertex-attribute
    views target ARRAY_BUFFER with a valid byteStride (required when shared), index views
    target ELEMENT_ARRAY_BUFFER without one; indices in range; nodes form a forest, scene
    nodes are roots, TRS xor matrix, unit rotations; skin joints are distinct nodes of one
    tree whose root is ``skin.skeleton`` (or below it), inverse bind matrices one MAT4 per
    joint with last row (0, 0, 0, 1); JOINTS_n below the joint count, WEIGHTS_n rows
    (over all sets) summing to 1, unused slots zero, no joint twice in one vertex;
    animations: existing targets and samplers, time inputs float, bounded, >= 0 and
    strictly increasing, LINEAR outputs one per time of the path's type, unit rotations.

    Raises:
        ValueError: listing every problem found.
    """
    from trimesh.exchange.gltf import validate as schema_validate  # lazy: as trimesh above

    path = Path(path)
    header, binary = _parse_glb(path.read_bytes())
    problems: list[str] = []
    try:
        schema_validate(header)
    except Exception as exc:  # jsonschema.ValidationError
        problems.append(f"schema: {getattr(exc, 'message', exc)}")

    buffers = header.get("buffers", [])
    if buffers and "uri" not in buffers[0] and buffers[0]["byteLength"] > len(binary):
        problems.append("buffer 0 is longer than the BIN chunk")
    views, accessors = header.get("bufferViews", []), header.get("accessors", [])
    for i, v in enumerate(views):
        if v.get("byteOffset", 0) + v["byteLength"] > buffers[v["buffer"]]["byteLength"]:
            problems.append(f"bufferView {i} runs past its buffer")
        stride = v.get("byteStride")
        if stride is not None and (stride % 4 or not 4 <= stride <= 252):
            problems.append(f"bufferView {i}: byteStride {stride} not a multiple of 4 in [4, 252]")
    for i, a in enumerate(accessors):
        size = np.dtype(_COMPONENT_DTYPE[a["componentType"]]).itemsize
        if "bufferView" in a:
            v = views[a["bufferView"]]
            element = size * _TYPE_SIZE[a["type"]]
            stride = v.get("byteStride", element)
            end = a.get("byteOffset", 0) + (a["count"] - 1) * stride + element
            if end > v["byteLength"]:
                problems.append(f"accessor {i} runs past bufferView {a['bufferView']}")
            if (a.get("byteOffset", 0) + v.get("byteOffset", 0)) % size:
                problems.append(f"accessor {i} is not aligned to its component size")

    nodes = header.get("nodes", [])
    parent: dict[int, int] = {}
    for i, n in enumerate(nodes):
        if "matrix" in n and any(k in n for k in ("translation", "rotation", "scale")):
            problems.append(f"node {i} has both a matrix and TRS")
        if "rotation" in n and abs(np.linalg.norm(n["rotation"]) - 1.0) > 1e-5:
            problems.append(f"node {i}: rotation is not a unit quaternion")
        for c in n.get("children", []):
            if c in parent:
                problems.append(f"node {c} has two parents")
            parent[c] = i
    for s in header.get("scenes", []):
        problems += [f"scene node {r} is not a root" for r in s.get("nodes", []) if r in parent]

    def ancestors(n: int) -> list[int]:
        chain, seen = [], {n}
        while n in parent:
            n = parent[n]
            if n in seen:
                problems.append(f"node hierarchy has a cycle through node {n}")
                break
            seen.add(n)
            chain.append(n)
        return chain

    attribute_views: dict[int, int] = {}
    for m, mesh in enumerate(header.get("meshes", [])):
        for p, prim in enumerate(mesh["primitives"]):
            where = f"mesh {m} primitive {p}"
            attr = prim["attributes"]
            for acc in attr.values():
                if "bufferView" in accessors[acc]:
                    k = accessors[acc]["bufferView"]
                    attribute_views[k] = attribute_views.get(k, 0) + 1
                    if views[k].get("target", _ARRAY_BUFFER) != _ARRAY_BUFFER:
                        problems.append(f"{where}: attribute view {k} does not target ARRAY_BUFFER")
            pos = accessors[attr["POSITION"]] if "POSITION" in attr else None
            if pos is None or "min" not in pos or "max" not in pos:
                problems.append(f"{where}: POSITION accessor lacks min/max")
            else:
                data = _read_accessor(header, binary, attr["POSITION"])
                if not (np.array_equal(np.asarray(pos["min"], dtype=np.float32), data.min(0))
                        and np.array_equal(np.asarray(pos["max"], dtype=np.float32), data.max(0))):
                    problems.append(f"{where}: POSITION min/max do not match the data")
            if "indices" in prim:
                ia = accessors[prim["indices"]]
                iv = views[ia["bufferView"]]
                target = iv.get("target", _ELEMENT_ARRAY_BUFFER)
                if "byteStride" in iv or target != _ELEMENT_ARRAY_BUFFER:
                    problems.append(f"{where}: index view must target ELEMENT_ARRAY_BUFFER "
                                    "and have no byteStride")
                idx = _read_accessor(header, binary, prim["indices"])
                limit = np.iinfo(_COMPONENT_DTYPE[ia["componentType"]]).max
                if pos is not None and (idx.max() >= pos["count"] or idx.max() == limit):
                    problems.append(f"{where}: indices out of range")
    problems += [f"bufferView {k} is shared by {c} attributes but has no byteStride"
                 for k, c in attribute_views.items() if c > 1 and "byteStride" not in views[k]]

    for i, n in enumerate(nodes):
        if "skin" not in n:
            continue
        skin = header["skins"][n["skin"]]
        joints = skin["joints"]
        if len(set(joints)) != len(joints) or not all(0 <= j < len(nodes) for j in joints):
            problems.append(f"skin {n['skin']}: joints must be distinct node indices")
            continue
        if i in joints or any(a in joints for a in ancestors(i)):
            problems.append(f"skinned mesh node {i} lies inside its own skeleton")
        roots = {([j] + ancestors(j))[-1] for j in joints}
        if len(roots) != 1:
            problems.append(f"skin {n['skin']}: joints belong to {len(roots)} trees")
        elif "skeleton" in skin:
            sk = skin["skeleton"]
            joint_set = set(joints)
            common = [j for j in joints if not (set(ancestors(j)) & joint_set)]
            if any(sk != c and sk not in ancestors(c) for c in common):
                problems.append(f"skin {n['skin']}: skeleton {sk} is not above every joint root")
        if "inverseBindMatrices" in skin:
            ia = accessors[skin["inverseBindMatrices"]]
            if ia["type"] != "MAT4" or ia["componentType"] != _FLOAT or ia["count"] != len(joints):
                problems.append(f"skin {n['skin']}: inverseBindMatrices must be one float MAT4 "
                                f"per joint ({len(joints)}), got {ia['count']} {ia['type']}")
            else:
                ibm = _read_accessor(header, binary, skin["inverseBindMatrices"])
                if not np.array_equal(ibm[:, 3, :], np.tile([0, 0, 0, 1], (len(joints), 1))):
                    problems.append(f"skin {n['skin']}: inverse bind matrices' last row "
                                    "is not (0, 0, 0, 1)")
        for prim in header["meshes"][n["mesh"]]["primitives"]:
            attr = prim["attributes"]
            if "JOINTS_0" not in attr or "WEIGHTS_0" not in attr:
                problems.append(f"skinned mesh {n['mesh']} lacks JOINTS_0/WEIGHTS_0")
                continue
            jnt, wgt = _skin_attributes(header, binary, attr)
            if jnt.max() >= len(joints):
                problems.append(f"mesh {n['mesh']}: JOINTS_n index >= joint count")
            if np.abs(wgt.sum(1) - 1.0).max() > _WEIGHT_SUM_TOL or (wgt < 0).any():
                problems.append(f"mesh {n['mesh']}: WEIGHTS_0 rows are not normalised")
            if (jnt[wgt == 0] != 0).any():
                problems.append(f"mesh {n['mesh']}: unused JOINTS_n slots are not zero")
            used = np.where(wgt > 0, jnt, -1 - np.arange(jnt.shape[1]))
            if (np.sort(used, 1)[:, 1:] == np.sort(used, 1)[:, :-1]).any():
                problems.append(f"mesh {n['mesh']}: a joint appears twice in one vertex")
    problems += _animation_problems(header, binary)
    if problems:
        raise ValueError(f"{path}: invalid glTF:\n  " + "\n  ".join(problems))


def _animation_problems(header: Mapping[str, Any], binary: bytes) -> list[str]:
    """What is wrong with the animations (section 3.11): channel targets, sampler
    inputs (float scalars with min/max, >= 0, strictly increasing), LINEAR outputs (one
    per input, the path's type, unit rotations), one channel per node path."""
    problems: list[str] = []
    accessors, n_nodes = header.get("accessors", []), len(header.get("nodes", []))
    for a, anim in enumerate(header.get("animations", [])):
        samplers, seen = anim.get("samplers", []), set()
        for c, channel in enumerate(anim.get("channels", [])):
            where = f"animation {a} channel {c}"
            node, path = channel["target"].get("node"), channel["target"]["path"]
            if node is None or not 0 <= node < n_nodes:
                problems.append(f"{where}: target node {node} does not exist")
            if (node, path) in seen:
                problems.append(f"{where}: node {node} {path} is animated twice")
            seen.add((node, path))
            if not 0 <= channel["sampler"] < len(samplers):
                problems.append(f"{where}: sampler {channel['sampler']} does not exist")
                continue
            sampler = samplers[channel["sampler"]]
            inp, out = accessors[sampler["input"]], accessors[sampler["output"]]
            if inp["type"] != "SCALAR" or inp["componentType"] != _FLOAT \
                    or "min" not in inp or "max" not in inp:
                problems.append(f"{where}: input must be float SCALAR with min/max")
                continue
            t = _read_accessor(header, binary, sampler["input"]).reshape(-1)
            if t[0] < 0 or (np.diff(t) <= 0).any():
                problems.append(f"{where}: input times must be >= 0 and strictly increasing")
            if path in _ANIMATED_PATHS and sampler.get("interpolation", _LINEAR) == _LINEAR:
                if out["count"] != inp["count"] or out["type"] != f"VEC{_ANIMATED_PATHS[path]}":
                    problems.append(f"{where}: output must be {inp['count']} "
                                    f"VEC{_ANIMATED_PATHS[path]}")
                elif path == "rotation" and np.abs(np.linalg.norm(
                        _read_accessor(header, binary, sampler["output"]), axis=1) - 1).max() \
                        > 1e-5:
                    problems.append(f"{where}: rotations are not unit quaternions")
    return problems
