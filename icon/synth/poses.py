"""Pose families for synthetic data, and drawing valid poses from them per split.

Families
--------
Each family is a small generative recipe: key angles and reach targets per limb with
random variation drawn from a :class:`numpy.random.Generator`. Limbs are posed by aiming
(upper-segment direction + hinge flexion) or by two-bone inverse kinematics to a target
(a foot on the floor, a hand on the hip, a wrist in front of the chest), on the rig of
the subject's shape (:mod:`icon.synth.rig`); targets on the body are measured on the
subject's own mesh, so a recipe fits thin and heavy, short and tall bodies alike.
Asymmetric recipes are written for the left side and mirrored with probability 1/2 (a
mirror keeps the x component of every axis-angle and negates y and z, swapping left and
right joints).

- :data:`FASHION_FAMILIES`: the poses of fashion photos and of CAPE-FP ("standing",
  "contrapposto", "walking", "arms_at_sides", "akimbo", "arms_crossed", "arms_raised").
- :data:`HARD_FAMILIES`: large joint angles, occlusions and contacts ("lunge",
  "deep_squat", "kick", "sitting", "bending", "twisting", "arms_overhead", "dance",
  "jumping").
- :data:`WIDE_FAMILIES`: "wide", no recipe of a kind of pose but limbs, torso and head
  drawn independently across their range (the split "wide" only: training data for
  what must not learn the families' poses, such as the landmark lifter).

Every pose is clamped into :meth:`BodyModel.bounds`; a draft that the clamp would move by
more than :data:`MAX_CLAMP_DEG` at some joint is redrawn rather than distorted. Feet are
put on the ground: ``transl`` lifts or lowers the body so that its lowest foot point is at
the height it has in the zero pose (``jumping`` adds a lift). A draft whose body goes
:data:`FLOOR_TOLERANCE_M` below that floor (a hand through the ground) is redrawn, and so
is one whose parts reach into each other deeper than ``tol_m``
(:mod:`icon.synth.self_intersection`: contact passes, interpenetration does not).

Splits
------
The splits of :mod:`icon.synth.splits` mirror the paper's CAPE-FP / CAPE-NFP evaluation:
"train" and "val" draw from :data:`TRAINING_FAMILIES`, "test-fp" from the fashion families
(in-distribution poses, all of them training families), and "test-nfp" only from
:data:`HELD_OUT_FAMILIES`, which never occur in the other splits. The split "wide" is
outside that scheme: training data of the "wide" family, whose draws may come near any
family's poses, held out ones included, by chance and not by recipe.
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
``SeedSequence([seed, sha256(kind/split), index])`` (see
:func:`~icon.synth.splits.split_kind_rng`), so the same (split, index, seed) always gives
identical parameters and splits never share a stream.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from icon.body.model import BodyModel, BodyParams
from icon.body.parts import part_index
from icon.synth.rig import (
    BACK,
    FORWARD,
    LEFT,
    SIDES,
    UP,
    Aim,
    Draft,
    Foot,
    Goal,
    Posed,
    Reach,
    Rig,
    arm_direction,
    clamp_rotvecs,
    draft_to_rotvecs,
    leg_direction,
    mirror_vec,
    rig_for,
    swing_direction,
    unit,
)
from icon.synth.self_intersection import DEFAULT_TOLERANCE_M, max_penetration
from icon.synth.splits import check_split, split_kind_rng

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
#: poses across the joints' range, not from a recipe (split "wide" only)
WIDE_FAMILIES: tuple[str, ...] = ("wide",)
_SPLIT_FAMILIES: dict[str, tuple[str, ...]] = {
    "train": TRAINING_FAMILIES, "val": TRAINING_FAMILIES, "test-fp": FASHION_FAMILIES,
    "test-nfp": HELD_OUT_FAMILIES, "wide": WIDE_FAMILIES,
}

#: drafts tried per sample before giving up
MAX_ATTEMPTS = 30
#: a draft that clamping into the range of motion would move by more than this at some
#: joint (degrees, rotation angle) is redrawn
MAX_CLAMP_DEG = 12.0
#: how far (metres) the posed body may reach below the floor of its feet
FLOOR_TOLERANCE_M = 0.02

_STREAM_KIND = "pose"


def families_for_split(split: str) -> tuple[str, ...]:
    """The pose families a split draws from."""
    check_split(split)
    return _SPLIT_FAMILIES[split]


def split_family(split: str, index: int) -> str:
    """The family of sample ``index`` of ``split``: ``families[index % len(families)]``."""
    families = families_for_split(split)
    return families[index % len(families)]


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


def _relaxed_arm(rng: np.random.Generator, rig: Rig, abduct: tuple[float, float] = (3, 15),
                 swing: tuple[float, float] = (-12, 20),
                 flex: tuple[float, float] = (15, 35)) -> Aim:
    """An arm hanging loosely, LEFT side (mirror for the right); ``abduct`` is added to the
    body's own clearance (:attr:`~icon.synth.rig.Rig.arm_clearance_deg`)."""
    return Aim(swing_direction(rig.arm_clearance_deg + rng.uniform(*abduct),
                               rng.uniform(*swing)), rng.uniform(*flex))


def _mirror_goal(goal: Goal) -> Goal:
    """The same goal for the other side (positions and directions reflected in x)."""
    if isinstance(goal, Aim):
        bend = None if goal.bend is None else mirror_vec(goal.bend)
        return Aim(mirror_vec(goal.direction), goal.flex_deg, bend, goal.frame)
    target = goal.target
    if not callable(target):
        return Reach(mirror_vec(target), mirror_vec(goal.pole))

    def mirrored(posed: Posed) -> np.ndarray:
        return mirror_vec(target(posed.mirrored()))

    return Reach(mirrored, mirror_vec(goal.pole))


def _both(goal_l: Goal, name: str) -> dict[str, Goal]:
    """A left goal and its mirror image on the right."""
    return {f"{name}_l": goal_l, f"{name}_r": _mirror_goal(goal_l)}


def _ankle_on_floor(rig: Rig, x: float, y: float, floor_z: float,
                    pitch_deg: float = 0.0) -> np.ndarray:
    """(3,) ankle position for a foot whose sole touches ``floor_z`` (heading frame).

    ``pitch_deg`` > 0 lifts the heel (the foot pivots about its ball), < 0 lifts the toes
    (it pivots about the heel).
    """
    p = math.radians(pitch_deg)
    lever = rig.ball_offset if p > 0 else rig.heel_offset
    z = floor_z + rig.ankle_height * math.cos(p) + lever * math.sin(abs(p))
    return np.array([x, y, z])


def _stance(rng: np.random.Generator, rig: Rig, width: tuple[float, float] = (-0.01, 0.05),
            step: tuple[float, float] = (-0.05, 0.05), drop: tuple[float, float] = (0.0, 0.01),
            toe_out: tuple[float, float] = (-3, 8)) -> tuple[dict[str, Goal], float]:
    """Both feet flat on the floor, each placed independently (metres, relative to where
    the zero pose has them); ``drop`` lowers the pelvis and bends the knees.

    Returns the leg goals and the floor height (heading frame).
    """
    floor = rig.floor_z + rng.uniform(*drop)
    goals: dict[str, Goal] = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        a = rig.head("foot.L")
        x = sign * (a[0] + rng.uniform(*width))
        target = _ankle_on_floor(rig, x, a[1] + rng.uniform(*step), floor)
        out = math.radians(rng.uniform(*toe_out))
        goals[f"leg_{side}"] = Reach(target, np.array([sign * math.sin(out), -1.0, 0.0]))
    return goals, floor


def _chest_level(rig: Rig, below_shoulder: float) -> float:
    return float(rig.head("upperarm01.L")[2] - below_shoulder)


def _hand_on_hip(rng: np.random.Generator, rig: Rig) -> tuple[Reach, np.ndarray]:
    """LEFT wrist on the side of the waist, elbow out and back; the hand pointing forward
    and down along the hip."""
    z = float(rig.head("spine04")[2] + rng.uniform(-0.05, 0.03))
    gap = rng.uniform(0.035, 0.05)
    fwd = rng.uniform(-0.02, 0.02)

    def target(posed: Posed) -> np.ndarray:
        return posed.surface("torso", "spine05", z, LEFT, side=1.0) + np.array([gap, fwd, 0.0])

    pole = np.array([1.0, rng.uniform(0.2, 0.7), rng.uniform(-0.3, 0.1)])
    hand = np.array([rng.uniform(0.1, 0.3), -1.0, -rng.uniform(0.3, 0.8)])
    return Reach(target, pole), hand


# ------------------------------------------------------------------ the families
def _standing(rng: np.random.Generator, rig: Rig) -> Draft:
    legs, _ = _stance(rng, rig)
    arm_l = _relaxed_arm(rng, rig)
    arm_r = _mirror_goal(_relaxed_arm(rng, rig))
    return Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                 goals={**legs, "arm_l": arm_l, "arm_r": arm_r}, mirror=rng.random() < 0.5)


def _arms_at_sides(rng: np.random.Generator, rig: Rig) -> Draft:
    legs, _ = _stance(rng, rig, width=(-0.04, 0.0), step=(-0.02, 0.02), toe_out=(0, 8))
    goals: dict[str, Goal] = dict(legs)
    for side in SIDES:
        arm = _relaxed_arm(rng, rig, abduct=(2, 6), swing=(-5, 5), flex=(15, 22))
        goals[f"arm_{side}"] = arm if side == "l" else _mirror_goal(arm)
    return Draft(heading_deg=rng.uniform(-5, 5),
                 local_deg={**_spine(rng, (-2, 2), (-1, 1), (-2, 2)),
                            **_neck(rng, (-4, 4), (-3, 3), (-6, 6))},
                 goals=goals)


def _contrapposto(rng: np.random.Generator, rig: Rig) -> Draft:
    """Weight on the left leg: the right hip drops, the right knee bends forward and in,
    the shoulders tilt back the other way."""
    tilt = rng.uniform(4, 9)
    floor = rig.floor_z + rng.uniform(0.0, 0.01)
    a = rig.head("foot.L")
    support = Reach(_ankle_on_floor(rig, a[0] * rng.uniform(0.2, 0.6), a[1], floor),
                    np.array([0.1, -1.0, 0.0]))
    pitch = rng.uniform(0, 25)
    free = Reach(_ankle_on_floor(rig, -a[0] * rng.uniform(0.9, 1.3),
                                 a[1] - rng.uniform(0.0, 0.12), floor, pitch),
                 np.array([0.3, -1.0, 0.0]))
    goals: dict[str, Goal] = {"leg_l": support, "leg_r": free}
    goals["arm_l"] = (_hand_on_hip(rng, rig)[0] if rng.random() < 0.3 else _relaxed_arm(rng, rig))
    goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig))
    hands = {}
    if isinstance(goals["arm_l"], Reach):
        hands["l"] = np.array([0.0, -1.0, -0.9])
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, -tilt, rng.uniform(-5, 5)),
                 local_deg={**_spine(rng, (-2, 4), (tilt + 2, 2 * tilt + 4), (-6, 6)),
                            **_neck(rng, side=(-10, 4))},
                 goals=goals, feet={"r": Foot("flat", pitch)}, hands=hands,
                 mirror=rng.random() < 0.5)


def _walking(rng: np.random.Generator, rig: Rig) -> Draft:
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
    goals: dict[str, Goal] = {
        "leg_l": Reach(_ankle_on_floor(rig, a[0], front_y, floor, heel), np.array([0, -1, 0.])),
        "leg_r": Reach(_ankle_on_floor(rig, -a[0], back_y, floor, toe), np.array([0, -1, 0.])),
    }
    swing = rng.uniform(10, 30)
    goals["arm_l"] = _relaxed_arm(rng, rig, abduct=(2, 10), swing=(-swing - 5, -swing + 5),
                                  flex=(15, 35))
    goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig, abduct=(2, 10),
                                               swing=(swing, swing + 15), flex=(25, 60)))
    twist = rng.uniform(3, 10)
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, 0.0, -twist),
                 local_deg={**_spine(rng, (0, 6), (-2, 2), (twist, 2 * twist)), **_neck(rng)},
                 goals=goals, feet={"l": Foot("flat", heel), "r": Foot("flat", toe)},
                 mirror=rng.random() < 0.5)


def _akimbo(rng: np.random.Generator, rig: Rig) -> Draft:
    legs, _ = _stance(rng, rig, width=(0.02, 0.12))
    goals: dict[str, Goal] = dict(legs)
    hands = {}
    for side in SIDES:
        reach, hand = _hand_on_hip(rng, rig)
        goals[f"arm_{side}"] = reach if side == "l" else _mirror_goal(reach)
        hands[side] = hand if side == "l" else mirror_vec(hand)
    return Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                 goals=goals, hands=hands, mirror=rng.random() < 0.5)


def _arms_crossed(rng: np.random.Generator, rig: Rig) -> Draft:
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

    def chest(posed: Posed, x: float, zz: float, gap: float) -> np.ndarray:
        front = posed.surface("torso", "spine02", zz, FORWARD)
        return np.array([x, front[1] - gap, front[2]])

    front = Reach(lambda posed: chest(posed, -cross_f, z + dz, front_gap),
                  np.array([out, -0.2, -1.0]))
    back = Reach(lambda posed: chest(posed, cross_b, z - dz, back_gap),
                 np.array([-out, 0.3, -1.0]))
    hands = {"l": np.array([-1.0, -0.6, 0.8]), "r": np.array([1.0, -0.2, -0.3])}
    return Draft(heading_deg=rng.uniform(-10, 10), local_deg={**_spine(rng), **_neck(rng)},
                 goals={**legs, "arm_l": front, "arm_r": back}, hands=hands,
                 mirror=rng.random() < 0.5)


def _arms_raised(rng: np.random.Generator, rig: Rig) -> Draft:
    """Both arms up and out (a cheer, a T, a wave), or one raised and one relaxed."""
    legs, _ = _stance(rng, rig)
    style = rng.choice(["both", "both", "wave"])
    if style == "both":
        arm = Aim(arm_direction(rng.uniform(95, 150), rng.uniform(-10, 50)),
                  rng.uniform(15, 40))
        arm_l: Goal = arm
        arm_r = _mirror_goal(Aim(arm_direction(float(np.clip(
            rng.normal(math.degrees(math.acos(-arm.direction[2])), 8), 90, 155)),
            rng.uniform(-10, 50)), rng.uniform(15, 40)))
    else:
        arm_l = Aim(arm_direction(rng.uniform(85, 120), rng.uniform(0, 40)),
                    rng.uniform(70, 110), bend=UP)
        arm_r = _mirror_goal(_relaxed_arm(rng, rig))
    return Draft(heading_deg=rng.uniform(-10, 10),
                 local_deg={**_spine(rng, (-6, 3)), **_neck(rng, (-15, 5))},
                 goals={**legs, "arm_l": arm_l, "arm_r": arm_r}, mirror=rng.random() < 0.5)


def _lunge(rng: np.random.Generator, rig: Rig) -> Draft:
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
    goals: dict[str, Goal] = {
        "leg_l": Reach(_ankle_on_floor(rig, a[0] + rng.uniform(0, 0.06), front_y, floor),
                       np.array([0.1, -1.0, 0.3])),
        "leg_r": Reach(np.array([-a[0] - rng.uniform(0, 0.05), back_y, back_ankle_z]),
                       np.array([0.0, -1.0, -0.5])),
    }
    arms = rng.choice(["hips", "up", "relaxed", "forward"])
    hands = {}
    if arms == "hips":
        for side in SIDES:
            reach_goal, hand = _hand_on_hip(rng, rig)
            goals[f"arm_{side}"] = reach_goal if side == "l" else _mirror_goal(reach_goal)
            hands[side] = hand if side == "l" else mirror_vec(hand)
    elif arms == "up":
        goals.update(_both(Aim(arm_direction(rng.uniform(150, 175), rng.uniform(40, 90)),
                               rng.uniform(15, 30)), "arm"))
    elif arms == "forward":
        goals.update(_both(Aim(arm_direction(rng.uniform(70, 95), rng.uniform(60, 90)),
                               rng.uniform(15, 30)), "arm"))
    else:
        goals["arm_l"] = _relaxed_arm(rng, rig)
        goals["arm_r"] = _mirror_goal(_relaxed_arm(rng, rig))
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(0, 12), 0.0, 0.0),
                 local_deg={**_spine(rng, (-10, 3)), **_neck(rng, (-15, 5))},
                 goals=goals, feet={"l": Foot(), "r": Foot("flat", toe)}, hands=hands,
                 mirror=rng.random() < 0.5)


def _deep_squat(rng: np.random.Generator, rig: Rig) -> Draft:
    """Hips near the heels, knees forward and out, torso leaning forward over the feet."""
    leg = rig.limbs["leg_l"]
    hip = rig.head("upperleg01.L")
    a = rig.head("foot.L")
    floor = hip[2] - rig.ankle_height - (leg.l1 + leg.l2) * rng.uniform(0.32, 0.5)
    heel = rng.choice([0.0, rng.uniform(10, 25)])
    goals: dict[str, Goal] = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        x = sign * (a[0] + rng.uniform(0.03, 0.14))
        target = _ankle_on_floor(rig, x, rng.uniform(-0.12, -0.02), floor, heel)
        goals[f"leg_{side}"] = Reach(target, np.array([sign * rng.uniform(0.3, 0.8), -1, 0]))
    arms = rng.choice(["forward", "clasped", "knees"])
    hands = {}
    if arms == "forward":
        goals.update(_both(Aim(arm_direction(rng.uniform(60, 95), rng.uniform(60, 90)),
                               rng.uniform(15, 35), frame="heading"), "arm"))
    elif arms == "clasped":
        def clasp(posed: Posed) -> np.ndarray:
            knees = 0.5 * (posed.joint("lowerleg01.L") + posed.joint("lowerleg01.R"))
            return np.array([0.09, knees[1] - 0.08, knees[2] + 0.05])
        goals.update(_both(Reach(clasp, np.array([1.0, 0.0, -0.5])), "arm"))
        hands = {"l": np.array([-0.2, -1.0, 0.3]), "r": np.array([0.2, -1.0, 0.3])}
    else:
        def on_knee(posed: Posed) -> np.ndarray:
            return posed.surface("upper_leg_l", "upperleg01.L", rig.head("lowerleg01.L")[2]
                                 + 0.06, FORWARD) + np.array([0.0, 0.0, 0.04])
        goals.update(_both(Reach(on_knee, np.array([1.0, 0.5, 0.0])), "arm"))
        hands = {"l": np.array([0.0, -1.0, -0.5]), "r": np.array([0.0, -1.0, -0.5])}
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(8, 28), 0.0, 0.0),
                 local_deg={**_spine(rng, (-5, 10)), **_neck(rng, (-35, -10))},
                 goals=goals, feet={"l": Foot("flat", heel), "r": Foot("flat", heel)},
                 hands=hands, mirror=rng.random() < 0.5)


def _kick(rng: np.random.Generator, rig: Rig) -> Draft:
    """On the right leg, the left leg kicking high in front (chambered or extended) or to
    the side (torso leaning away); fists up in guard or arms out for balance."""
    a = rig.head("foot.L")
    floor = rig.floor_z + rng.uniform(0.0, 0.04)
    goals: dict[str, Goal] = {
        "leg_r": Reach(_ankle_on_floor(rig, -rng.uniform(0.0, 0.05), a[1], floor),
                       np.array([-0.2, -1.0, 0.0])),
    }
    style = rng.choice(["front", "front", "side"])
    if style == "front":
        tilt = (-rng.uniform(5, 15), 0.0, 0.0)
        goals["leg_l"] = Aim(leg_direction(rng.uniform(60, 95), rng.uniform(0, 15)),
                             rng.choice([rng.uniform(10, 30), rng.uniform(70, 110)]),
                             frame="heading")
    else:
        tilt = (0.0, -rng.uniform(15, 30), 0.0)
        goals["leg_l"] = Aim(leg_direction(rng.uniform(0, 25), rng.uniform(50, 70)),
                             rng.uniform(10, 40), frame="heading")
    if rng.random() < 0.6:
        guard = Aim(arm_direction(rng.uniform(25, 50), rng.uniform(50, 85)),
                    rng.uniform(110, 135), bend=UP)
        goals.update(_both(guard, "arm"))
    else:
        goals.update(_both(Aim(arm_direction(rng.uniform(60, 95), rng.uniform(-10, 30)),
                               rng.uniform(15, 35)), "arm"))
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=tilt,
                 local_deg={**_spine(rng, (-5, 10)), **_neck(rng)}, goals=goals,
                 feet={"l": Foot("relative", rng.uniform(15, 40))},
                 mirror=rng.random() < 0.5)


def _sitting(rng: np.random.Generator, rig: Rig) -> Draft:
    """Seated on an (unseen) chair: thighs about horizontal, shins about vertical, hands
    on the thighs or in the lap."""
    leg = rig.limbs["leg_l"]
    hip = rig.head("upperleg01.L")
    a = rig.head("foot.L")
    floor = hip[2] - rig.ankle_height - leg.l2 * rng.uniform(0.95, 1.1)
    goals: dict[str, Goal] = {}
    feet = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        y = -leg.l1 * rng.uniform(0.8, 1.25)
        x = sign * (a[0] + rng.uniform(-0.03, 0.12))
        pitch = rng.choice([0.0, rng.uniform(-10, 20)])
        goals[f"leg_{side}"] = Reach(_ankle_on_floor(rig, x, y, floor, pitch),
                                     np.array([sign * 0.2, -1.0, 1.0]))
        feet[side] = Foot("flat", pitch)
    hands = {}
    style = rng.choice(["thighs", "knees", "lap"])
    if style in ("thighs", "knees"):
        along = rng.uniform(0.05, 0.12) if style == "knees" else rng.uniform(0.14, 0.22)

        def on_thigh(posed: Posed, along: float = along) -> np.ndarray:
            z = rig.head("lowerleg01.L")[2] + along
            return posed.surface("upper_leg_l", "upperleg01.L", z, FORWARD) + \
                np.array([0.0, 0.0, 0.055])
        goals.update(_both(Reach(on_thigh, np.array([1.0, 0.7, 0.0])), "arm"))
        hands = {"l": np.array([0.0, -1.0, -0.1]), "r": np.array([0.0, -1.0, -0.1])}
    else:  # hands resting side by side in the lap, near the hips
        inward = rng.uniform(0.2, 0.6)

        def lap(posed: Posed) -> np.ndarray:
            hip = posed.joint("upperleg01.L")
            return hip + np.array([-0.01, -0.14, 0.12])
        goals.update(_both(Reach(lap, np.array([1.0, 0.5, -0.3])), "arm"))
        hands = {"l": np.array([-inward, -1.0, -0.1]), "r": np.array([inward, -1.0, -0.1])}
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(-12, 8), 0.0, 0.0),
                 local_deg={**_spine(rng, (0, 12)), **_neck(rng)}, goals=goals, feet=feet,
                 hands=hands, mirror=rng.random() < 0.5)


def _bending(rng: np.random.Generator, rig: Rig) -> Draft:
    """Bent forward at the hips, legs nearly straight; arms hanging to the floor or hands
    on the knees."""
    legs, _ = _stance(rng, rig, width=(0.0, 0.1), step=(0.0, 0.08), drop=(0.0, 0.05))
    pitch = rng.uniform(45, 90)
    goals: dict[str, Goal] = dict(legs)
    hands = {}
    if rng.random() < 0.6:
        goals.update(_both(Aim(unit(np.array([rng.uniform(0.0, 0.3), rng.uniform(-0.3, 0.1),
                                              -1.0])), rng.uniform(15, 30),
                               frame="heading"), "arm"))
    else:
        def on_knee(posed: Posed) -> np.ndarray:
            return posed.surface("upper_leg_l", "upperleg01.L", rig.head("lowerleg01.L")[2]
                                 + 0.08, FORWARD) + np.array([0.0, -0.04, 0.0])
        goals.update(_both(Reach(on_knee, np.array([1.0, 0.0, 0.5])), "arm"))
        hands = {"l": np.array([0.0, -0.3, -1.0]), "r": np.array([0.0, -0.3, -1.0])}
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(pitch, 0.0, 0.0),
                 local_deg={**_spine(rng, (0, 25)), **_neck(rng, (-40, 0))},
                 goals=goals, hands=hands, mirror=rng.random() < 0.5)


def _twisting(rng: np.random.Generator, rig: Rig) -> Draft:
    """Torso turned hard to the left over planted feet, arms out or swung across."""
    legs, _ = _stance(rng, rig, width=(0.03, 0.12), step=(-0.06, 0.06), drop=(0.0, 0.03))
    twist = rng.uniform(55, 100)
    hips = rng.uniform(5, 20)
    goals: dict[str, Goal] = dict(legs)
    if rng.random() < 0.5:
        goals.update(_both(Aim(arm_direction(rng.uniform(70, 100), rng.uniform(-20, 20)),
                               rng.uniform(15, 40)), "arm"))
    else:  # swung to the left: left arm out behind, right arm across the chest
        goals["arm_l"] = Aim(arm_direction(rng.uniform(60, 95), rng.uniform(-40, 0)),
                             rng.uniform(15, 40))
        goals["arm_r"] = _mirror_goal(Aim(arm_direction(rng.uniform(70, 95), rng.uniform(
            110, 130)), rng.uniform(15, 40)))
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(0.0, 0.0, hips),
                 local_deg={**_spine(rng, (-3, 8), (-5, 5), (twist - hips, twist - hips)),
                            **_neck(rng, turn=(0, 40))},
                 goals=goals, mirror=rng.random() < 0.5)


def _arms_overhead(rng: np.random.Generator, rig: Rig) -> Draft:
    """Hands above the head (stretching up, or meeting over it) or clasped behind it."""
    legs, _ = _stance(rng, rig)
    style = rng.choice(["straight", "over", "behind"])
    hands = {}
    if style == "straight":
        goals = _both(Aim(arm_direction(rng.uniform(160, 178), rng.uniform(-30, 60)),
                          rng.uniform(15, 30)), "arm")
        hands = {"l": UP, "r": UP}
    elif style == "over":
        above = rng.uniform(0.08, 0.25)
        x = rng.uniform(0.03, 0.12)
        top = float(rig.vertices[rig.labels == part_index("head"), 2].max())

        def over(posed: Posed) -> np.ndarray:
            head = posed.joint("head")
            return np.array([x, head[1], top + above - rig.head("head")[2] + head[2]])
        goals = _both(Reach(over, np.array([1.0, rng.uniform(-0.3, 0.3), 0.0])), "arm")
        hands = {"l": np.array([-0.5, 0.0, 1.0]), "r": np.array([0.5, 0.0, 1.0])}
    else:
        def behind(posed: Posed) -> np.ndarray:
            back = posed.surface("head", "head", rig.head("head")[2] + 0.08, BACK)
            return back + np.array([0.06, 0.05, -0.02])
        goals = _both(Reach(behind, np.array([1.0, -0.4, 0.2])), "arm")
        hands = {"l": np.array([-1.0, 0.0, 0.4]), "r": np.array([1.0, 0.0, 0.4])}
    return Draft(heading_deg=rng.uniform(-10, 10),
                 local_deg={**_spine(rng, (-8, 3)), **_neck(rng, (-20, 10))},
                 goals={**legs, **goals}, hands=hands, mirror=rng.random() < 0.5)


def _dance(rng: np.random.Generator, rig: Rig) -> Draft:
    """An asymmetric dance pose: standing on the right leg with the left one in passé,
    lifted behind or pointed to the side; arms at different heights; torso bent sideways."""
    a = rig.head("foot.L")
    floor = rig.floor_z + rng.uniform(0.0, 0.03)
    goals: dict[str, Goal] = {
        "leg_r": Reach(_ankle_on_floor(rig, -rng.uniform(0.0, 0.06), a[1], floor),
                       np.array([-0.3, -1.0, 0.0])),
    }
    leg = rng.choice(["passe", "behind", "side"])
    if leg == "passe":
        goals["leg_l"] = Aim(leg_direction(rng.uniform(55, 85), rng.uniform(35, 60)),
                             rng.uniform(110, 135), frame="heading")
        foot = Foot("relative", rng.uniform(20, 40))
    elif leg == "behind":
        goals["leg_l"] = Aim(leg_direction(-rng.uniform(20, 35), rng.uniform(0, 15)),
                             rng.uniform(60, 100), frame="heading")
        foot = Foot("relative", rng.uniform(20, 40))
    else:
        goals["leg_l"] = Aim(leg_direction(rng.uniform(-5, 10), rng.uniform(25, 45)),
                             rng.uniform(5, 15), frame="heading")
        foot = Foot("relative", rng.uniform(25, 45))
    arm_choices = (
        lambda: Aim(arm_direction(rng.uniform(130, 170), rng.uniform(-20, 60)),
                    rng.uniform(15, 40)),
        lambda: Aim(arm_direction(rng.uniform(80, 105), rng.uniform(-30, 50)),
                    rng.uniform(15, 40)),
        lambda: Aim(arm_direction(rng.uniform(70, 100), rng.uniform(0, 40)),
                    rng.uniform(70, 110), bend=UP),
        lambda: Aim(arm_direction(rng.uniform(60, 90), rng.uniform(70, 90)),
                    rng.uniform(40, 90)),
    )
    first, second = rng.choice(len(arm_choices), size=2, replace=False)
    goals["arm_l"] = arm_choices[first]()
    goals["arm_r"] = _mirror_goal(arm_choices[second]())
    return Draft(heading_deg=rng.uniform(-15, 15), tilt_deg=(0.0, rng.uniform(-8, 4), 0.0),
                 local_deg={**_spine(rng, (-10, 10), (-25, 15), (-25, 25)),
                            **_neck(rng, (-20, 15), (-15, 15), (-30, 30))},
                 goals=goals, feet={"l": foot}, mirror=rng.random() < 0.5)


def _jumping(rng: np.random.Generator, rig: Rig) -> Draft:
    """In the air: a star jump, a tuck or a split leap; toes pointed."""
    style = rng.choice(["star", "tuck", "split"])
    goals: dict[str, Goal]
    if style == "star":
        goals = _both(Aim(leg_direction(rng.uniform(-5, 10), rng.uniform(15, 30)),
                          rng.uniform(10, 25), frame="heading"), "leg")
        goals.update(_both(Aim(arm_direction(rng.uniform(125, 165), rng.uniform(-10, 20)),
                               rng.uniform(15, 30)), "arm"))
    elif style == "tuck":
        goals = _both(Aim(leg_direction(rng.uniform(50, 95), rng.uniform(5, 20)),
                          rng.uniform(70, 120), frame="heading"), "leg")
        goals.update(_both(Aim(arm_direction(rng.uniform(60, 150), rng.uniform(40, 90)),
                               rng.uniform(15, 50)), "arm"))
    else:
        goals = {"leg_l": Aim(leg_direction(rng.uniform(40, 70), rng.uniform(0, 10)),
                              rng.uniform(10, 40), frame="heading"),
                 "leg_r": _mirror_goal(Aim(leg_direction(-rng.uniform(20, 35),
                                                         rng.uniform(0, 10)),
                                           rng.uniform(20, 70), frame="heading"))}
        goals["arm_l"] = Aim(arm_direction(rng.uniform(90, 140), rng.uniform(-20, 30)),
                             rng.uniform(15, 35))
        goals["arm_r"] = _mirror_goal(Aim(arm_direction(rng.uniform(90, 150),
                                                        rng.uniform(20, 90)),
                                          rng.uniform(15, 35)))
    point = Foot("relative", rng.uniform(20, 40))
    return Draft(heading_deg=rng.uniform(-10, 10), tilt_deg=(rng.uniform(-5, 10), 0.0, 0.0),
                 local_deg={**_spine(rng, (-10, 10)), **_neck(rng, (-20, 10))},
                 goals=goals, feet={"l": point, "r": point}, lift_m=rng.uniform(0.1, 0.35),
                 mirror=rng.random() < 0.5)


def _wide_arm(rng: np.random.Generator) -> Aim:
    """A LEFT arm aimed anywhere the shoulder reaches (hanging to straight up, behind the
    back to across the chest), the elbow bent anywhere from straight to folded."""
    bend = UP if rng.random() < 0.3 else None
    return Aim(arm_direction(rng.uniform(0, 180), rng.uniform(-70, 130)),
               rng.uniform(5, 145), bend=bend)


def _wide(rng: np.random.Generator, rig: Rig) -> Draft:
    """Poses across the joints' range rather than a recipe: each arm aimed independently
    anywhere it reaches; the legs standing in a wide, deep or staggered stance, on one
    leg with the other aimed freely, or both aimed freely (off the floor: ``lift_m``);
    the torso bent, leaned, twisted and the head turned over wide ranges. For data whose
    poses do not come from the families (the landmark lifter's), so that what is learned
    is the mapping, not the families' poses."""
    leg = rig.limbs["leg_l"]
    a = rig.head("foot.L")
    length = leg.l1 + leg.l2
    goals: dict[str, Goal] = {"arm_l": _wide_arm(rng), "arm_r": _mirror_goal(_wide_arm(rng))}
    feet: dict[str, Foot] = {}
    lift = 0.0
    style = rng.choice(["stance", "stance", "one_leg", "free"])
    if style == "stance":
        floor = rig.floor_z + length * rng.choice([rng.uniform(0.0, 0.05),
                                                   rng.uniform(0.05, 0.35)])
        for side, sign in (("l", 1.0), ("r", -1.0)):
            x = sign * (a[0] + rng.uniform(-0.03, 0.3 * length))
            y = a[1] + rng.uniform(-0.45, 0.45) * length
            pitch = rng.choice([0.0, rng.uniform(-15, 40)])
            goals[f"leg_{side}"] = Reach(_ankle_on_floor(rig, x, y, floor, pitch),
                                         np.array([sign * rng.uniform(-0.2, 0.8), -1.0, 0.0]))
            feet[side] = Foot("flat", pitch)
    else:
        free = ["l"] if style == "one_leg" else ["l", "r"]
        if style == "one_leg":
            floor = rig.floor_z + length * rng.uniform(0.0, 0.15)
            goals["leg_r"] = Reach(_ankle_on_floor(rig, -a[0] - rng.uniform(-0.05, 0.1),
                                                   a[1] + rng.uniform(-0.1, 0.1), floor),
                                   np.array([-0.2, -1.0, 0.0]))
        else:
            lift = rng.uniform(0.0, 0.3)
        for side in free:
            aim = Aim(leg_direction(rng.uniform(-40, 110), rng.uniform(-15, 70)),
                      rng.uniform(0, 140), frame="heading")
            goals[f"leg_{side}"] = aim if side == "l" else _mirror_goal(aim)
            feet[side] = Foot("relative", rng.uniform(-10, 45))
    pitch = rng.uniform(50, 90) if rng.random() < 0.15 else rng.uniform(-15, 30)
    return Draft(heading_deg=rng.uniform(-30, 30),
                 tilt_deg=(pitch, rng.uniform(-15, 15), rng.uniform(-20, 20)),
                 local_deg={**_spine(rng, (-20, 40), (-25, 25), (-40, 40)),
                            **_neck(rng, (-35, 35), (-25, 25), (-60, 60))},
                 goals=goals, feet=feet, lift_m=lift, mirror=rng.random() < 0.5)


_RECIPES: dict[str, Callable[[np.random.Generator, Rig], Draft]] = {
    "standing": _standing, "contrapposto": _contrapposto, "walking": _walking,
    "arms_at_sides": _arms_at_sides, "akimbo": _akimbo, "arms_crossed": _arms_crossed,
    "arms_raised": _arms_raised, "lunge": _lunge, "deep_squat": _deep_squat, "kick": _kick,
    "sitting": _sitting, "bending": _bending, "twisting": _twisting,
    "arms_overhead": _arms_overhead, "dance": _dance, "jumping": _jumping,
    "wide": _wide,
}
assert tuple(_RECIPES) == ALL_FAMILIES + WIDE_FAMILIES


def _shape_tensor(body: BodyModel, shape) -> torch.Tensor:
    if shape is None:
        return body.default_shape.detach().clone()
    t = torch.as_tensor(np.asarray(shape, dtype=np.float64), dtype=body.dtype,
                        device=body.device).reshape(-1)
    if t.shape != (body.num_shape,):
        raise ValueError(f"shape must be ({body.num_shape},), got {tuple(t.shape)}")
    return t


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
    rig = rig_for(body, shape_t)
    reasons: list[str] = []
    for _ in range(max_attempts):
        draft = _RECIPES[family](rng, rig)
        pose, orient = draft_to_rotvecs(body, rig, draft)
        pose, orient, change = clamp_rotvecs(body, pose, orient)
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
        if check_intersections and max_penetration(body, out, verts, tol_m) > tol_m:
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
    :func:`~icon.synth.splits.split_kind_rng` ("pose", split, index, seed). Deterministic.

    ``shape`` (the subject's phenotype) takes part in the draw only through rejection
    and ground contact, so the same subject always gets the same pose.
    """
    rng = split_kind_rng(_STREAM_KIND, split, index, seed)
    return sample_pose(body, split_family(split, index), rng, shape=shape, tol_m=tol_m)
