"""The rig's left-right mirror of pose parameters (icon.synth.rig)."""

from __future__ import annotations

import numpy as np

from icon.synth.rig import mirror_pose


def test_mirror_swaps_sides(body):
    pose = np.zeros((body.num_joints, 3))
    pose[body.joint_names.index("upperarm01.L")] = [0.1, -0.5, 0.3]
    mirrored, orient = mirror_pose(body.joint_names, pose, np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(mirrored[body.joint_names.index("upperarm01.R")], [0.1, 0.5, -0.3])
    np.testing.assert_allclose(orient, [0.1, -0.2, -0.3])
    assert not mirrored[body.joint_names.index("upperarm01.L")].any()
