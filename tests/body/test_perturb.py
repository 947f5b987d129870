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
