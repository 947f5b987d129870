"""The implicit bench's split of subjects by clothes (tight vs skirt-like)."""

import numpy as np

from icon.bench.implicit import wears_flared
from icon.synth.garments import sample_outfit

FLARED_KINDS = {"skirt", "dress", "coat"}


def test_flared_means_a_skirt_dress_or_coat():
    seen = set()
    for seed in range(200):
        outfit = [g.as_dict() for g in sample_outfit(np.random.default_rng(seed))]
        kinds = {g["kind"] for g in outfit}
        assert wears_flared(outfit) == bool(kinds & FLARED_KINDS), kinds
        seen.add(wears_flared(outfit))
    assert seen == {True, False}


def test_tight_outfit_is_not_flared():
    assert not wears_flared([{"kind": "tee", "flare_m": 0.0}, {"kind": "shoes"}])
    assert wears_flared([{"kind": "skirt", "flare_m": 0.05}])
