"""Seed-fixed split streams (icon.synth.splits)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from icon.synth.splits import SPLITS, split_kind_rng


def test_split_streams_are_stable_and_independent():
    def first(kind, split, index, seed=0):
        return split_kind_rng(kind, split, index, seed).integers(0, 2**62, size=4)

    np.testing.assert_array_equal(first("pose", "train", 7), first("pose", "train", 7))
    draws = {tuple(first(kind, split, i, seed)) for kind in ("pose", "subject")
             for split in SPLITS for i in range(200) for seed in (0, 1)}
    assert len(draws) == 2 * len(SPLITS) * 200 * 2, "streams must never coincide"
    # stable across processes: sha256-keyed, not hash()-keyed
    key = int.from_bytes(hashlib.sha256(b"pose/train").digest()[:8], "little")
    expected = np.random.default_rng(np.random.SeedSequence([0, key, 0])).integers(0, 2**31)
    assert split_kind_rng("pose", "train", 0).integers(0, 2**31) == expected
    with pytest.raises(ValueError):
        split_kind_rng("pose", "train", -1)
