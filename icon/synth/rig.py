"""The rig of one body shape, and the inverse kinematics that pose it for the pose
families of :mod:`icon.synth.poses`.

A :class:`Rig` is the zero pose of one anny shape, measured once: bone heads, the surface
with its part labels, the floor under the feet and the foot's levers, the two-segment
limbs (arms, legs) with their hinge axes and flexion limits, and the least arm abduction
that keeps a hanging arm off the torso (measured with the part volumes of
:mod:`icon.synth.self_intersection`). :func:`rig_for` keeps the rigs of the last few shapes
of a body.

A recipe decides a :class:`Draft`: the root's heading and tilt, local joint angles and,
per limb, a goal: :class:`Aim` (the upper segment's direction and the hinge's flexion) or
:class:`Reach` (two-bone inverse kinematics of the end joint, wrist or ankle, to a target:
a point, or one measured on the partly posed body, :class:`Posed`), with the feet
(:class:`Foot`) and the hands' directions. :func:`draft_to_rotvecs` solves it (legs first,
so that arm targets may sit on the posed legs) into anny's axis-angle parameters, mirrored
left-right when the draft says so (:func:`mirror_pose`: keep the x component of every
axis-angle, negate y and z, swap the left and right joints); :func:`clamp_rotvecs` clamps
them into the body's range of motion.

Frames: the body frame (metres, Z up, the body faces -Y, the subject's left is +X); reach
targets and the draft's vectors are in the heading frame (the body frame turned by the
draft's heading), an aim's direction in its limb's parent frame or the heading frame.
Recipes are written for the LEFT side (:func:`arm_direction`, :func:`swing_direction`,
:func:`leg_direction`) and mirrored.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from icon.body.model import BodyModel
from icon.body.parts import part_index
from icon.synth.self_intersection import ADJACENT_MARGIN_M, part_volumes

# ------------------------------------------------------------------ rotation helpers
_X, _Y, _Z = np.eye(3)
#: body-frame directions (the body faces -Y, the subject's left is +X)
LEFT, FORWARD, BACK, UP, DOWN = _X, -_Y, _Y, _Z, -_Z


def _rotvec_deg(x: float, y: float, z: float) -> np.ndarray:
    """(3, 3) rotation of the axis-angle (x, y, z) given in degrees."""
    return Rotation.from_rotvec(np.radians([x, y, z])).as_matrix()


def _axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    return Rotation.from_rotvec(unit(axis) * angle_rad).as_matrix()


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to length 1, float64 (a zero vector stays zero)."""
    v = np.asarray(v, dtype=np.float64)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking unit direction ``a`` to unit direction ``b``."""
    a, b = unit(a), unit(b)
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


def mirror_vec(v: np.ndarray) -> np.ndarray:
    """Reflect a position or direction through the body's sagittal plane (x -> -x)."""
    return np.array([-v[0], v[1], v[2]])


# ------------------------------------------------------------------ the rig of one shape
SIDES = ("l", "r")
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
class Rig:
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


def _build_rig(body: BodyModel, shape: torch.Tensor) -> Rig:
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
                bend, fallback = FORWARD, UP
            else:
                upper, lower, end, tip, parent = ("upperleg01", "lowerleg01", "foot",
                                                  "toe3-1", "pelvis")
                bend, fallback = BACK, DOWN
            p_u, p_l, p_e = h[upper + suffix], h[lower + suffix], h[end + suffix]
            u0, f0 = unit(p_l - p_u), unit(p_e - p_l)
            a0 = unit(np.cross(u0, _perp(bend, u0)))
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
                tip0=unit(h[tip + suffix] - p_e), bend_default=bend,
                bend_fallback=fallback)
    return Rig(names=names, parents=parents, heads=heads, vertices=verts, labels=labels,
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
    (those farther from it than the upper arm's
    :data:`~icon.synth.self_intersection.ADJACENT_MARGIN_M`). Heavy bodies need their arms
    held away from the body; recipes add their own abduction on top.
    """
    import open3d as o3d  # lazy: 0.6 s to import; of the rig, only this test casts rays

    volumes = part_volumes(body)
    labels = volumes.labels
    shoulder, elbow = heads["upperarm01.L"], heads["lowerarm01.L"]
    arm = (labels == part_index("upper_arm_l")) | (
        (labels == part_index("lower_arm_l"))
        & (np.linalg.norm(verts - elbow, axis=1) < _CLEARANCE_FOREARM_M))
    torso = labels == part_index("torso")
    far, _ = cKDTree(verts[torso]).query(verts[arm])
    points = verts[arm][far > ADJACENT_MARGIN_M["upper_arm_l"]] - shoulder
    u0 = unit(elbow - shoulder)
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
def _forward_kinematics(rig: Rig, root: np.ndarray, local: Mapping[str, np.ndarray]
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
class Aim:
    """Point the upper segment along ``direction`` and flex the hinge by ``flex_deg``
    towards ``bend`` (both in ``frame``: "parent" = the limb's parent bone, "heading" = the
    body's heading frame)."""

    direction: np.ndarray
    flex_deg: float
    bend: np.ndarray | None = None
    frame: str = "parent"


@dataclasses.dataclass
class Reach:
    """Put the end joint (wrist, ankle) at ``target`` (heading frame, metres; or a function
    of the partly posed body) with the middle joint (elbow, knee) towards ``pole``."""

    target: np.ndarray | Callable[[Posed], np.ndarray]
    pole: np.ndarray


Goal = Aim | Reach


@dataclasses.dataclass
class Foot:
    """Foot placement: "flat" keeps the sole horizontal (then pitched by ``pitch_deg``,
    positive lifting the heel); "relative" sets ``pitch_deg`` relative to the shin
    (positive points the toes)."""

    mode: str = "flat"
    pitch_deg: float = 0.0


@dataclasses.dataclass
class Draft:
    """What a recipe decides. Angles in degrees; vectors in the heading frame."""

    heading_deg: float = 0.0
    tilt_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # root rotvec after heading
    local_deg: dict[str, tuple[float, float, float]] = dataclasses.field(default_factory=dict)
    goals: dict[str, Goal] = dataclasses.field(default_factory=dict)  # "arm_l", "leg_r"...
    feet: dict[str, Foot] = dataclasses.field(default_factory=dict)
    hands: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # hand directions
    lift_m: float = 0.0
    mirror: bool = False


class Posed:
    """The body part-way through posing: what reach targets are measured on."""

    def __init__(self, rig: Rig, heading: np.ndarray, rot: np.ndarray, pos: np.ndarray):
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

    def mirrored(self) -> Posed:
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


class _MirroredPosed(Posed):
    """A :class:`Posed` seen in a mirror (x -> -x, left <-> right)."""

    def __init__(self, posed: Posed):
        super().__init__(posed.rig, posed.heading, posed.rot, posed.pos)
        self._posed = posed

    def joint(self, bone: str) -> np.ndarray:
        return mirror_vec(self._posed.joint(_swap_side(bone)))

    def surface(self, part: str, bone: str, z: float, direction: np.ndarray,
                band: float = 0.02, side: float = 0.0) -> np.ndarray:
        return mirror_vec(self._posed.surface(_swap_side(part), _swap_side(bone), z,
                                              mirror_vec(direction), band, -side))

    def mirrored(self) -> Posed:
        return self._posed


def _solve_limb(limb: _Limb, goal: Goal, posed: Posed
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local rotations of the upper and lower joints, and the lower segment's world rotation."""
    rig, heading = posed.rig, posed.heading
    parent_rot = posed.rot[rig.index(limb.parent)]
    root = posed.pos[rig.index(limb.upper)]
    if isinstance(goal, Reach):
        target = goal.target(posed) if callable(goal.target) else goal.target
        target = heading @ np.asarray(target, dtype=np.float64)
        d_max = math.sqrt(limb.l1**2 + limb.l2**2
                          + 2 * limb.l1 * limb.l2 * math.cos(limb.theta_min))
        d_min = math.sqrt(limb.l1**2 + limb.l2**2
                          + 2 * limb.l1 * limb.l2 * math.cos(limb.theta_max))
        offset = target - root
        dist = float(np.clip(np.linalg.norm(offset), d_min, d_max))
        dt = unit(offset)
        cos_a = (limb.l1**2 + dist**2 - limb.l2**2) / (2 * limb.l1 * dist)
        sin_a = math.sqrt(max(0.0, 1.0 - cos_a**2))
        pole = _perp(heading @ goal.pole, dt)
        if np.linalg.norm(pole) < 1e-6:
            pole = _perp(parent_rot @ -limb.bend_default, dt)
        mid = root + limb.l1 * (cos_a * dt + sin_a * unit(pole))
        u = unit(mid - root)
        f = unit(root + dist * dt - mid)
        theta = math.atan2(float(np.linalg.norm(np.cross(u, f))), float(np.dot(u, f)))
        hinge = np.cross(u, f)
        if np.linalg.norm(hinge) < 1e-6:
            hinge = np.cross(u, _perp(parent_rot @ limb.bend_default, u))
    else:
        frame = parent_rot if goal.frame == "parent" else heading
        u = unit(frame @ goal.direction)
        bend = frame @ (limb.bend_default if goal.bend is None else goal.bend)
        if np.linalg.norm(_perp(unit(bend), u)) < 0.3:
            bend = frame @ limb.bend_fallback
        hinge = np.cross(u, _perp(bend, u))
        theta = math.radians(goal.flex_deg)
    theta = float(np.clip(theta, limb.theta_min, limb.theta_max))
    upper_world = _frame_map(limb.u0, limb.a0, u, unit(hinge))
    lower_local = _axis_angle(limb.a0, theta - limb.theta0)
    return parent_rot.T @ upper_world, lower_local, upper_world @ lower_local


def _foot_local(foot: Foot, shin_world: np.ndarray, knee_axis: np.ndarray) -> np.ndarray:
    """Local foot rotation. A flat foot points its toes where the knee bends (normal to
    the knee's hinge ``knee_axis``, world frame), whatever the shin's inclination."""
    if foot.mode == "relative":
        return _rotvec_deg(foot.pitch_deg, 0.0, 0.0)
    toes = np.cross(knee_axis, UP)
    if np.linalg.norm(toes) < 1e-6:
        toes = FORWARD.copy()
    yaw = math.atan2(toes[0], -toes[1])
    world = _rotvec_deg(0.0, 0.0, math.degrees(yaw)) @ _rotvec_deg(foot.pitch_deg, 0.0, 0.0)
    return shin_world.T @ world


def _solve_draft(rig: Rig, draft: Draft) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(3, 3) root rotation and the local rotation of every posed joint."""
    heading = _heading(draft.heading_deg)
    root = heading @ _rotvec_deg(*draft.tilt_deg)
    local = {j: _rotvec_deg(*v) for j, v in draft.local_deg.items()}
    for kind in ("leg", "arm"):  # arm targets may sit on the posed legs
        rot, pos = _forward_kinematics(rig, root, local)
        posed = Posed(rig, heading, rot, pos)
        for side in SIDES:
            name = f"{kind}_{side}"
            goal = draft.goals.get(name)
            if goal is None:
                continue
            limb = rig.limbs[name]
            upper, lower, lower_world = _solve_limb(limb, goal, posed)
            local[limb.upper], local[limb.lower] = upper, lower
            if kind == "leg":
                local[limb.end] = _foot_local(draft.feet.get(side, Foot()), lower_world,
                                              lower_world @ limb.a0)
            elif side in draft.hands:
                hand = lower_world.T @ (heading @ unit(draft.hands[side]))
                local[limb.end] = _min_rotation(limb.tip0, hand)
    return root, local


# ------------------------------------------------------------------ draft -> parameters
def mirror_pose(joint_names: Sequence[str], body_pose: np.ndarray, root: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Left-right mirror of axis-angle parameters: swap sides, keep x, negate y and z."""
    flip = np.array([1.0, -1.0, -1.0])
    index = {n: i for i, n in enumerate(joint_names)}
    swap = [index[n.replace(".L", ".R")] if n.endswith(".L") else
            index[n.replace(".R", ".L")] if n.endswith(".R") else i
            for i, n in enumerate(joint_names)]
    return body_pose[swap] * flip, root * flip


def draft_to_rotvecs(body: BodyModel, rig: Rig, draft: Draft
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) body_pose and (3,) global_orient axis-angles (radians), not yet clamped."""
    root, local = _solve_draft(rig, draft)
    pose = np.zeros((body.num_joints, 3))
    for i, joint in enumerate(body.joint_names):
        if joint in local:
            pose[i] = Rotation.from_matrix(local[joint]).as_rotvec()
    orient = Rotation.from_matrix(root).as_rotvec()
    if draft.mirror:
        pose, orient = mirror_pose(body.joint_names, pose, orient)
    return pose, orient


def clamp_rotvecs(body: BodyModel, pose: np.ndarray, orient: np.ndarray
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


# ------------------------------------------------------------------ the rigs of a body
_RIG_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_RIG_CACHE_SIZE = 8


def rig_for(body: BodyModel, shape: torch.Tensor) -> Rig:
    """The rig of ``shape`` (S,) of ``body``, measured once and kept for the last
    :data:`_RIG_CACHE_SIZE` shapes of each body."""
    per_body = _RIG_CACHE.setdefault(body, {})
    key = tuple(np.round(shape.detach().cpu().double().numpy(), 9).tolist())
    if key not in per_body:
        if len(per_body) >= _RIG_CACHE_SIZE:
            per_body.pop(next(iter(per_body)))
        per_body[key] = _build_rig(body, shape)
    return per_body[key]
