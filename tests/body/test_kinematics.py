"""icon.body.kinematics against anny's own kinematics and roma's Procrustes (float64)."""

import pytest
import torch

from icon.body.kinematics import (
    ancestor_jumps,
    chain_product,
    forward_kinematics,
    special_procrustes,
)

roma = pytest.importorskip("roma")
kinematics = pytest.importorskip("anny.utils.kinematics")

#: a small tree: a root, a 4-deep branch, a 2-deep branch, and a bone off the middle
PARENTS = [-1, 0, 1, 2, 3, 0, 5, 2]


def _matrices(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    m = torch.randn(n, 3, 3, generator=g, dtype=torch.float64)
    m[: n // 2, :, 0] *= -1  # half of them reflections (det < 0)
    return m


def test_special_procrustes_matches_roma():
    m = _matrices(16, 0)
    assert (torch.linalg.det(m) < 0).any() and (torch.linalg.det(m) > 0).any()
    r = special_procrustes(m)
    torch.testing.assert_close(r, roma.special_procrustes(m), atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(16, dtype=torch.float64))


def test_special_procrustes_gradient():
    m = _matrices(6, 1).requires_grad_(True)
    assert torch.autograd.gradcheck(special_procrustes, (m,))
    g = torch.randn(6, 3, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    ours, = torch.autograd.grad((special_procrustes(m) * g).sum(), m)
    theirs, = torch.autograd.grad((roma.special_procrustes(m) * g).sum(), m)
    torch.testing.assert_close(ours, theirs, atol=1e-9, rtol=0)


def _levels_product(local: torch.Tensor, parents: list[int]) -> torch.Tensor:
    out = [None] * len(parents)
    for c, p in enumerate(parents):  # parents come before their children
        out[c] = local[:, c] if p < 0 else out[p] @ local[:, c]
    return torch.stack(out, 1)


def test_chain_product_matches_the_level_by_level_product():
    parents = torch.tensor([0] + PARENTS[1:])
    jumps = ancestor_jumps(parents)
    assert len(jumps) == 3  # 5 bones deep: ceil(log2(5))
    local = torch.randn(2, len(PARENTS), 4, 4, dtype=torch.float64)
    torch.testing.assert_close(chain_product(local, jumps), _levels_product(local, PARENTS))
    assert ancestor_jumps(torch.tensor([0])) == []


def _random_skeleton(seed: int):
    g = torch.Generator().manual_seed(seed)
    n = len(PARENTS)
    rest = roma.rotvec_to_rotmat(torch.randn(2, n, 3, generator=g, dtype=torch.float64))
    heads = torch.randn(2, n, 3, generator=g, dtype=torch.float64)
    reference = roma.rotvec_to_rotmat(torch.randn(n, 3, generator=g, dtype=torch.float64))
    rotations = roma.rotvec_to_rotmat(torch.randn(2, n, 3, generator=g, dtype=torch.float64))
    translation = torch.randn(2, 3, generator=g, dtype=torch.float64)
    return rest, heads, reference, rotations, translation


def test_forward_kinematics_matches_anny():
    rest, heads, reference, rotations, translation = _random_skeleton(2)
    chain = kinematics.get_kinematic_chain(PARENTS)
    parents = chain[1][3]
    rest_poses = roma.Rigid(rest, heads).to_homogeneous()
    deltas = roma.Rigid(rotations, torch.zeros_like(heads)).to_homogeneous()
    deltas[:, 0, :3, 3] = translation
    want_t, want_w = kinematics.forward_kinematic(chain, rest_poses, deltas, "local-ref",
                                                  reference)
    got_t, got_w = forward_kinematics(rest, heads, reference, parents,
                                      ancestor_jumps(parents), rotations, translation)
    torch.testing.assert_close(got_w, want_w, atol=1e-12, rtol=0)
    torch.testing.assert_close(got_t, want_t, atol=1e-12, rtol=0)


def test_forward_kinematics_gradient():
    rest, heads, reference, rotations, translation = _random_skeleton(3)
    parents = torch.tensor([0] + PARENTS[1:])
    jumps = ancestor_jumps(parents)
    inputs = tuple(x[:1].clone().requires_grad_(True)
                   for x in (rest, heads, rotations, translation))

    def transforms(r, h, d, t):
        return forward_kinematics(r, h, reference, parents, jumps, d, t)[0]

    assert torch.autograd.gradcheck(transforms, inputs)
