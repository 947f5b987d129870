"""The canonical SDF: IGR terms on an analytic sphere, gradients (gradcheck), visibility weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.avatar.canonical import WeightGrid
from icon.avatar.shape import (
    UNSEEN_WEIGHT,
    BodySDF,
    CanonicalShape,
    igr_losses,
    visibility_weights,
)


def sphere_field(radius: float):
    def field(x):
        r = x.norm(dim=-1)
        return r - radius, x / r[..., None]
    return field


def sphere_samples(n: int, radius: float, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    d = torch.nn.functional.normalize(torch.randn(1, n, 3, generator=gen, dtype=torch.float64),
                                      dim=-1)
    free = torch.randn(1, n, 3, generator=gen, dtype=torch.float64) * 0.5
    return d * radius, d, free


def test_an_analytic_sphere_sdf_has_zero_igr_losses():
    pts, nrm, free = sphere_samples(300, 0.4)
    losses = igr_losses(sphere_field(0.4), pts, nrm, torch.ones(1, 300, dtype=torch.float64), free)
    assert float(losses.surface) < 1e-12
    assert float(losses.normal) < 1e-12
    assert float(losses.eikonal) < 1e-12
    # a sphere of the wrong radius: surface error is the radius error, normals still right
    losses = igr_losses(sphere_field(0.5), pts, nrm, torch.ones(1, 300, dtype=torch.float64), free)
    assert float(losses.surface) == pytest.approx(0.1, abs=1e-9)
    assert float(losses.normal) < 1e-12
    # a scaled distance (|grad f| = 2) is penalised by the eikonal term: (2 - 1)^2 = 1
    def doubled(x):
        f, g = sphere_field(0.4)(x)
        return 2 * f, 2 * g
    assert float(igr_losses(doubled, pts, nrm, torch.ones(1, 300, dtype=torch.float64),
                            free).eikonal) == pytest.approx(1.0)


def test_visibility_weights_apply():
    w = visibility_weights(np.array([1.0, 0.0, 0.5]))
    assert torch.allclose(w, torch.tensor([1.0, UNSEEN_WEIGHT, 0.5 * (1 + UNSEEN_WEIGHT)]))
    assert torch.allclose(visibility_weights(np.array([True, False]), 0.25),
                          torch.tensor([1.0, 0.25]))
    # one seen point with error 0 and one unseen point with error e: weighted mean e/11
    pts, nrm, free = sphere_samples(2, 0.4)
    pts = pts.clone()
    pts[0, 1] *= 1.5  # 0.2 m off the surface
    weights = visibility_weights(torch.tensor([[1.0, 0.0]]), 0.1).double()
    losses = igr_losses(sphere_field(0.4), pts, nrm, weights, free)
    assert float(losses.surface) == pytest.approx(0.2 * 0.1 / 1.1)
    uniform = igr_losses(sphere_field(0.4), pts, nrm, torch.ones(1, 2, dtype=torch.float64), free)
    assert float(uniform.surface) == pytest.approx(0.1)


def icosphere(radius: float = 0.3, subdivisions: int = 4):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_body_sdf_and_its_gradient_on_a_sphere():
    v, f = icosphere()
    sdf = BodySDF(v, f)
    gen = np.random.default_rng(0)
    d = gen.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = gen.uniform(0.1, 0.6, size=(200, 1))
    dist, grad = sdf(d * r)
    assert np.allclose(dist, r[:, 0] - 0.3, atol=2e-3)  # the polyhedron is within 1 mm
    assert np.allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-5)
    assert float((grad * d).sum(1).min()) > 0.97


def small_shape(pose_dim: int = 8, seed: int = 0) -> CanonicalShape:
    """A CanonicalShape over an icosphere body, with a two-region toy weight grid and a
    non-zero last layer (so that g is not identically zero)."""
    torch.manual_seed(seed)
    v, f = icosphere()
    xs = torch.linspace(-0.5, 0.5, 6)
    zz, yy, xx = torch.meshgrid(xs, xs, xs, indexing="ij")
    s = torch.sigmoid(xx / 0.1)
    grid = WeightGrid(torch.stack([1 - s, s])[None], torch.full((3,), -0.5), torch.full((3,), 0.5))
    regions = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    shape = CanonicalShape(torch.tensor(v), torch.tensor(f), grid, regions, width=16, depth=2,
                           frequencies=2, pose_dim=pose_dim)
    torch.nn.init.normal_(shape.net[-1].weight, std=0.1)
    return shape


def test_sdf_gradient_matches_finite_differences():
    shape = small_shape().double()
    pose = torch.randn(1, 2, 9, dtype=torch.float64)
    gen = torch.Generator().manual_seed(1)
    x = torch.nn.functional.normalize(torch.randn(1, 30, 3, generator=gen, dtype=torch.float64),
                                      dim=-1) * 0.33  # near the surface, off the medial axis
    _, grad = shape.value_and_gradient(x, pose)
    h = 1e-4  # the polyhedral base's curvature jumps between its faces' regions
    fd = torch.zeros_like(x)
    with torch.no_grad():
        for k in range(3):
            e = torch.zeros(3, dtype=torch.float64)
            e[k] = h
            fd[..., k] = (shape(x + e, pose) - shape(x - e, pose)) / (2 * h)
    # the base distance comes from open3d in float32: differences are good to ~1e-4
    assert torch.allclose(grad, fd, atol=1e-3)


class _GradG(torch.nn.Module):
    """x -> grad_x g(x, pose), as a module (so that functional_call can swap parameters)."""

    def __init__(self, shape, pose):
        super().__init__()
        self.shape, self.pose = shape, pose

    def forward(self, points):
        with torch.enable_grad():
            p = points if points.requires_grad else points.detach().requires_grad_(True)
            g = self.shape.offset(p, self.pose)
            (out,) = torch.autograd.grad(g.sum(), p, create_graph=True)
        return out


def test_sdf_gradient_code_passes_gradcheck():
    """The network part of the gradient (``grad_x g``, through the MLP and the region
    masks' trilinear interpolation) is differentiable again, correctly: gradcheck of
    x -> grad_x g(x), and of the eikonal term w.r.t. a weight matrix (what training
    backpropagates)."""
    shape = small_shape().double()
    pose = torch.randn(1, 2, 9, dtype=torch.float64)
    grad_g = _GradG(shape, pose)
    x = (torch.rand(1, 5, 3, dtype=torch.float64) - 0.5) * 0.6
    assert torch.autograd.gradcheck(grad_g, (x.clone().requires_grad_(True),), atol=1e-6)

    def eikonal(weight):
        grads = torch.func.functional_call(grad_g, {"shape.net.0.weight": weight}, (x,))
        return grads.norm(dim=-1).sub(1.0).square().mean()

    w0 = shape.net[0].weight.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(eikonal, (w0,), atol=1e-6)


def test_unconditioned_shape_ignores_the_pose():
    shape = small_shape(pose_dim=0)
    x = torch.rand(1, 10, 3) - 0.5
    a = shape(x, torch.randn(1, 2, 9))
    b = shape(x, torch.randn(1, 2, 9))
    assert torch.equal(a, b)


def test_pose_conditioning_is_local():
    """A change of joint 1's code changes g only where joint 1's region mask is non-zero."""
    shape = small_shape()
    x = torch.tensor([[[-0.45, 0.0, 0.0], [0.45, 0.0, 0.0]]])  # region 0 / region 1 sides
    pose = torch.zeros(1, 2, 9)
    moved = pose.clone()
    moved[0, 1] = 1.0
    with torch.no_grad():
        g0, g1 = shape.offset(x, pose), shape.offset(x, moved)
    # the region mask of joint 1 at x = -0.45 is sigmoid(-4.5) ~ 0.01: (almost) no change
    assert abs(float(g1[0, 0] - g0[0, 0])) < 0.1 * abs(float(g1[0, 1] - g0[0, 1]))
