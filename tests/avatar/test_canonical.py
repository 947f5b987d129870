"""Canonicalisation: LBS round trips, normals, body weights, the weight grid, the cycle loss."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from icon.avatar.canonical import (
    CanonicalSkinning,
    FourierFeatures,
    VoxelField,
    WeightGrid,
    blend_transforms,
    body_weights_at,
    canonical_body,
    canonical_params_for,
    canonical_to_posed,
    carry_to_shape,
    cycle_losses,
    forward_lbs,
    inverse_lbs,
    joint_regions,
    local_pose_features,
    pose_vector,
    region_masks,
    root_local,
    skin_normals,
    unskin_normals,
)
from icon.body.model import lbs


def random_transforms(b: int, j: int, gen: torch.Generator, dtype=torch.float64) -> torch.Tensor:
    """(B, J, 4, 4) random rigid transforms (rotations up to ~1.5 rad, translations ~0.3 m)."""
    import roma

    rot = roma.rotvec_to_rotmat(torch.randn(b, j, 3, generator=gen, dtype=dtype) * 0.8)
    t = torch.randn(b, j, 3, generator=gen, dtype=dtype) * 0.3
    out = torch.eye(4, dtype=dtype).repeat(b, j, 1, 1)
    out[..., :3, :3] = rot
    out[..., :3, 3] = t
    return out


def random_weights(b: int, n: int, j: int, gen: torch.Generator, dtype=torch.float64):
    """Skinning-like weights: each point dominated by one bone, with a smaller second one
    (blends of a few nearby bones, as at a joint, keep the blended matrix invertible)."""
    logits = torch.randn(b, n, j, generator=gen, dtype=dtype) * 3.0
    return torch.softmax(logits, dim=-1)


def test_inverse_then_forward_lbs_is_exact_with_the_same_weights():
    gen = torch.Generator().manual_seed(0)
    a = random_transforms(2, 6, gen)
    w = random_weights(2, 500, 6, gen)
    x_p = torch.randn(2, 500, 3, generator=gen, dtype=torch.float64)
    x_c = inverse_lbs(x_p, w, a)
    assert torch.allclose(forward_lbs(x_c, w, a), x_p, atol=1e-10)
    # and the other way round
    assert torch.allclose(inverse_lbs(forward_lbs(x_p, w, a), w, a), x_p, atol=1e-10)


def test_forward_lbs_matches_the_body_lbs_and_a_naive_loop():
    gen = torch.Generator().manual_seed(1)
    a = random_transforms(1, 4, gen)
    w = random_weights(1, 50, 4, gen)
    x = torch.randn(1, 50, 3, generator=gen, dtype=torch.float64)
    ours = forward_lbs(x, w, a)
    assert torch.allclose(ours, lbs(x, w[0], a), atol=1e-12)
    naive = torch.zeros_like(x)
    for n in range(50):
        m = sum(w[0, n, j] * a[0, j] for j in range(4))
        naive[0, n] = (m @ torch.cat([x[0, n], torch.ones(1, dtype=x.dtype)]))[:3]
    assert torch.allclose(ours, naive, atol=1e-12)
    assert blend_transforms(w, a).shape == (1, 50, 3, 4)


def test_normals_stay_perpendicular_to_the_skinned_surface():
    gen = torch.Generator().manual_seed(2)
    a = random_transforms(1, 3, gen)
    w = random_weights(1, 200, 3, gen)
    n_p = torch.nn.functional.normalize(torch.randn(1, 200, 3, generator=gen,
                                                    dtype=torch.float64), dim=-1)
    t_p = torch.linalg.cross(n_p, torch.randn(1, 200, 3, generator=gen, dtype=torch.float64))
    m = blend_transforms(w, a)[..., :3]
    t_c = torch.linalg.solve(m, t_p[..., None]).squeeze(-1)  # a tangent, unskinned
    n_c = unskin_normals(n_p, w, a)
    assert torch.allclose(n_c.norm(dim=-1), torch.ones(1, 200, dtype=torch.float64))
    assert (n_c * t_c).sum(-1).abs().max() < 1e-10
    assert torch.allclose(skin_normals(n_c, w, a), n_p, atol=1e-10)


def test_root_local_undoes_the_root_transform():
    gen = torch.Generator().manual_seed(3)
    a = random_transforms(2, 3, gen)
    x = torch.randn(2, 10, 3, generator=gen, dtype=torch.float64)
    posed = (a[:, None, 0, :3, :3] @ x[..., None]).squeeze(-1) + a[:, None, 0, :3, 3]
    assert torch.allclose(root_local(posed, a), x, atol=1e-12)


def test_canonical_to_posed_reproduces_the_posed_body(body):
    from icon.body.anny_body import example_params

    params = example_params(body)
    canon = canonical_body(body, params.shape)
    a, out = canonical_to_posed(body, params, canon)
    w = body.skinning_weights[None]
    x_p = forward_lbs(canon.vertices, w, a)
    err = (x_p - out.vertices).norm(dim=-1)
    # anny blends rest -> posed, we blend canonical -> posed: equal up to the blend of
    # the canonical transforms (sub-millimetre on average)
    assert float(err.mean()) < 1e-3
    assert float(err.max()) < 0.012
    # the canonical pose maps to itself
    a_c, _ = canonical_to_posed(body, canonical_params_for(body, params.shape), canon)
    assert torch.allclose(a_c, torch.eye(4).expand_as(a_c), atol=1e-4)


def test_carry_to_shape_moves_a_mesh_with_the_body_under_it(body):
    from icon.body.anny_body import example_params

    params = example_params(body)
    other = params.shape.clone()
    other[0, 3] = 1.0 - other[0, 3]  # weight
    other[0, 4] = min(1.0, float(other[0, 4]) + 0.2)  # height
    with torch.no_grad():
        own = body(params).vertices[0].numpy()
        target = body(dataclasses.replace(params, shape=other)).vertices[0].numpy()
    # the body itself becomes the other body exactly
    assert np.abs(carry_to_shape(body, own, params, other) - target).max() < 1e-5
    # a garment 2 cm out along the normals keeps its offset (to the curvature's change)
    normals = trimesh.Trimesh(own, body.faces.numpy(), process=False).vertex_normals
    cloth = own + 0.02 * normals
    moved = carry_to_shape(body, cloth, params, other)
    assert np.median(np.linalg.norm(moved - cloth - (target - own), axis=1)) < 2e-3
    assert np.linalg.norm(target - own, axis=1).mean() > 0.01  # the change is not small
    # the same shape: the mesh as it was
    assert np.array_equal(carry_to_shape(body, cloth, params, params.shape),
                          cloth.astype(np.float32))
    two = dataclasses.replace(params, shape=params.shape.repeat(2, 1),
                              global_orient=params.global_orient.repeat(2, 1),
                              body_pose=params.body_pose.repeat(2, 1, 1),
                              transl=params.transl.repeat(2, 1))
    with pytest.raises(ValueError, match="B = 1"):
        carry_to_shape(body, cloth, two, other)


def _tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)
    w = np.eye(4, dtype=np.float32)[:, :3] + 0.0
    w[3] = [0.2, 0.3, 0.5]
    return v, f, w


def test_body_weights_at_vertices_and_edges():
    v, f, w = _tetra()
    got = body_weights_at(v, v, f, w)
    assert np.allclose(got, w / w.sum(1, keepdims=True), atol=1e-6)
    mid = 0.5 * (v[1] + v[2]) + np.array([0.05, 0.05, 0.0])  # just outside edge 1-2
    got = body_weights_at(mid[None], v, f, w)
    assert np.allclose(got[0], 0.5 * (w[1] + w[2]), atol=1e-5)


def test_weight_grid_interpolates_the_closest_point_weights():
    v, f, w = _tetra()
    grid = WeightGrid.from_body(v, f, w, np.full(3, -0.2), np.full(3, 1.2), voxel_m=0.1)
    assert grid.grid.shape[2:] == (15, 15, 15)
    # at grid points: exactly the closest-point weights
    pts = np.array([[-0.2, -0.2, -0.2], [0.5, 0.3, 1.2], [1.2, 1.2, 1.2]])
    got = grid(torch.tensor(pts, dtype=torch.float32)).numpy()
    assert np.allclose(got, body_weights_at(pts, v, f, w), atol=1e-5)
    # anywhere: non-negative rows summing to 1, and the same leading shape
    x = torch.rand(2, 7, 3) * 1.6 - 0.3
    out = grid(x)
    assert out.shape == (2, 7, 3)
    assert torch.allclose(out.sum(-1), torch.ones(2, 7), atol=1e-5) and bool((out >= 0).all())
    # region masks on the grid equal the masks of the interpolated weights at grid points
    regions = torch.tensor([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    field = grid.region_field(regions)
    p = torch.tensor(pts, dtype=torch.float32)
    assert torch.allclose(field(p), region_masks(grid(p), regions), atol=1e-5)


def test_voxel_field_is_trilinear():
    g = torch.arange(8, dtype=torch.float64).reshape(1, 1, 2, 2, 2)  # value = 4 z + 2 y + x
    field = VoxelField(g, torch.zeros(3, dtype=torch.float64), torch.ones(3, dtype=torch.float64))
    x = torch.rand(20, 3, dtype=torch.float64)
    expected = 4 * x[:, 2] + 2 * x[:, 1] + x[:, 0]
    assert torch.allclose(field(x)[:, 0], expected, atol=1e-12)


def test_voxel_field_matches_grid_sample_and_is_twice_differentiable():
    """The reference: torch's grid_sample (align_corners, border padding), values and
    gradients in the points, inside and outside the box; gradgradcheck in float64."""
    torch.manual_seed(0)
    g = torch.rand(1, 5, 4, 6, 7, dtype=torch.float64)
    lo, hi = torch.tensor([-0.5, -1.0, 0.0], dtype=torch.float64), torch.tensor(
        [0.5, 1.0, 0.6], dtype=torch.float64)
    field = VoxelField(g, lo, hi)
    x = (torch.rand(64, 3, dtype=torch.float64) * 1.4 - 0.2) * (hi - lo) + lo  # some outside
    x.requires_grad_(True)

    def reference(points):
        u = 2.0 * (points.reshape(1, -1, 1, 1, 3) - lo) / (hi - lo) - 1.0
        v = torch.nn.functional.grid_sample(g, u, mode="bilinear", padding_mode="border",
                                            align_corners=True)
        return v.reshape(5, -1).T

    ours, ref = field(x), reference(x)
    assert torch.allclose(ours, ref, atol=1e-12)
    w = torch.rand(64, 5, dtype=torch.float64)
    (g_ours,) = torch.autograd.grad((ours * w).sum(), x)
    (g_ref,) = torch.autograd.grad((ref * w).sum(), x)
    assert torch.allclose(g_ours, g_ref, atol=1e-10)
    inner = x.detach()[(x.detach() > lo + 0.05).all(1) & (x.detach() < hi - 0.05).all(1)]
    assert torch.autograd.gradgradcheck(lambda p: field(p), (inner[:6].requires_grad_(True),))
    g.mul_(2.0)  # changed in place: the cached channels-last copy follows
    assert torch.allclose(field(x), 2 * ref, atol=1e-12)


def test_pose_codes_and_local_features(body):
    canon = body.canonical_pose
    codes = pose_vector(canon[None], canon)
    assert codes.shape == (1, body.num_joints, 9) and float(codes.abs().max()) < 1e-6
    regions = joint_regions(body)
    assert regions.shape == (body.num_joints, len(body.all_joint_names))
    knee = body.joint_names.index("lowerleg01.L")
    names = [body.all_joint_names[i] for i in torch.nonzero(regions[knee]).squeeze(1)]
    assert "lowerleg01.L" in names and "upperleg01.L" in names and "lowerarm01.L" not in names
    masks = torch.zeros(1, 2, body.num_joints)
    masks[0, 0, knee] = 1.0
    pose = torch.randn(1, body.num_joints, 9)
    z = local_pose_features(masks, pose).reshape(1, 2, body.num_joints, 9)
    assert torch.equal(z[0, 0, knee], pose[0, knee])
    assert float(z[0, 1].abs().max()) == 0.0 and float(z[0, 0, knee + 1].abs().max()) == 0.0


def test_fourier_features():
    enc = FourierFeatures(3)
    x = torch.tensor([[0.25, 0.0, -0.5]])
    out = enc(x)
    assert out.shape == (1, enc.out_dim) == (1, 21)
    a = torch.cat([x[0, k] * torch.pi * torch.tensor([1.0, 2.0, 4.0]) for k in range(3)])
    assert torch.allclose(out[0], torch.cat([x[0], torch.sin(a), torch.cos(a)]), atol=1e-6)


def _toy_skinning(seed: int = 0):
    """Two bones along x: bone 1 rotates about the joint at x = 0. The canonical prior
    switches at x = 0, the posed prior (as a wrong closest-point answer would) at x = 0.1."""
    torch.manual_seed(seed)
    xs = torch.linspace(-1.0, 1.0, 21)
    zz, yy, xx = torch.meshgrid(xs, xs, xs, indexing="ij")
    s = torch.sigmoid(xx / 0.05)
    grid = WeightGrid(torch.stack([1 - s, s])[None], torch.full((3,), -1.0), torch.ones(3))
    skinning = CanonicalSkinning(grid, num_joints=1, width=32, depth=2, frequencies=2)
    import roma

    a = torch.eye(4).repeat(1, 2, 1, 1)
    a[0, 1, :3, :3] = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, 0.8]))
    gen = torch.Generator().manual_seed(seed)
    x_c = torch.rand(1, 512, 3, generator=gen) * torch.tensor([1.2, 0.3, 0.3]) \
        - torch.tensor([0.6, 0.15, 0.15])
    w_true = grid(x_c)
    x_p = forward_lbs(x_c, w_true, a)
    sp = torch.sigmoid((x_p[..., 0] - 0.1) / 0.05)
    prior_p = torch.stack([1 - sp, sp], dim=-1)
    return skinning, x_p, prior_p, a


def test_cycle_loss_decreases_on_a_toy_problem():
    skinning, x_p, prior_p, a = _toy_skinning()
    pose = torch.zeros(1, 1, 9)
    opt = torch.optim.Adam(skinning.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        losses = cycle_losses(skinning, x_p, prior_p, a, pose)
        loss = losses.cycle * 1e4 + 1e-3 * (losses.prior_inv + losses.prior_fwd)
        first = losses.cycle.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    last = cycle_losses(skinning, x_p, prior_p, a, pose).cycle.item()
    assert first > 1e-6  # the priors disagree: there is something to fix
    assert last < 0.3 * first


def test_unrefined_skinning_is_the_body_prior():
    skinning, x_p, prior_p, a = _toy_skinning()
    pose = torch.zeros(1, 1, 9)
    # zero-initialised residuals: the refined weights start as the prior (up to eps)
    w = skinning.inverse_weights(x_p, prior_p, a, pose)
    assert torch.allclose(w, prior_p, atol=1e-3)
    x_c, w_raw = skinning.canonicalise(x_p, prior_p, a, pose, refined=False)
    assert torch.equal(w_raw, prior_p)
    assert torch.allclose(forward_lbs(x_c, prior_p, a), x_p, atol=1e-5)


@pytest.mark.parametrize("b", [1, 3])
def test_inverse_lbs_shapes(b):
    gen = torch.Generator().manual_seed(4)
    a = random_transforms(b, 2, gen, torch.float32)
    w = random_weights(b, 5, 2, gen, torch.float32)
    assert inverse_lbs(torch.zeros(b, 5, 3), w, a).shape == (b, 5, 3)
