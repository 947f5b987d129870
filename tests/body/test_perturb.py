"""Perturbation of body parameters: bounds, identity at zero, magnitudes, reproducibility."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from icon.body.anny_body import example_params
from icon.body.perturb import POSE_SCALE, SHAPE_SCALE, perturb_params

BATCH = 64


def _batch(body, n=BATCH):
    p = example_params(body)
    return dataclasses.replace(p, **{f.name: getattr(p, f.name).expand(
        n, *getattr(p, f.name).shape[1:]).clone() for f in dataclasses.fields(p)})


def _inside(body, packed):
    lower, upper = body.bounds()
    return (packed > lower) & (packed < upper)


def test_bounds_respected_even_for_large_noise(body):
    p = perturb_params(body, _batch(body), np.random.default_rng(0), scale=20.0)
    lower, upper = body.bounds()
    x = body.pack(p)
    assert (x >= lower).all() and (x <= upper).all()
    # large noise really pushed entries onto the bounds (the projection did work)
    assert ((x == lower) | (x == upper)).float().mean() > 0.5


def test_zero_scale_is_identity(body):
    p = _batch(body, 2)
    q = perturb_params(body, p, np.random.default_rng(1), scale=0.0)
    for f in dataclasses.fields(p):
        torch.testing.assert_close(getattr(q, f.name), getattr(p, f.name), rtol=0, atol=0)


def test_magnitudes_as_stated(body):
    p = _batch(body)
    q = perturb_params(body, p, np.random.default_rng(2))
    sl = body.param_slices()
    delta = body.pack(q) - body.pack(p)
    free = _inside(body, body.pack(q))  # entries the projection did not move
    for field, amp in (("shape", SHAPE_SCALE), ("global_orient", POSE_SCALE),
                       ("body_pose", POSE_SCALE)):
        d, keep = delta[:, sl[field]], free[:, sl[field]]
        d = d[keep].double()
        assert len(d) > 0.5 * keep.numel()
        assert d.abs().max() <= amp * (1 + 1e-5)
        assert d.abs().max() >= 0.95 * amp  # U[-amp, amp]: the extremes are reached
        assert abs(float(d.mean())) < 0.1 * amp
        assert float(d.std()) == pytest.approx(amp / np.sqrt(3.0), rel=0.1)
    torch.testing.assert_close(q.transl, p.transl, rtol=0, atol=0)


def test_scale_multiplies_both_amplitudes(body):
    p = body.default_params(8)
    a = perturb_params(body, p, np.random.default_rng(3), scale=0.5)
    b = perturb_params(body, p, np.random.default_rng(3), scale=1.0)
    free = _inside(body, body.pack(b)) & _inside(body, body.pack(a))
    da, db = body.pack(a) - body.pack(p), body.pack(b) - body.pack(p)
    torch.testing.assert_close(2.0 * da[free], db[free], rtol=1e-5, atol=1e-6)


def test_reproducible_for_a_given_generator(body):
    p = _batch(body, 4)
    a = perturb_params(body, p, np.random.default_rng(7))
    b = perturb_params(body, p, np.random.default_rng(7))
    c = perturb_params(body, p, np.random.default_rng(8))
    assert torch.equal(body.pack(a), body.pack(b))
    assert not torch.equal(body.pack(a), body.pack(c))
    assert torch.equal(body.pack(p), body.pack(_batch(body, 4)))  # input untouched


def _icosphere(radius: float, subdivisions: int = 3):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces)


def test_clothes_gap_measures_the_room_inside_the_clothes_and_caps_it():
    from icon.body.perturb import clothes_gap, fill_clothes

    v, f = _icosphere(0.20)
    near, near_f = _icosphere(0.23, subdivisions=5)  # 3 cm of room everywhere
    gap = clothes_gap(v, f, near, near_f, max_gap=0.06, smooth_iterations=5)
    np.testing.assert_allclose(gap, 0.03, atol=2e-3)
    far, far_f = _icosphere(0.40, subdivisions=5)  # 20 cm: a fit cannot take all that
    np.testing.assert_allclose(clothes_gap(v, f, far, far_f, max_gap=0.06), 0.06, atol=1e-6)
    tight, tight_f = _icosphere(0.15)  # the body pokes through: no room
    assert clothes_gap(v, f, tight, tight_f).max() == 0

    filled = fill_clothes(v, f, gap, 1.0)  # fraction 1 reaches the clothes
    np.testing.assert_allclose(np.linalg.norm(filled, axis=1), 0.23, atol=2e-3)
    np.testing.assert_allclose(fill_clothes(v, f, gap, 0.0), v, atol=1e-7)
    half = np.linalg.norm(fill_clothes(v, f, gap, 0.5), axis=1)
    np.testing.assert_allclose(half, 0.215, atol=2e-3)


def test_clothes_gap_is_smooth_over_the_body():
    """A single pocket of room is spread over its neighbours (a build, not a fold)."""
    from icon.body.perturb import clothes_gap

    v, f = _icosphere(0.20)
    cloth = v * 1.0001  # skin tight ...
    top = int(np.argmax(v[:, 2]))
    cloth[top] *= 1.25  # ... but for one spike of 5 cm
    raw = clothes_gap(v, f, cloth, f, smooth_iterations=0)
    smooth = clothes_gap(v, f, cloth, f, smooth_iterations=20)
    assert smooth.max() < 0.5 * raw.max()
    assert (smooth > 1e-4).sum() > (raw > 1e-4).sum()
