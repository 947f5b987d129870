"""Pose families for synthetic data, self-intersection rejection, and seed-fixed splits.

Families
--------
Each family is a small generative recipe: key angles and reach targets per limb with
random variation drawn from a :class:`numpy.random.Generator`. Limbs are posed by aiming
(upper-segment direction + hinge flexion) or by two-bone inverse kinematics to a target
(a foot on the floor, a hand on the hip, a wrist in front of the chest); targets on the
body are measured on the subject's own mesh, so a recipe fits thin and heavy, short and
tall bodies alike. Asymmetric recipes are written for the left side and mirrored with
probability 1/2 (a mirror keeps the x component of every axis-angle and negates y and z,
swapping left and right joints).

- :data:`FASHION_FAMILIES`: the poses of fashion photos and of CAPE-FP ("standing",
  "contrapposto", "walking", "arms_at_sides", "akimbo", "arms_crossed", "arms_raised").
- :data:`HARD_FAMILIES`: large joint angles, occlusions and contacts ("lunge",
  "deep_squat", "kick", "sitting", "bending", "twisting", "arms_overhead", "dance",
  "jumping").

Every pose is clamped into :meth:`BodyModel.bounds`; a draft that the clamp would move by
more than :data:`MAX_CLAMP_DEG` at some joint is redrawn rather than distorted. Feet are
put on the ground: ``transl`` lifts or lowers the body so that its lowest foot point is at
the height it has in the zero pose (``jumping`` adds a lift). A draft whose body goes
:data:`FLOOR_TOLERANCE_M` below that floor (a hand through the ground) is redrawn.

Self-intersection
-----------------
:func:`is_self_intersecting` closes each body part of :mod:`icon.body.parts` into a
watertight mesh (the part's faces plus a fan over each boundary loop), and tests the
vertices of every other, non-adjacent part for occupancy in it with open3d's
``RaycastingScene``; the depth of the vertices found inside is their signed distance. A
pose whose deepest vertex is more than ``tol_m`` inside another part is rejected, so
contact (hands on hips, crossed arms) passes and interpenetration does not. Parts joined
at a joint (upper and lower arm, ...) are not tested against each other; the torso and
the parts joined to it (upper arms, thighs, head) are tested against each other only with
the vertices farther apart in the rest pose than :data:`ADJACENT_MARGIN_M` (6 cm; 12 cm at
the hip crease, which skinning collapses in deep hip flexion). About 30 ms per pose on
2 CPU threads, plus the forward pass.

Splits
------
``SPLITS = ("train", "val", "test-fp", "test-nfp")``, mirroring the paper's CAPE-FP /
CAPE-NFP evaluation: "train" and "val" draw from :data:`TRAINING_FAMILIES`, "test-fp"
from the fashion families (in-distribution poses, all of them training families), and
"test-nfp" only from :data:`HELD_OUT_FAMILIES`, which never occur in the other splits.
The held-out families are "kick" (one leg raised high in front or to the side while
balancing on the other), "sitting" (seated on an unseen chair: thighs horizontal, shins
vertical, torso upright, hands on the thighs or in the lap) and "dance" (on one leg with
the other in passé, lifted behind or pointed sideways; arms at mixed heights; torso bent
sideways). Like CAPE-NFP's, these are poses outside the training distribution rather than
new mixtures of seen joint angles: no training family balances on one leg with the other
lifted (every standing family has both feet on the floor, "jumping" has both in the air),
and none holds both thighs horizontal with the torso upright over vertical shins (a lunge
does so with one leg, the other stretched back; a squat folds the knees far more and
leans the torso over the feet). The held-out families are
all hard poses, so test-nfp is also harder than test-fp, as in the paper's benchmark.

Sample ``index`` of a split has family ``families_for_split(split)[index % n]``
(:func:`split_family`) and its own random stream
``SeedSequence([seed, sha256(kind/split), index])`` (see :func:`split_kind_rng`), so the same
(split, index, seed) always gives identical parameters and splits never share a stream.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import weakref
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from icon.body.model import BodyModel, BodyOutput, BodyParams
from icon.body.parts import PART_NAMES, part_index

# ------------------------------------------------------------------ families and splits
FASHION_FAMILIES: tuple[str, ...] = (
    "standing", "contrapposto", "walking", "arms_at_sides", "akimbo", "arms_crossed",
    "arms_raised",
)  # fmt: skip
HARD_FAMILIES: tuple[str, ...] = (
    "lunge", "deep_squat", "kick", "sitting", "bending", "twisting", "arms_overhead",
    "dance", "jumping",
)  # fmt: skip
ALL_FAMILIES: tuple[str, ...] = FASHION_FAMILIES + HARD_FAMILIES
#: families of the "test-nfp" split only (see the module docstring for why these)
HELD_OUT_FAMILIES: tuple[str, ...] = ("kick", "sitting", "dance")
TRAINING_FAMILIES: tuple[str, ...] = tuple(f for f in ALL_FAMILIES
                                           if f not in HELD_OUT_FAMILIES)
SPLITS: tuple[str, ...] = ("train", "val", "test-fp", "test-nfp")
_SPLIT_FAMILIES: dict[str, tuple[str, ...]] = {
    "train": TRAINING_FAMILIES, "val": TRAINING_FAMILIES, "test-fp": FASHION_FAMILIES,
    "test-nfp": HELD_OUT_FAMILIES,
}

#: default penetration depth (metres) above which a pose counts as self-intersecting
DEFAULT_TOLERANCE_M = 0.015
#: drafts tried per sample before giving up
MAX_ATTEMPTS = 30
#: a draft that clamping into the range of motion would move by more than this at some
#: joint (degrees, rotation angle) is redrawn
MAX_CLAMP_DEG = 12.0
#: how far (metres) the posed body may reach below the floor of its feet
FLOOR_TOLERANCE_M = 0.02
#: for parts joined to the torso, only vertices farther than this (metres) from the other
#: part in the rest pose are tested against each other. The hip crease gets a wider margin:
#: deep hip flexion folds belly and thigh onto each other, and linear blend skinning
#: collapses that fold by a few centimetres in any body (a skinning artefact, not a pose
#: to reject); the margin still tests knees against the chest.
ADJACENT_MARGIN_M: dict[str, float] = {"head": 0.06, "upper_arm_l": 0.06, "upper_arm_r": 0.06,
                                       "upper_leg_l": 0.12, "upper_leg_r": 0.12}

_STREAM_KIND = "pose"


def families_for_split(split: str) -> tuple[str, ...]:
    """The pose families a split draws from."""
    check_split(split)
    return _SPLIT_FAMILIES[split]


def split_family(split: str, index: int) -> str:
    """The family of sample ``index`` of ``split``: ``families[index % len(families)]``."""
    families = families_for_split(split)
    return families[index % len(families)]


def check_split(split: str) -> None:
    """Raise ``ValueError`` unless ``split`` is one of :data:`SPLITS`."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")


def split_kind_rng(kind: str, split: str, index: int, seed: int = 0) -> np.random.Generator:
    """The random stream of sample ``index`` of ``split`` for one kind of draw.

    ``kind`` names what is drawn ("pose", "subject", ...), so that different samplers of
    the same sample are independent. The key is ``SeedSequence([seed, h, index])`` with
    ``h`` the first 8 bytes of ``sha256(f"{kind}/{split}")`` (stable across processes and
    Python versions, unlike ``hash()``).

    Not the same streams as :func:`icon.synth.generate.split_stream_rng` (numbered streams,
    keyed by ``crc32(split)``, for outfits, hair, views and occupancy): both families key
    the synthetic data sets and the pinned draws of the tests, so they stay apart.
    """
    check_split(split)
    if index < 0 or seed < 0:
        raise ValueError(f"index and seed must be >= 0, got {index} and {seed}")
    digest = hashlib.sha256(f"{kind}/{split}".encode()).digest()
    key = int.from_bytes(digest[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([int(seed), key, int(index)]))


# ------------------------------------------------------------------ public result
@dataclasses.dataclass(eq=False)
class PoseSample:
    """One sampled pose (shape-independent parameters of :class:`BodyParams`, B = 1 removed).

    Attributes:
        family: the pose family it was drawn from.
        body_pose: (J, 3) float32 axis-angle per posable joint, radians.
        global_orient: (3,) float32 axis-angle of the whole body, radians.
        transl: (3,) float32 metres, body frame; puts the feet on the ground for the shape
            it was sampled with.
    """

    family: str
    body_pose: np.ndarray
    global_orient: np.ndarray
    transl: np.ndarray

    def to_params(self, body: BodyModel, shape: np.ndarray | torch.Tensor | None = None
                  ) -> BodyParams:
        """A batch of one :class:`BodyParams` (``shape`` (S,) default: the body's default)."""
        kw = {"dtype": body.dtype, "device": body.device}
        shape_t = (body.default_shape if shape is None else torch.as_tensor(shape, **kw))
        return BodyParams(shape=shape_t.reshape(1, -1).clone(),
                          global_orient=torch.as_tensor(self.global_orient, **kw)[None],
                          body_pose=torch.as_tensor(self.body_pose, **kw)[None],
                          transl=torch.as_tensor(self.transl, **kw)[None])

    def as_dict(self) -> dict[str, object]:
        """Plain lists for a JSON manifest."""
        return {"family": self.family, "body_pose": self.body_pose.tolist(),
                "global_orient": self.global_orient.tolist(), "transl": self.transl.tolist()}


# ------------------------------------------------------------------ rotation helpers
_X, _Y, _Z = np.eye(3)
#: body-frame directions (the body faces -Y)
_FORWARD, _BACK, _UP, _DOWN = -_Y, _Y, _Z, -_Z


def _rotvec_deg(x: float, y: float, z: float) -> np.ndarray:
    """(3, 3) rotation of the axis-angle (x, y, z) given in degrees."""
    return Rotation.from_rotvec(np.radians([x, y, z])).as_matrix()


def _axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    return Rotation.from_rotvec(_unit(axis) * angle_rad).as_matrix()


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking unit direction ``a`` to unit direction ``b``."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        ortho = np.cross(a, _X if abs(a[0]) < 0.9 else _Y)
        return _axis_angle(ortho, math.pi)
    return _axis_angle(axis, math.atan2(s, c))


def _frame_map(u0: np.ndarray, a0: np.ndarray, u: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking the orthonormal pair (u0, a0) to (u, a)."""
    src = np.stack([u0, a0, np.cross(u0, a0)], axis=1)
    dst = np.stack([u, a, np.cross(u, a)], axis=1)
    return dst @ src.T


def _heading(yaw_deg: float) -> np.ndarray:
    return _rotvec_deg(0.0, 0.0, yaw_deg)


def _perp(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Component of ``v`` perpendicular to unit ``axis``."""
    return v - np.dot(v, axis) * axis


def arm_direction(raise_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit direction of a LEFT limb: ``raise`` 0 hangs down, 90 horizontal, 180 up;
    ``azimuth`` 0 points out to the side (+X), +90 forward (-Y), -90 backward."""
    r, a = math.radians(raise_deg), math.radians(azimuth_deg)
    return np.array([math.sin(r) * math.cos(a), -math.sin(r) * math.sin(a), -math.cos(r)])


def swing_direction(abduct_deg: float, swing_deg: float) -> np.ndarray:
    """Unit direction of a LEFT arm hanging ``abduct`` degrees out to the side (+X) and
    swung ``swing`` degrees forward (negative: backward) about the left-right axis."""
    a, w = math.radians(abduct_deg), math.radians(swing_deg)
    return np.array([math.sin(a), -math.cos(a) * math.sin(w), -math.cos(a) * math.cos(w)])


def leg_direction(flex_deg: float, abduct_deg: float) -> np.ndarray:
    """Unit thigh direction of the LEFT leg: ``flex`` swings it forward (90 = horizontal),
    ``abduct`` out to the side (+X)."""
    f, a = math.radians(flex_deg), math.radians(abduct_deg)
    return np.array([math.sin(a), -math.sin(f) * math.cos(a), -math.cos(f) * math.cos(a)])


def _mirror_vec(v: np.ndarray) -> np.ndarray:
    """Reflect a position or direction through the body's sagittal plane (x -> -x)."""
    return np.array([-v[0], v[1], v[2]])


# ------------------------------------------------------------------ the rig of one shape
_SIDES = ("l", "r")
_BONE_SIDE = {"l": ".L", "r": ".R"}


@dataclasses.dataclass(frozen=True)
class _Limb:
    """A two-segment limb in the zero pose (body frame, metres).

    ``u0``/``f0`` unit directions of the upper/lower segment, ``a0`` the hinge axis
    (flexion is a positive rotation about it), ``theta0`` the flexion the zero pose already
    has (radians), ``l1``/``l2`` segment lengths, ``tip0`` unit direction of the end
    segment (wrist -> middle finger, ankle -> toes).
    """

    upper: str
    lower: str
    end: str
    parent: str
    u0: np.ndarray
    f0: np.ndarray
    a0: np.ndarray
    theta0: float
    theta_min: float
    theta_max: float
    l1: float
    l2: float
    tip0: np.ndarray
    bend_default: np.ndarray  # (3,) in the parent frame: where the lower segment bends
    bend_fallback: np.ndarray  # used when the limb points along bend_default


@dataclasses.dataclass(frozen=True)
class _Rig:
    """Zero-pose skeleton and surface of one body shape (everything the recipes measure)."""

    names: tuple[str, ...]
    parents: np.ndarray  # (N,) parent bone index, -1 for the root
    heads: np.ndarray  # (N, 3) zero-pose bone heads
    vertices: np.ndarray  # (V, 3) zero-pose vertices
    labels: np.ndarray  # (V,) part index
    floor_z: float  # lowest foot point in the zero pose
    arm_clearance_deg: float  # least arm abduction that keeps a hanging arm off the torso
    ankle_height: float  # ankle joint above the sole
    ball_offset: float  # ball of the foot in front of the ankle
    heel_offset: float  # back of the heel behind the ankle
    limbs: dict[str, _Limb]

    def index(self, bone: str) -> int:
        return self.names.index(bone)

    def head(self, bone: str) -> np.ndarray:
        return self.heads[self.index(bone)]


# Limb flexion limits (radians, angle between the segments): the range of motion keeps
# elbows at least slightly bent and knees no straighter than in the zero pose.
_ELBOW_MIN_FLEX = math.radians(15.0)
_ELBOW_MAX_FLEX = math.radians(150.0)
_KNEE_MAX_FLEX = math.radians(150.0)
_KNEE_MIN_EXTRA = math.radians(1.0)


def _build_rig(body: BodyModel, shape: torch.Tensor) -> _Rig:
    """Measure the zero pose of ``shape`` (S,): one forward pass plus the arm clearance."""
    params = body.default_params(1)
    params.shape = shape.reshape(1, -1).to(params.shape)
    with torch.no_grad():
        out = body(params)
    heads = out.joints[0].double().cpu().numpy()
    verts = out.vertices[0].double().cpu().numpy()
    labels = body.part_labels.cpu().numpy()
    names = tuple(body.all_joint_names)
    parents = np.asarray(_bone_parents(body), dtype=np.int64)
    h = {n: heads[i] for i, n in enumerate(names)}
    foot = verts[(labels == part_index("foot_l")) | (labels == part_index("foot_r"))]
    floor = float(foot[:, 2].min())
    ankle = h["foot.L"]
    left_foot = verts[labels == part_index("foot_l")]
    limbs = {}
    for side, suffix in _BONE_SIDE.items():
        for kind in ("arm", "leg"):
            if kind == "arm":
                upper, lower, end, tip, parent = ("upperarm01", "lowerarm01", "wrist",
                                                  "finger3-1", "shoulder01")
                bend, fallback = _FORWARD, _UP
            else:
                upper, lower, end, tip, parent = ("upperleg01", "lowerleg01", "foot",
                                                  "toe3-1", "pelvis")
                bend, fallback = _BACK, _DOWN
            p_u, p_l, p_e = h[upper + suffix], h[lower + suffix], h[end + suffix]
            u0, f0 = _unit(p_l - p_u), _unit(p_e - p_l)
            a0 = _unit(np.cross(u0, _perp(bend, u0)))
            theta0 = math.atan2(float(np.dot(np.cross(u0, f0), a0)), float(np.dot(u0, f0)))
            if kind == "arm":
                lo, hi = _ELBOW_MIN_FLEX, _ELBOW_MAX_FLEX
            else:
                lo, hi = theta0 + _KNEE_MIN_EXTRA, _KNEE_MAX_FLEX
            limbs[f"{kind}_{side}"] = _Limb(
                upper=upper + suffix, lower=lower + suffix, end=end + suffix,
                parent=parent + suffix, u0=u0, f0=f0, a0=a0, theta0=theta0, theta_min=lo,
                theta_max=hi, l1=float(np.linalg.norm(p_l - p_u)),
                l2=float(np.linalg.norm(p_e - p_l)),
                tip0=_unit(h[tip + suffix] - p_e), bend_default=bend,
                bend_fallback=fallback)
    return _Rig(names=names, parents=parents, heads=heads, vertices=verts, labels=labels,
                floor_z=floor, arm_clearance_deg=_arm_clearance(body, verts, h),
                ankle_height=float(ankle[2] - floor),
                ball_offset=float(ankle[1] - h["toe3-1.L"][1]),
                heel_offset=float(left_foot[:, 1].max() - ankle[1]), limbs=limbs)


#: arm abductions tried by :func:`_arm_clearance` (degrees from hanging straight down)
_CLEARANCE_STEPS_DEG = np.arange(0.0, 46.0, 1.0)
#: how deep (metres) the rigidly lowered arm may sink into the torso and still count as clear
_CLEARANCE_DEPTH_M = 0.006
#: lower-arm vertices within this distance (metres) of the elbow are part of the check
_CLEARANCE_FOREARM_M = 0.12


def _arm_clearance(body: BodyModel, verts: np.ndarray, heads: Mapping[str, np.ndarray]
                   ) -> float:
    """Least abduction (degrees from straight down) at which the left upper arm and elbow,
    swung rigidly down in the frontal plane from the zero pose, stay out of the torso.

    Only the vertices that the self-intersection test checks against the torso take part
    (those farther from it than the upper arm's :data:`ADJACENT_MARGIN_M`). Heavy bodies
    need their arms held away from the body; recipes add their own abduction on top.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    volumes = _volumes_for(body)
    labels = volumes.labels
    shoulder, elbow = heads["upperarm01.L"], heads["lowerarm01.L"]
    arm = (labels == part_index("upper_arm_l")) | (
        (labels == part_index("lower_arm_l"))
        & (np.linalg.norm(verts - elbow, axis=1) < _CLEARANCE_FOREARM_M))
    torso = labels == part_index("torso")
    far, _ = cKDTree(verts[torso]).query(verts[arm])
    points = verts[arm][far > ADJACENT_MARGIN_M["upper_arm_l"]] - shoulder
    u0 = _unit(elbow - shoulder)
    zero_pose_deg = math.degrees(math.acos(float(np.clip(-u0[2], -1.0, 1.0))))
    # a positive rotation about +Y lowers the left arm
    lowered = np.stack([points @ _rotvec_deg(0.0, zero_pose_deg - a, 0.0).T + shoulder
                        for a in _CLEARANCE_STEPS_DEG])  # (steps, P, 3)
    flat = o3d.core.Tensor(lowered.reshape(-1, 3).astype(np.float32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(volumes.closed_vertices(verts)),
                        o3d.core.Tensor(volumes.part_faces[part_index("torso")]))
    inside = scene.compute_occupancy(flat).numpy().reshape(lowered.shape[:2]) > 0
    depth = np.zeros(inside.shape)
    if inside.any():
        hits = o3d.core.Tensor(lowered[inside].astype(np.float32))
        depth[inside] = -scene.compute_signed_distance(hits).numpy()
    clear = depth.max(axis=1) < _CLEARANCE_DEPTH_M
    return float(_CLEARANCE_STEPS_DEG[np.argmax(clear)] if clear.any()
                 else _CLEARANCE_STEPS_DEG[-1])


def _bone_parents(body: BodyModel) -> Sequence[int]:
    anny = getattr(body, "_anny", None)
    if anny is None:
        raise TypeError(f"pose recipes need the anny skeleton, got a {body.name} body")
    return list(anny.bone_parents)


# ------------------------------------------------------------------ forward kinematics
def _forward_kinematics(rig: _Rig, root: np.ndarray, local: Mapping[str, np.ndarray]
                        ) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (relative to the zero pose) and heads of every bone.

    anny's "local-ref" deltas compose as ``W_c = W_p D_c`` with heads following
    ``h_c = h_p + W_p (h0_c - h0_p)`` (checked against anny to 1e-15).

    Returns:
        (N, 3, 3) rotations and (N, 3) head positions, body frame, metres.
    """
    n = len(rig.names)
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    rot[0], pos[0] = root, rig.heads[0]
    for i in range(1, n):
        p = rig.parents[i]
        delta = local.get(rig.names[i])
        rot[i] = rot[p] if delta is None else rot[p] @ delta
        pos[i] = pos[p] + rot[p] @ (rig.heads[i] - rig.heads[p])
    return rot, pos


# ------------------------------------------------------------------ drafts
@dataclasses.dataclass
class _Aim:
    """Point the upper segment along ``direction`` and flex the hinge by ``flex_deg``
    towards ``bend`` (both in ``frame``: "parent" = the limb's parent bone, "heading" = the
    body's heading frame)."""

    direction: np.ndarray
    flex_deg: float
    bend: np.ndarray | None = None
    frame: str = "parent"


@dataclasses.dataclass
class _Reach:
    """Put the end joint (wrist, ankle) at ``target`` (heading frame, metres; or a function
    of the partly posed body) with the middle joint (elbow, knee) towards ``pole``."""

    target: np.ndarray | Callable[[_Posed], np.ndarray]
    pole: np.ndarray


_Goal = _Aim | _Reach


@dataclasses.dataclass
class _Foot:
    """Foot placement: "flat" keeps the sole horizontal (then pitched by ``pitch_deg``,
    positive lifting the heel); "relative" sets ``pitch_deg`` relative to the shin
    (positive points the toes)."""

    mode: str = "flat"
    pitch_deg: float = 0.0


@dataclasses.dataclass
class _Draft:
    """What a recipe decides. Angles in degrees; vectors in the heading frame."""

    heading_deg: float = 0.0
    tilt_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # root rotvec after heading
    local_deg: dict[str, tuple[float, float, float]] = dataclasses.field(default_factory=dict)
    goals: dict[str, _Goal] = dataclasses.field(default_factory=dict)  # "arm_l", "leg_r"...
    feet: dict[str, _Foot] = dataclasses.field(default_factory=dict)
    hands: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # hand directions
    lift_m: float = 0.0
    mirror: bool = False


class _Posed:
    """The body part-way through posing: what reach targets are measured on."""

    def __init__(self, rig: _Rig, heading: np.ndarray, rot: np.ndarray, pos: np.ndarray):
        self.rig, self.heading, self.rot, self.pos = rig, heading, rot, pos

    def joint(self, bone: str) -> np.ndarray:
        """(3,) posed head of ``bone``, heading frame."""
        return self.heading.T @ self.pos[self.rig.index(bone)]

    def surface(self, part: str, bone: str, z: float, direction: np.ndarray,
                band: float = 0.02, side: float = 0.0) -> np.ndarray:
        """(3,) heading-frame point of ``part``'s surface, carried rigidly by ``bone``.

        Picked in the zero pose among the part's vertices with height within ``band`` of
        ``z`` (and x of the sign of ``side`` when non-zero): the one farthest along
        ``direction`` (zero-pose frame).
        """
        r = self.rig
        sel = (r.labels == part_index(part)) & (np.abs(r.vertices[:, 2] - z) < band)
        if side:
            sel &= np.sign(r.vertices[:, 0]) == np.sign(side)
        pts = r.vertices[sel]
        if len(pts) == 0:
            raise RuntimeError(f"no {part} vertices near z = {z:.3f}")
        p0 = pts[np.argmax(pts @ np.asarray(direction, dtype=np.float64))]
        i = r.index(bone)
        world = self.pos[i] + self.rot[i] @ (p0 - r.heads[i])
        return self.heading.T @ world

    def mirrored(self) -> _Posed:
        """The same measurements on the body's mirror image (left and right swapped), so
        that a target written for the left side measures the right side."""
        return _MirroredPosed(self)


def _swap_side(name: str) -> str:
    for a, b in ((".L", ".R"), ("_l", "_r")):
        if name.endswith(a):
            return name[: -len(a)] + b
        if name.endswith(b):
            return name[: -len(b)] + a
    return name


class _MirroredPosed(_Posed):
    """A :class:`_Posed` seen in a mirror (x -> -x, left <-> right)."""

    def __init__(self, posed: _Posed):
        super().__init__(posed.rig, posed.heading, posed.rot, posed.pos)
        self._posed = posed

    def joint(self, bone: str) -> np.ndarray:
        return _mirror_vec(self._posed.joint(_swap_side(bone)))

    def surface(self, part: str, bone: str, z: float, direction: np.ndarray,
                band: float = 0.02, side: float = 0.0) -> np.ndarray:
        return _mirror_vec(self._posed.surface(_swap_side(part), _swap_side(bone), z,
                                               _mirror_vec(direction), band, -side))

    def mirrored(self) -> _Posed:
        return self._posed


def _solve_limb(limb: _Limb, goal: _Goal, posed: _Posed
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local rotations of the upper and lower joints, and the lower segment's world rotation."""
    rig, heading = posed.rig, posed.heading
    parent_rot = posed.rot[rig.index(limb.parent)]
    root = posed.pos[rig.index(limb.upper)]
    if isinstance(goal, _Reach):
        target = goal.target(posed) if callable(goal.target) else goal.target
        target = heading @ np.asarray(target, dtype=np.float64)
        d_max = math.sqrt(limb.l1**2 + limb.l2**2
                          + 2 * limb.l1 * limb.l2 * math.cos(limb.theta_min))
        d_min = math.sqrt(limb.l1**2 + limb.l2**2
                          + 2 * limb.l1 * limb.l2 * math.cos(limb.theta_max))
        offset = target - root
        dist = float(np.clip(np.linalg.norm(offset), d_min, d_max))
        dt = _unit(offset)
        cos_a = (limb.l1**2 + dist**2 - limb.l2**2) / (2 * limb.l1 * dist)
        sin_a = math.sqrt(max(0.0, 1.0 - cos_a**2))
        pole = _perp(heading @ goal.pole, dt)
        if np.linalg.norm(pole) < 1e-6:
            pole = _perp(parent_rot @ -limb.bend_default, dt)
        mid = root + limb.l1 * (cos_a * dt + sin_a * _unit(pole))
        u = _unit(mid - root)
        f = _unit(root + dist * dt - mid)
        theta = math.atan2(float(np.linalg.norm(np.cross(u, f))), float(np.dot(u, f)))
        hinge = np.cross(u, f)
        if np.linalg.norm(hinge) < 1e-6:
            hinge = np.cross(u, _perp(parent_rot @ limb.bend_default, u))
    else:
        frame = parent_rot if goal.frame == "parent" else heading
        u = _unit(frame @ goal.direction)
        bend = frame @ (limb.bend_default if goal.bend is None else goal.bend)
        if np.linalg.norm(_perp(_unit(bend), u)) < 0.3:
            bend = frame @ limb.bend_fallback
        hinge = np.cross(u, _perp(bend, u))
        theta = math.radians(goal.flex_deg)
    theta = float(np.clip(theta, limb.theta_min, limb.theta_max))
    upper_world = _frame_map(limb.u0, limb.a0, u, _unit(hinge))
    lower_local = _axis_angle(limb.a0, theta - limb.theta0)
    return parent_rot.T @ upper_world, lower_local, upper_world @ lower_local


def _foot_local(foot: _Foot, shin_world: np.ndarray, knee_axis: np.ndarray) -> np.ndarray:
    """Local foot rotation. A flat foot points its toes where the knee bends (normal to
    the knee's hinge ``knee_axis``, world frame), whatever the shin's inclination."""
    if foot.mode == "relative":
        return _rotvec_deg(foot.pitch_deg, 0.0, 0.0)
    toes = np.cross(knee_axis, _UP)
    if np.linalg.norm(toes) < 1e-6:
        toes = _FORWARD.copy()
    yaw = math.atan2(toes[0], -toes[1])
    world = _rotvec_deg(0.0, 0.0, math.degrees(yaw)) @ _rotvec_deg(foot.pitch_deg, 0.0, 0.0)
    return shin_world.T @ world


def _solve_draft(rig: _Rig, draft: _Draft) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(3, 3) root rotation and the local rotation of every posed joint."""
    heading = _heading(draft.heading_deg)
    root = heading @ _rotvec_deg(*draft.tilt_deg)
    local = {j: _rotvec_deg(*v) for j, v in draft.local_deg.items()}
    for kind in ("leg", "arm"):  # arm targets may sit on the posed legs
        rot, pos = _forward_kinematics(rig, root, local)
        posed = _Posed(rig, heading, rot, pos)
        for side in _SIDES:
            name = f"{kind}_{side}"
            goal = draft.goals.get(name)
            if goal is None:
                continue
            limb = rig.limbs[name]
            upper, lower, lower_world = _solve_limb(limb, goal, posed)
            local[limb.upper], local[limb.lower] = upper, lower
            if kind == "leg":
                local[limb.end] = _foot_local(draft.feet.get(side, _Foot()), lower_world,
                                              lower_world @ limb.a0)
            elif side in draft.hands:
                hand = lower_world.T @ (heading @ _unit(draft.hands[side]))
                local[limb.end] = _min_rotation(limb.tip0, hand)
    return root, local


# ------------------------------------------------------------------ recipe building blocks
def _spine(rng: np.random.Generator, flex: tuple[float, float] = (-3, 5),
           side: tuple[float, float] = (-3, 3), twist: tuple[float, float] = (-6, 6),
           ) -> dict[str, tuple[float, float, float]]:
    """Spread a total bend (degrees, drawn per axis) evenly over the three spine joints."""
    total = (rng.uniform(*flex), rng.uniform(*side), rng.uniform(*twist))
    return {j: tuple(t / 3.0 for t in total) for j in ("spine05", "spine03", "spine01")}


def _neck(rng: np.random.Generator, flex: tuple[float, float] = (-8, 10),
          side: tuple[float, float] = (-8, 8), turn: tuple[float, float] = (-20, 20),
          ) -> dict[str, tuple[float, float, float]]:
    """Head and neck, a total drawn per axis and split evenly."""
    total = (rng.uniform(*flex), rng.uniform(*side), rng.uniform(*turn))
    return {j: tuple(t / 2.0 for t in total) for j in ("neck01", "head")}


def _relaxed_arm(rng: np.random.Generator, rig: _Rig, abduct: tuple[float, float] = (3, 15),
                 swing: tuple[float, float] = (-12, 20),
                 flex: tuple[float, float] = (15, 35)) -> _Aim:
    """An arm hanging loosely, LEFT side (mirror for the right); ``abduct`` is added to the
    body's own clearance (:attr:`_Rig.arm_clearance_deg`)."""
    return _Aim(swing_direction(rig.arm_clearance_deg + rng.uniform(*abduct),
                                rng.uniform(*swing)), rng.uniform(*flex))


def _mirror_goal(goal: _Goal) -> _Goal:
    """The same goal for the other side (positions and directions reflected in x)."""
    if isinstance(goal, _Aim):
        bend = None if goal.bend is None else _mirror_vec(goal.bend)
        return _Aim(_mirror_vec(goal.direction), goal.flex_deg, bend, goal.frame)
    target = goal.target
    if not callable(target):
        return _Reach(_mirror_vec(target), _mirror_vec(goal.pole))

    def mirrored(posed: _Posed) -> np.ndarray:
        return _mirror_vec(target(posed.mirrored()))

    return _Reach(mirrored, _mirror_vec(goal.pole))


def _both(goal_l: _Goal, name: str) -> dict[str, _Goal]:
    """A left goal and its mirror image on the right."""
    return {f"{name}_l": goal_l, f"{name}_r": _mirror_goal(goal_l)}


def _ankle_on_floor(rig: _Rig, x: float, y: float, floor_z: float,
                    pitch_deg: float = 0.0) -> np.ndarray:
    """(3,) ankle position for a foot whose sole touches ``floor_z`` (heading frame).

    ``pitch_deg`` > 0 lifts the heel (the foot pivots about its ball), < 0 lifts the toes
    (it pivots about the heel).
    """
    p = math.radians(pitch_deg)
    lever = rig.ball_offset if p > 0 else rig.heel_offset
    z = floor_z + rig.ankle_height * math.cos(p) + lever * math.sin(abs(p))
    return np.array([x, y, z])


def _stance(rng: np.random.Generator, rig: _Rig, width: tuple[float, float] = (-0.01, 0.05),
            step: tuple[float, float] = (-0.05, 0.05), drop: tuple[float, float] = (0.0, 0.01),
            toe_out: tuple[float, float] = (-3, 8)) -> tuple[dict[str, _Goal], float]:
    """Both feet flat on the floor, each placed independently (metres, relative to where
    the zero pose has them); ``drop`` lowers the pelvis and bends the knees.

    Returns the leg goals and the floor height (heading frame).
    """
    floor = rig.floor_z + rng.uniform(*drop)
    goals: dict[str, _Goal] = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        a = rig.head("foot.L")
        x = sign * (a[0] + rng.uniform(*width))
        target = _ankle_on_floor(rig, x, a[1] + rng.uniform(*step), floor)
        out = math.radians(rng.uniform(*toe_out))
        goals[f"leg_{side}"] = _Reach(target, np.array([sign * math.sin(out), -1.0, 0.0]))
    return goals, floor


def _chest_level(rig: _Rig, below_shoulder: float) -> float:
    return float(rig.head("upperarm01.L")[2] - below_shoulder)


def _hand_on_hip(rng: np.random.Generator, rig: _Rig) -> tuple[_Reach, np.ndarray]:
    """LEFT wrist on the side of the waist, elbow out and back; the hand pointing forward
    and down along the hip."""
    z = float(rig.head("spine04")[2] + rng.uniform(-0.05, 0.03))
    gap = rng.uniform(0.035, 0.05)
    fwd = rng.uniform(-0.02, 0.02)

    def target(posed: _Posed) -> np.ndarray:
        return posed.surface("torso", "spine05", z, _X, side=1.0) + np.array([gap, fwd, 0.0])

    pole = np.array([1.0, rng.uniform(0.2, 0.7), rng.uniform(-0.3, 0.1)])
    hand = np.array([rng.uniform(0.1, 0.3), -1.0, -rng.uniform(0.3, 0.8)])
    return _Reach(target, pole), hand


# ------------------------------------------------------------------ the families
def _standing(rng: np.random.Generator, rig: _Rig) -> _Draft:
    legs, _ = _stance(rng, rig)
    arm_l = _relaxed_arm(rng, rig)
    arm_r = _mirror_goal(_relaxed_arm(rng, rig))
    return _Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                  goals={**legs, "arm_l": arm_l, "arm_r": arm_r}, mirror=rng.random() < 0.5)


def _arms_at_sides(rng: np.random.Generator, rig: _Rig) -> _Draft:
    legs, _ = _stance(rng, rig, width=(-0.04, 0.0), step=(-0.02, 0.02), toe_out=(0, 8))
    goals: dict[str, _Goal] = dict(legs)
    for side in _SIDES:
        arm = _relaxed_arm(rng, rig, abduct=(2, 6), swing=(-5, 5), flex=(15, 22))
        goals[f"arm_{side}"] = arm if side == "l" else _mirror_goal(arm)
    return _Draft(heading_deg=rng.uniform(-5, 5),
                  local_deg={**_spine(rng, (-2, 2), (-1, 1), (-2, 2)),
                             **_neck(rng, (-4, 4), (-3, 3), (-6, 6))},
                  goals=goals)


def _contrapposto(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Weight on the left leg: the right hip drops, the right knee bends forward and in,
    the shoulders tilt back the other way."""
    tilt = rng.uniform(4, 9)
    floor = rig.floor_z + rng.uniform(0.0, 0.01)
    a = rig.head("foot.L")
    support = _Reach(_ankle_on_floor(rig, a[0] * rng.uniform(0.2, 0.6), a[1], floor),
                     np.array([0.1, -1.0, 0.0]))
    pitch = rng.uniform(0, 25)
    free = _Reach(_ankle_on_floor(rig, -a[0] * rng.uniform(0.9, 1.3),
                                  a[1] - rng.uniform(0.0, 0.12), floor, pitch),
                  np.array([0.3, -1.0, 0.0]))
    goals: dict[str, _Goal] = {"leg_l": support, "leg_r": free}
    goals["arm_l"] = (_hand_on_hip(rng, rig)[0] if rng.random() < 0.3 else _relaxed_arm(rng, rig))
    goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig))
    hands = {}
    if isinstance(goals["arm_l"], _Reach):
        hands["l"] = np.array([0.0, -1.0, -0.9])
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, -tilt, rng.uniform(-5, 5)),
                  local_deg={**_spine(rng, (-2, 4), (tilt + 2, 2 * tilt + 4), (-6, 6)),
                             **_neck(rng, side=(-10, 4))},
                  goals=goals, feet={"r": _Foot("flat", pitch)}, hands=hands,
                  mirror=rng.random() < 0.5)


def _walking(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Mid-stride, left foot in front (heel strike), right foot pushing off; arms swing
    against the legs."""
    leg = rig.limbs["leg_l"]
    stride = rng.uniform(0.45, 0.75) * (leg.l1 + leg.l2)
    front_y, back_y = -stride * rng.uniform(0.45, 0.55), stride * 0.5
    heel, toe = -rng.uniform(0, 15), rng.uniform(10, 35)
    hip = rig.head("upperleg01.L")
    reach = math.sqrt(leg.l1**2 + leg.l2**2 + 2 * leg.l1 * leg.l2 * math.cos(leg.theta_min))
    floor = hip[2] - math.sqrt(max(reach**2 - front_y**2, 0.0)) * rng.uniform(0.97, 1.0) \
        - rig.ankle_height
    a = rig.head("foot.L")
    goals: dict[str, _Goal] = {
        "leg_l": _Reach(_ankle_on_floor(rig, a[0], front_y, floor, heel), np.array([0, -1, 0.])),
        "leg_r": _Reach(_ankle_on_floor(rig, -a[0], back_y, floor, toe), np.array([0, -1, 0.])),
    }
    swing = rng.uniform(10, 30)
    goals["arm_l"] = _relaxed_arm(rng, rig, abduct=(2, 10), swing=(-swing - 5, -swing + 5),
                                  flex=(15, 35))
    goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig, abduct=(2, 10),
                                               swing=(swing, swing + 15), flex=(25, 60)))
    twist = rng.uniform(3, 10)
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, 0.0, -twist),
                  local_deg={**_spine(rng, (0, 6), (-2, 2), (twist, 2 * twist)), **_neck(rng)},
                  goals=goals, feet={"l": _Foot("flat", heel), "r": _Foot("flat", toe)},
                  mirror=rng.random() < 0.5)


def _akimbo(rng: np.random.Generator, rig: _Rig) -> _Draft:
    legs, _ = _stance(rng, rig, width=(0.02, 0.12))
    goals: dict[str, _Goal] = dict(legs)
    hands = {}
    for side in _SIDES:
        reach, hand = _hand_on_hip(rng, rig)
        goals[f"arm_{side}"] = reach if side == "l" else _mirror_goal(reach)
        hands[side] = hand if side == "l" else _mirror_vec(hand)
    return _Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                  goals=goals, hands=hands, mirror=rng.random() < 0.5)


def _arms_crossed(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Forearms folded across the chest at elbow height, the left one in front of the
    right; upper arms hanging close to the body."""
    legs, _ = _stance(rng, rig)
    arm = rig.limbs["arm_l"]
    z = _chest_level(rig, arm.l1 * rng.uniform(0.7, 0.85))
    dz = rng.uniform(0.015, 0.03)  # the front forearm rides higher than the back one
    back_gap = rng.uniform(0.05, 0.07)
    front_gap = back_gap + rng.uniform(0.065, 0.085)
    cross_f, cross_b = rng.uniform(-0.02, 0.04), rng.uniform(-0.04, 0.0)
    out = rng.uniform(1.0, 1.6)  # how far the elbows stick out

    def chest(posed: _Posed, x: float, zz: float, gap: float) -> np.ndarray:
        front = posed.surface("torso", "spine02", zz, _FORWARD)
        return np.array([x, front[1] - gap, front[2]])

    front = _Reach(lambda posed: chest(posed, -cross_f, z + dz, front_gap),
                   np.array([out, -0.2, -1.0]))
    back = _Reach(lambda posed: chest(posed, cross_b, z - dz, back_gap),
                  np.array([-out, 0.3, -1.0]))
    hands = {"l": np.array([-1.0, -0.6, 0.8]), "r": np.array([1.0, -0.2, -0.3])}
    return _Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                  goals={**legs, "arm_l": front, "arm_r": back}, hands=hands,
                  mirror=rng.random() < 0.5)


def _arms_raised(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Both arms up and out (a cheer, a T, a wave), or one raised and one relaxed."""
    legs, _ = _stance(rng, rig)
    style = rng.choice(["both", "both", "wave"])
    if style == "both":
        arm = _Aim(arm_direction(rng.uniform(95, 150), rng.uniform(-10, 50)),
                   rng.uniform(15, 40))
        arm_l: _Goal = arm
        arm_r = _mirror_goal(_Aim(arm_direction(float(np.clip(
            rng.normal(math.degrees(math.acos(-arm.direction[2])), 8), 90, 155)),
            rng.uniform(-10, 50)), rng.uniform(15, 40)))
    else:
        arm_l = _Aim(arm_direction(rng.uniform(85, 120), rng.uniform(0, 40)),
                     rng.uniform(70, 110), bend=_UP)
        arm_r = _mirror_goal(_relaxed_arm(rng, rig))
    return _Draft(heading_deg=rng.uniform(-10, 10),
                  local_deg={**_spine(rng, (-6, 3)), **_neck(rng, (-15, 5))},
                  goals={**legs, "arm_l": arm_l, "arm_r": arm_r}, mirror=rng.random() < 0.5)


def _lunge(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Left foot far forward with the knee over it, right leg stretched back on its toes."""
    leg = rig.limbs["leg_l"]
    hip = rig.head("upperleg01.L")
    a = rig.head("foot.L")
    floor = hip[2] - rig.ankle_height - leg.l2 * rng.uniform(1.1, 1.4)
    front_y = -leg.l1 * rng.uniform(0.9, 1.2)
    toe = rng.uniform(35, 60)
    back_ankle_z = _ankle_on_floor(rig, 0.0, 0.0, floor, toe)[2]
    reach = math.sqrt(leg.l1**2 + leg.l2**2 + 2 * leg.l1 * leg.l2 * math.cos(leg.theta_min))
    back_y = math.sqrt(max(reach**2 - (hip[2] - back_ankle_z) ** 2, 0.0)) * rng.uniform(0.7, 0.9)
    goals: dict[str, _Goal] = {
        "leg_l": _Reach(_ankle_on_floor(rig, a[0] + rng.uniform(0, 0.06), front_y, floor),
                        np.array([0.1, -1.0, 0.3])),
        "leg_r": _Reach(np.array([-a[0] - rng.uniform(0, 0.05), back_y, back_ankle_z]),
                        np.array([0.0, -1.0, -0.5])),
    }
    arms = rng.choice(["hips", "up", "relaxed", "forward"])
    hands = {}
    if arms == "hips":
        for side in _SIDES:
            reach_goal, hand = _hand_on_hip(rng, rig)
            goals[f"arm_{side}"] = reach_goal if side == "l" else _mirror_goal(reach_goal)
            hands[side] = hand if side == "l" else _mirror_vec(hand)
    elif arms == "up":
        goals.update(_both(_Aim(arm_direction(rng.uniform(150, 175), rng.uniform(40, 90)),
                                rng.uniform(15, 30)), "arm"))
    elif arms == "forward":
        goals.update(_both(_Aim(arm_direction(rng.uniform(70, 95), rng.uniform(60, 90)),
                                rng.uniform(15, 30)), "arm"))
    else:
        goals["arm_l"] = _relaxed_arm(rng, rig)
        goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig))
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(0, 12), 0.0, 0.0),
                  local_deg={**_spine(rng, (-10, 3)), **_neck(rng, (-15, 5))},
                  goals=goals, feet={"l": _Foot(), "r": _Foot("flat", toe)}, hands=hands,
                  mirror=rng.random() < 0.5)


def _deep_squat(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Hips near the heels, knees forward and out, torso leaning forward over the feet."""
    leg = rig.limbs["leg_l"]
    hip = rig.head("upperleg01.L")
    a = rig.head("foot.L")
    floor = hip[2] - rig.ankle_height - (leg.l1 + leg.l2) * rng.uniform(0.32, 0.5)
    heel = rng.choice([0.0, rng.uniform(10, 25)])
    goals: dict[str, _Goal] = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        x = sign * (a[0] + rng.uniform(0.03, 0.14))
        target = _ankle_on_floor(rig, x, rng.uniform(-0.12, -0.02), floor, heel)
        goals[f"leg_{side}"] = _Reach(target, np.array([sign * rng.uniform(0.3, 0.8), -1, 0]))
    arms = rng.choice(["forward", "clasped", "knees"])
    hands = {}
    if arms == "forward":
        goals.update(_both(_Aim(arm_direction(rng.uniform(60, 95), rng.uniform(60, 90)),
                                rng.uniform(15, 35), frame="heading"), "arm"))
    elif arms == "clasped":
        def clasp(posed: _Posed) -> np.ndarray:
            knees = 0.5 * (posed.joint("lowerleg01.L") + posed.joint("lowerleg01.R"))
            return np.array([0.09, knees[1] - 0.08, knees[2] + 0.05])
        goals.update(_both(_Reach(clasp, np.array([1.0, 0.0, -0.5])), "arm"))
        hands = {"l": np.array([-0.2, -1.0, 0.3]), "r": np.array([0.2, -1.0, 0.3])}
    else:
        def on_knee(posed: _Posed) -> np.ndarray:
            return posed.surface("upper_leg_l", "upperleg01.L", rig.head("lowerleg01.L")[2]
                                 + 0.06, _FORWARD) + np.array([0.0, 0.0, 0.04])
        goals.update(_both(_Reach(on_knee, np.array([1.0, 0.5, 0.0])), "arm"))
        hands = {"l": np.array([0.0, -1.0, -0.5]), "r": np.array([0.0, -1.0, -0.5])}
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(8, 28), 0.0, 0.0),
                  local_deg={**_spine(rng, (-5, 10)), **_neck(rng, (-35, -10))},
                  goals=goals, feet={"l": _Foot("flat", heel), "r": _Foot("flat", heel)},
                  hands=hands, mirror=rng.random() < 0.5)


def _kick(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """On the right leg, the left leg kicking high in front (chambered or extended) or to
    the side (torso leaning away); fists up in guard or arms out for balance."""
    a = rig.head("foot.L")
    floor = rig.floor_z + rng.uniform(0.0, 0.04)
    goals: dict[str, _Goal] = {
        "leg_r": _Reach(_ankle_on_floor(rig, -rng.uniform(0.0, 0.05), a[1], floor),
                        np.array([-0.2, -1.0, 0.0])),
    }
    style = rng.choice(["front", "front", "side"])
    if style == "front":
        tilt = (-rng.uniform(5, 15), 0.0, 0.0)
        goals["leg_l"] = _Aim(leg_direction(rng.uniform(60, 95), rng.uniform(0, 15)),
                              rng.choice([rng.uniform(10, 30), rng.uniform(70, 110)]),
                              frame="heading")
    else:
        tilt = (0.0, -rng.uniform(15, 30), 0.0)
        goals["leg_l"] = _Aim(leg_direction(rng.uniform(0, 25), rng.uniform(50, 70)),
                              rng.uniform(10, 40), frame="heading")
    if rng.random() < 0.6:
        guard = _Aim(arm_direction(rng.uniform(25, 50), rng.uniform(50, 85)),
                     rng.uniform(110, 135), bend=_UP)
        goals.update(_both(guard, "arm"))
    else:
        goals.update(_both(_Aim(arm_direction(rng.uniform(60, 95), rng.uniform(-10, 30)),
                                rng.uniform(15, 35)), "arm"))
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=tilt,
                  local_deg={**_spine(rng, (-5, 10)), **_neck(rng)}, goals=goals,
                  feet={"l": _Foot("relative", rng.uniform(15, 40))},
                  mirror=rng.random() < 0.5)


def _sitting(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Seated on an (unseen) chair: thighs about horizontal, shins about vertical, hands
    on the thighs or in the lap."""
    leg = rig.limbs["leg_l"]
    hip = rig.head("upperleg01.L")
    a = rig.head("foot.L")
    floor = hip[2] - rig.ankle_height - leg.l2 * rng.uniform(0.95, 1.1)
    goals: dict[str, _Goal] = {}
    feet = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        y = -leg.l1 * rng.uniform(0.8, 1.25)
        x = sign * (a[0] + rng.uniform(-0.03, 0.12))
        pitch = rng.choice([0.0, rng.uniform(-10, 20)])
        goals[f"leg_{side}"] = _Reach(_ankle_on_floor(rig, x, y, floor, pitch),
                                      np.array([sign * 0.2, -1.0, 1.0]))
        feet[side] = _Foot("flat", pitch)
    hands = {}
    style = rng.choice(["thighs", "knees", "lap"])
    if style in ("thighs", "knees"):
        along = rng.uniform(0.05, 0.12) if style == "knees" else rng.uniform(0.14, 0.22)

        def on_thigh(posed: _Posed, along: float = along) -> np.ndarray:
            z = rig.head("lowerleg01.L")[2] + along
            return posed.surface("upper_leg_l", "upperleg01.L", z, _FORWARD) + \
                np.array([0.0, 0.0, 0.055])
        goals.update(_both(_Reach(on_thigh, np.array([1.0, 0.7, 0.0])), "arm"))
        hands = {"l": np.array([0.0, -1.0, -0.1]), "r": np.array([0.0, -1.0, -0.1])}
    else:  # hands resting side by side in the lap, near the hips
        inward = rng.uniform(0.2, 0.6)

        def lap(posed: _Posed) -> np.ndarray:
            hip = posed.joint("upperleg01.L")
            return hip + np.array([-0.01, -0.14, 0.12])
        goals.update(_both(_Reach(lap, np.array([1.0, 0.5, -0.3])), "arm"))
        hands = {"l": np.array([-inward, -1.0, -0.1]), "r": np.array([inward, -1.0, -0.1])}
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(-12, 8), 0.0, 0.0),
                  local_deg={**_spine(rng, (0, 12)), **_neck(rng)}, goals=goals, feet=feet,
                  hands=hands, mirror=rng.random() < 0.5)


def _bending(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Bent forward at the hips, legs nearly straight; arms hanging to the floor or hands
    on the knees."""
    legs, _ = _stance(rng, rig, width=(0.0, 0.1), step=(0.0, 0.08), drop=(0.0, 0.05))
    pitch = rng.uniform(45, 90)
    goals: dict[str, _Goal] = dict(legs)
    hands = {}
    if rng.random() < 0.6:
        goals.update(_both(_Aim(_unit(np.array([rng.uniform(0.0, 0.3), rng.uniform(-0.3, 0.1),
                                                -1.0])), rng.uniform(15, 30),
                                frame="heading"), "arm"))
    else:
        def on_knee(posed: _Posed) -> np.ndarray:
            return posed.surface("upper_leg_l", "upperleg01.L", rig.head("lowerleg01.L")[2]
                                 + 0.08, _FORWARD) + np.array([0.0, -0.04, 0.0])
        goals.update(_both(_Reach(on_knee, np.array([1.0, 0.0, 0.5])), "arm"))
        hands = {"l": np.array([0.0, -0.3, -1.0]), "r": np.array([0.0, -0.3, -1.0])}
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(pitch, 0.0, 0.0),
                  local_deg={**_spine(rng, (0, 25)), **_neck(rng, (-40, 0))},
                  goals=goals, hands=hands, mirror=rng.random() < 0.5)


def _twisting(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Torso turned hard to the left over planted feet, arms out or swung across."""
    legs, _ = _stance(rng, rig, width=(0.03, 0.12), step=(-0.06, 0.06), drop=(0.0, 0.03))
    twist = rng.uniform(55, 100)
    hips = rng.uniform(5, 20)
    goals: dict[str, _Goal] = dict(legs)
    if rng.random() < 0.5:
        goals.update(_both(_Aim(arm_direction(rng.uniform(70, 100), rng.uniform(-20, 20)),
                                rng.uniform(15, 40)), "arm"))
    else:  # swung to the left: left arm out behind, right arm across the chest
        goals["arm_l"] = _Aim(arm_direction(rng.uniform(60, 95), rng.uniform(-40, 0)),
                              rng.uniform(15, 40))
        goals["arm_r"] = _mirror_goal(_Aim(arm_direction(rng.uniform(70, 95), rng.uniform(
            110, 130)), rng.uniform(15, 40)))
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, 0.0, hips),
                  local_deg={**_spine(rng, (-3, 8), (-5, 5), (twist - hips, twist - hips)),
                             **_neck(rng, turn=(0, 40))},
                  goals=goals, mirror=rng.random() < 0.5)


def _arms_overhead(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """Hands above the head (stretching up, or meeting over it) or clasped behind it."""
    legs, _ = _stance(rng, rig)
    style = rng.choice(["straight", "over", "behind"])
    hands = {}
    if style == "straight":
        goals = _both(_Aim(arm_direction(rng.uniform(160, 178), rng.uniform(-30, 60)),
                           rng.uniform(15, 30)), "arm")
        hands = {"l": _UP, "r": _UP}
    elif style == "over":
        above = rng.uniform(0.08, 0.25)
        x = rng.uniform(0.03, 0.12)
        top = float(rig.vertices[rig.labels == part_index("head"), 2].max())

        def over(posed: _Posed) -> np.ndarray:
            head = posed.joint("head")
            return np.array([x, head[1], top + above - rig.head("head")[2] + head[2]])
        goals = _both(_Reach(over, np.array([1.0, rng.uniform(-0.3, 0.3), 0.0])), "arm")
        hands = {"l": np.array([-0.5, 0.0, 1.0]), "r": np.array([0.5, 0.0, 1.0])}
    else:
        def behind(posed: _Posed) -> np.ndarray:
            back = posed.surface("head", "head", rig.head("head")[2] + 0.08, _BACK)
            return back + np.array([0.06, 0.05, -0.02])
        goals = _both(_Reach(behind, np.array([1.0, -0.4, 0.2])), "arm")
        hands = {"l": np.array([-1.0, 0.0, 0.4]), "r": np.array([1.0, 0.0, 0.4])}
    return _Draft(heading_deg=rng.uniform(-10, 10),
                  local_deg={**_spine(rng, (-8, 3)), **_neck(rng, (-20, 10))},
                  goals={**legs, **goals}, hands=hands, mirror=rng.random() < 0.5)


def _dance(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """An asymmetric dance pose: standing on the right leg with the left one in passé,
    lifted behind or pointed to the side; arms at different heights; torso bent sideways."""
    a = rig.head("foot.L")
    floor = rig.floor_z + rng.uniform(0.0, 0.03)
    goals: dict[str, _Goal] = {
        "leg_r": _Reach(_ankle_on_floor(rig, -rng.uniform(0.0, 0.06), a[1], floor),
                        np.array([-0.3, -1.0, 0.0])),
    }
    leg = rng.choice(["passe", "behind", "side"])
    if leg == "passe":
        goals["leg_l"] = _Aim(leg_direction(rng.uniform(55, 85), rng.uniform(35, 60)),
                              rng.uniform(110, 135), frame="heading")
        foot = _Foot("relative", rng.uniform(20, 40))
    elif leg == "behind":
        goals["leg_l"] = _Aim(leg_direction(-rng.uniform(20, 35), rng.uniform(0, 15)),
                              rng.uniform(60, 100), frame="heading")
        foot = _Foot("relative", rng.uniform(20, 40))
    else:
        goals["leg_l"] = _Aim(leg_direction(rng.uniform(-5, 10), rng.uniform(25, 45)),
                              rng.uniform(5, 15), frame="heading")
        foot = _Foot("relative", rng.uniform(25, 45))
    arm_choices = (
        lambda: _Aim(arm_direction(rng.uniform(130, 170), rng.uniform(-20, 60)),
                     rng.uniform(15, 40)),
        lambda: _Aim(arm_direction(rng.uniform(80, 105), rng.uniform(-30, 50)),
                     rng.uniform(15, 40)),
        lambda: _Aim(arm_direction(rng.uniform(70, 100), rng.uniform(0, 40)),
                     rng.uniform(70, 110), bend=_UP),
        lambda: _Aim(arm_direction(rng.uniform(60, 90), rng.uniform(70, 90)),
                     rng.uniform(40, 90)),
    )
    first, second = rng.choice(len(arm_choices), size=2, replace=False)
    goals["arm_l"] = arm_choices[first]()
    goals["arm_r"] = _mirror_goal(arm_choices[second]())
    return _Draft(heading_deg=rng.uniform(-15, 15), tilt_deg=(0.0, rng.uniform(-8, 4), 0.0),
                  local_deg={**_spine(rng, (-10, 10), (-25, 15), (-25, 25)),
                             **_neck(rng, (-20, 15), (-15, 15), (-30, 30))},
                  goals=goals, feet={"l": foot}, mirror=rng.random() < 0.5)


def _jumping(rng: np.random.Generator, rig: _Rig) -> _Draft:
    """In the air: a star jump, a tuck or a split leap; toes pointed."""
    style = rng.choice(["star", "tuck", "split"])
    goals: dict[str, _Goal]
    if style == "star":
        goals = _both(_Aim(leg_direction(rng.uniform(-5, 10), rng.uniform(15, 30)),
                           rng.uniform(10, 25), frame="heading"), "leg")
        goals.update(_both(_Aim(arm_direction(rng.uniform(125, 165), rng.uniform(-10, 20)),
                                rng.uniform(15, 30)), "arm"))
    elif style == "tuck":
        goals = _both(_Aim(leg_direction(rng.uniform(50, 95), rng.uniform(5, 20)),
                           rng.uniform(70, 120), frame="heading"), "leg")
        goals.update(_both(_Aim(arm_direction(rng.uniform(60, 150), rng.uniform(40, 90)),
                                rng.uniform(15, 50)), "arm"))
    else:
        goals = {"leg_l": _Aim(leg_direction(rng.uniform(40, 70), rng.uniform(0, 10)),
                               rng.uniform(10, 40), frame="heading"),
                 "leg_r": _mirror_goal(_Aim(leg_direction(-rng.uniform(20, 35),
                                                          rng.uniform(0, 10)),
                                            rng.uniform(20, 70), frame="heading"))}
        goals["arm_l"] = _Aim(arm_direction(rng.uniform(90, 140), rng.uniform(-20, 30)),
                              rng.uniform(15, 35))
        goals["arm_r"] = _mirror_goal(_Aim(arm_direction(rng.uniform(90, 150),
                                                         rng.uniform(20, 90)),
                                           rng.uniform(15, 35)))
    point = _Foot("relative", rng.uniform(20, 40))
    return _Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(-5, 10), 0.0, 0.0),
                  local_deg={**_spine(rng, (-10, 10)), **_neck(rng, (-20, 10))},
                  goals=goals, feet={"l": point, "r": point}, lift_m=rng.uniform(0.1, 0.35),
                  mirror=rng.random() < 0.5)


_RECIPES: dict[str, Callable[[np.random.Generator, _Rig], _Draft]] = {
    "standing": _standing, "contrapposto": _contrapposto, "walking": _walking,
    "arms_at_sides": _arms_at_sides, "akimbo": _akimbo, "arms_crossed": _arms_crossed,
    "arms_raised": _arms_raised, "lunge": _lunge, "deep_squat": _deep_squat, "kick": _kick,
    "sitting": _sitting, "bending": _bending, "twisting": _twisting,
    "arms_overhead": _arms_overhead, "dance": _dance, "jumping": _jumping,
}
assert tuple(_RECIPES) == ALL_FAMILIES


# ------------------------------------------------------------------ draft -> parameters
def _mirror_pose(joint_names: Sequence[str], body_pose: np.ndarray, root: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Left-right mirror of axis-angle parameters: swap sides, keep x, negate y and z."""
    flip = np.array([1.0, -1.0, -1.0])
    index = {n: i for i, n in enumerate(joint_names)}
    swap = [index[n.replace(".L", ".R")] if n.endswith(".L") else
            index[n.replace(".R", ".L")] if n.endswith(".R") else i
            for i, n in enumerate(joint_names)]
    return body_pose[swap] * flip, root * flip


def _draft_to_rotvecs(body: BodyModel, rig: _Rig, draft: _Draft
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) body_pose and (3,) global_orient axis-angles (radians), not yet clamped."""
    root, local = _solve_draft(rig, draft)
    pose = np.zeros((body.num_joints, 3))
    for i, joint in enumerate(body.joint_names):
        if joint in local:
            pose[i] = Rotation.from_matrix(local[joint]).as_rotvec()
    orient = Rotation.from_matrix(root).as_rotvec()
    if draft.mirror:
        pose, orient = _mirror_pose(body.joint_names, pose, orient)
    return pose, orient


def _clamp_rotvecs(body: BodyModel, pose: np.ndarray, orient: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """Clamp into the body's bounds; also return the largest change (degrees)."""
    lower, upper = (b.detach().double().cpu().numpy() for b in body.bounds())
    s = body.param_slices()
    lo_p = lower[s["body_pose"]].reshape(-1, 3)
    hi_p = upper[s["body_pose"]].reshape(-1, 3)
    clamped = np.clip(pose, lo_p, hi_p)
    orient_c = np.clip(orient, lower[s["global_orient"]], upper[s["global_orient"]])
    before = Rotation.from_rotvec(np.concatenate([pose, orient[None]]))
    after = Rotation.from_rotvec(np.concatenate([clamped, orient_c[None]]))
    change = float(np.degrees((before.inv() * after).magnitude()).max())
    return clamped, orient_c, change


def _shape_tensor(body: BodyModel, shape) -> torch.Tensor:
    if shape is None:
        return body.default_shape.detach().clone()
    t = torch.as_tensor(np.asarray(shape, dtype=np.float64), dtype=body.dtype,
                        device=body.device).reshape(-1)
    if t.shape != (body.num_shape,):
        raise ValueError(f"shape must be ({body.num_shape},), got {tuple(t.shape)}")
    return t


_RIG_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_RIG_CACHE_SIZE = 8


def _rig_for(body: BodyModel, shape: torch.Tensor) -> _Rig:
    per_body = _RIG_CACHE.setdefault(body, {})
    key = tuple(np.round(shape.detach().cpu().double().numpy(), 9).tolist())
    if key not in per_body:
        if len(per_body) >= _RIG_CACHE_SIZE:
            per_body.pop(next(iter(per_body)))
        per_body[key] = _build_rig(body, shape)
    return per_body[key]


def sample_pose(body: BodyModel, family: str, rng: np.random.Generator, *,
                shape: np.ndarray | torch.Tensor | None = None,
                tol_m: float = DEFAULT_TOLERANCE_M, max_attempts: int = MAX_ATTEMPTS,
                check_intersections: bool = True) -> PoseSample:
    """Draw one valid pose of ``family``.

    Drafts are drawn from ``rng`` until one stays within the range of motion (see
    :data:`MAX_CLAMP_DEG`), above the floor and, with ``check_intersections``, free of
    self-intersection deeper than ``tol_m``.

    Args:
        body: an anny :class:`BodyModel` (the recipes measure its skeleton).
        family: one of :data:`ALL_FAMILIES`.
        shape: (S,) phenotype the pose is fitted and checked for (default: the body's
            default shape). Ground contact and intersections depend on it.

    Raises:
        ValueError: unknown family.
        RuntimeError: no valid draft in ``max_attempts``.
    """
    if family not in _RECIPES:
        raise ValueError(f"unknown pose family {family!r}; expected one of {ALL_FAMILIES}")
    shape_t = _shape_tensor(body, shape)
    rig = _rig_for(body, shape_t)
    reasons: list[str] = []
    for _ in range(max_attempts):
        draft = _RECIPES[family](rng, rig)
        pose, orient = _draft_to_rotvecs(body, rig, draft)
        pose, orient, change = _clamp_rotvecs(body, pose, orient)
        if change > MAX_CLAMP_DEG:
            reasons.append(f"range of motion ({change:.0f} deg)")
            continue
        params = BodyParams(
            shape=shape_t[None].clone(),
            global_orient=torch.as_tensor(orient[None], dtype=body.dtype, device=body.device),
            body_pose=torch.as_tensor(pose[None], dtype=body.dtype, device=body.device),
            transl=torch.zeros(1, 3, dtype=body.dtype, device=body.device))
        with torch.no_grad():
            out = body(params)
        verts = out.vertices[0].double().cpu().numpy()
        feet = np.isin(rig.labels, [part_index("foot_l"), part_index("foot_r")])
        lift = rig.floor_z - float(verts[feet, 2].min()) + draft.lift_m
        if float(verts[:, 2].min()) + lift < rig.floor_z - FLOOR_TOLERANCE_M:
            reasons.append("below the floor")
            continue
        if check_intersections and _max_penetration(body, out, verts, tol_m) > tol_m:
            reasons.append("self-intersection")
            continue
        return PoseSample(family=family, body_pose=pose.astype(np.float32),
                          global_orient=orient.astype(np.float32),
                          transl=np.array([0.0, 0.0, lift], dtype=np.float32))
    summary = ", ".join(f"{r}: {reasons.count(r)}" for r in sorted(set(reasons)))
    raise RuntimeError(f"pose family {family!r} gave no valid pose in {max_attempts} "
                       f"attempts ({summary})")


def sample_split_pose(body: BodyModel, split: str, index: int, seed: int = 0, *,
                      shape: np.ndarray | torch.Tensor | None = None,
                      tol_m: float = DEFAULT_TOLERANCE_M) -> PoseSample:
    """Sample ``index`` of ``split``: family :func:`split_family`, drawn from
    :func:`split_kind_rng` ("pose", split, index, seed). Deterministic.

    ``shape`` (the subject's phenotype) takes part in the draw only through rejection
    and ground contact, so the same subject always gets the same pose.
    """
    rng = split_kind_rng(_STREAM_KIND, split, index, seed)
    return sample_pose(body, split_family(split, index), rng, shape=shape, tol_m=tol_m)


# ------------------------------------------------------------------ self-intersection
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


class _PartVolumes:
    """Each body part closed into a watertight mesh: its faces (a face belongs to the part
    of at least two of its vertices, else of its first) plus a fan from every boundary
    loop to the loop's centroid (extra vertices appended after the body's)."""

    def __init__(self, faces: np.ndarray, labels: np.ndarray):
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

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


def _volumes_for(body: BodyModel) -> _PartVolumes:
    if body not in _VOLUMES:
        _VOLUMES[body] = _PartVolumes(body.faces.cpu().numpy(), body.part_labels.cpu().numpy())
    return _VOLUMES[body]


def _test_sets(labels: np.ndarray, rest: np.ndarray, margins: Mapping[str, float]
               ) -> list[tuple[int, np.ndarray]]:
    """(part B, vertex indices to test inside B) for every part B."""
    from scipy.spatial import cKDTree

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
    import open3d as o3d

    volumes = _volumes_for(body)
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


def _max_penetration(body: BodyModel, out: BodyOutput, verts: np.ndarray,
                     tol: float | None = None) -> float:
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
    return _max_penetration(body, out, verts, tol=tol_m) > tol_m
