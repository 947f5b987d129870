"""Self-intersection of posed bodies (icon.synth.self_intersection)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from icon.body.parts import part_index
from icon.synth.poses import PoseSample, sample_pose
from icon.synth.self_intersection import is_self_intersecting, penetration_depths


def _deg(*xyz: float) -> torch.Tensor:
    return torch.tensor([math.radians(v) for v in xyz])


def _posed(body, sample: PoseSample) -> np.ndarray:
    with torch.no_grad():
        return body(sample.to_params(body)).vertices[0].double().numpy()


def test_self_intersection_rejects_penetration_and_accepts_contact(body):
    j = body.joint_names.index
    rest = body.default_params(1)
    assert not is_self_intersecting(body, rest)

    forearm_in_chest = body.default_params(1)  # arm rotated inwards, elbow flexed into it
    forearm_in_chest.body_pose[0, j("upperarm01.L")] = _deg(0, 40, -69)
    forearm_in_chest.body_pose[0, j("lowerarm01.L")] = _deg(-76, -5, -69)
    assert is_self_intersecting(body, forearm_in_chest)
    depths = penetration_depths(body, forearm_in_chest)
    assert depths[("lower_arm_l", "torso")] > 0.04

    thighs_crossed = body.default_params(1)
    thighs_crossed.body_pose[0, j("upperleg01.L")] = _deg(0, 29, 0)
    thighs_crossed.body_pose[0, j("upperleg01.R")] = _deg(0, -29, 0)
    assert is_self_intersecting(body, thighs_crossed)
    assert penetration_depths(body, thighs_crossed)[("upper_leg_l", "upper_leg_r")] > 0.03

    # contact poses pass although the hands (akimbo) and forearms (crossed) touch the body
    labels = body.part_labels.numpy()
    torso = labels == part_index("torso")
    for family, part in (("akimbo", "hand"), ("arms_crossed", "lower_arm")):
        sample = sample_pose(body, family, np.random.default_rng(0),
                               check_intersections=False)
        assert not is_self_intersecting(body, sample.to_params(body))
        verts = _posed(body, sample)
        limb = np.isin(labels, [part_index(f"{part}_l"), part_index(f"{part}_r")])
        gap = cKDTree(verts[torso]).query(verts[limb])[0].min()
        assert gap < 0.02, f"{family}: {part} within 2 cm of the torso"
    with pytest.raises(ValueError, match="one pose"):
        is_self_intersecting(body, body.default_params(2))
