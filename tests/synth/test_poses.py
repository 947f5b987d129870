"""Pose families, their valid poses and their seed-fixed splits (icon.synth.poses)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from icon.body.parts import part_index
from icon.synth import poses as P
from icon.synth.self_intersection import is_self_intersecting
from icon.synth.splits import SPLITS

#: a heavy, muscular, tall adult man: the hardest shape for contacts
HEAVY = np.array([0.0, 0.67, 1.0, 1.0, 0.6, 0.5], dtype=np.float32)


def _posed(body, sample: P.PoseSample, shape=None) -> np.ndarray:
    with torch.no_grad():
        return body(sample.to_params(body, shape)).vertices[0].double().numpy()


def _lowest_foot(body, verts: np.ndarray) -> float:
    labels = body.part_labels.numpy()
    feet = np.isin(labels, [part_index("foot_l"), part_index("foot_r")])
    return float(verts[feet, 2].min())


def test_family_sets():
    assert set(P.FASHION_FAMILIES) | set(P.HARD_FAMILIES) == set(P.ALL_FAMILIES)
    assert not set(P.FASHION_FAMILIES) & set(P.HARD_FAMILIES)
    assert set(P.HELD_OUT_FAMILIES) <= set(P.HARD_FAMILIES)
    assert not set(P.TRAINING_FAMILIES) & set(P.HELD_OUT_FAMILIES)
    assert set(P.TRAINING_FAMILIES) | set(P.HELD_OUT_FAMILIES) == set(P.ALL_FAMILIES)
    assert P.families_for_split("test-nfp") == P.HELD_OUT_FAMILIES
    assert set(P.families_for_split("test-fp")) <= set(P.TRAINING_FAMILIES)
    with pytest.raises(ValueError, match="unknown split"):
        P.families_for_split("test")


def test_split_separation_by_family():
    for split in SPLITS:
        families = {P.split_family(split, i) for i in range(2000)}
        if split == "test-nfp":
            assert families == set(P.HELD_OUT_FAMILIES)
        else:
            assert not families & set(P.HELD_OUT_FAMILIES)
    assert {P.split_family("train", i) for i in range(100)} == set(P.TRAINING_FAMILIES)
    assert P.families_for_split("wide") == P.WIDE_FAMILIES
    assert not set(P.WIDE_FAMILIES) & set(P.ALL_FAMILIES)


def test_wide_poses_spread_beyond_the_families(body):
    """The "wide" family covers more of the joints' range than all training families
    together (total variance of the axis-angle pose vector: 8.0 against 5.5 rad^2 at
    the time of writing), and reaches poses the held-out families have (a thigh raised
    far from the zero pose)."""
    def poses(split, n):
        return np.stack([P.sample_split_pose(body, split, i).body_pose for i in range(n)])
    wide, train = poses("wide", 40), poses("train", 40)
    variance = [np.trace(np.cov(p.reshape(len(p), -1).T)) for p in (wide, train)]
    assert variance[0] > 1.25 * variance[1]
    names = list(body.joint_names)
    thigh = np.linalg.norm(wide[:, [names.index("upperleg01.L"),
                                    names.index("upperleg01.R")]], axis=-1)
    assert (thigh.max(1) > np.radians(70)).mean() > 0.1


def test_split_pose_deterministic_and_distinct(body):
    a = P.sample_split_pose(body, "train", 3, seed=5)
    b = P.sample_split_pose(body, "train", 3, seed=5)
    assert a.family == b.family == P.split_family("train", 3)
    for field in ("body_pose", "global_orient", "transl"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    others = [P.sample_split_pose(body, "train", 3 + len(P.TRAINING_FAMILIES), seed=5),
              P.sample_split_pose(body, "train", 3, seed=6),
              P.sample_split_pose(body, "val", 3, seed=5)]
    for other in others:
        assert not np.array_equal(a.body_pose, other.body_pose)
    nfp = P.sample_split_pose(body, "test-nfp", 4)
    assert nfp.family in P.HELD_OUT_FAMILIES
    json.dumps(a.as_dict())


@pytest.mark.parametrize("family", P.ALL_FAMILIES + P.WIDE_FAMILIES)
def test_every_family_gives_valid_poses(body, family):
    """In bounds, free of self-intersection, feet on the floor (jumping: above it)."""
    lower, upper = (b.numpy() for b in body.bounds())
    shapes = (None, HEAVY)
    for seed, shape in enumerate(shapes):
        sample = P.sample_pose(body, family, np.random.default_rng(seed), shape=shape)
        assert sample.family == family
        assert sample.body_pose.shape == (body.num_joints, 3)
        assert sample.body_pose.dtype == np.float32
        packed = body.pack(sample.to_params(body, shape))[0].numpy()
        assert np.all(packed >= lower - 1e-6) and np.all(packed <= upper + 1e-6)
        assert not is_self_intersecting(body, sample.to_params(body, shape))
        rest = body.default_params(1)
        if shape is not None:
            rest.shape = torch.as_tensor(shape)[None]
        with torch.no_grad():
            floor = _lowest_foot(body, body(rest).vertices[0].double().numpy())
        verts = _posed(body, sample, shape)
        lift = _lowest_foot(body, verts) - floor
        if family == "jumping":
            assert 0.09 < lift < 0.36
        else:
            assert abs(lift) < 1e-3
        assert verts[:, 2].min() > floor - P.FLOOR_TOLERANCE_M - 1e-3


def test_families_look_like_their_names(body):
    """Coarse geometric signatures of a few families (the PNG grid is the real check)."""
    def joints(family, seed=0):
        sample = P.sample_pose(body, family, np.random.default_rng(seed))
        with torch.no_grad():
            out = body(sample.to_params(body))
        names = body.all_joint_names
        return {n: out.joints[0, names.index(n)].numpy() for n in
                ("head", "wrist.L", "wrist.R", "upperleg01.L", "lowerleg01.L", "foot.L",
                 "foot.R", "spine01")}

    up = joints("arms_overhead")
    assert min(up["wrist.L"][2], up["wrist.R"][2]) > up["head"][2]
    sit = joints("sitting")
    thigh = sit["lowerleg01.L"] - sit["upperleg01.L"]
    assert abs(thigh[2]) < 0.5 * np.linalg.norm(thigh), "thighs about horizontal"
    squat = joints("deep_squat")
    stand = joints("standing")
    assert (squat["upperleg01.L"][2] - squat["foot.L"][2]
            < 0.5 * (stand["upperleg01.L"][2] - stand["foot.L"][2]))
    walk = joints("walking")
    assert abs(walk["foot.L"][1] - walk["foot.R"][1]) > 0.25, "a stride"
    bend = joints("bending")
    assert bend["spine01"][1] < -0.2, "chest far in front of the pelvis"


def test_bounded_retries_fail_clearly(body):
    with pytest.raises(RuntimeError, match="'kick' gave no valid pose in 2 attempts"):
        P.sample_pose(body, "kick", np.random.default_rng(0), tol_m=-1.0, max_attempts=2)
    with pytest.raises(ValueError, match="unknown pose family"):
        P.sample_pose(body, "moonwalk", np.random.default_rng(0))
