"""The seed-fixed splits of the synthetic data: their names, and one random stream per
sample and kind of draw.

``SPLITS = ("train", "val", "test-fp", "test-nfp", "wide")``: the first four mirror the
paper's CAPE-FP / CAPE-NFP evaluation, "wide" is extra training data with poses drawn
across the joints' range (the pose families each split draws from:
:func:`icon.synth.poses.families_for_split`). Sample ``index`` of a split has its own
stream for each kind of draw ("pose", "subject", ...),
``SeedSequence([seed, sha256(kind/split), index])`` (:func:`split_kind_rng`), so the same
(split, index, seed) always gives identical draws and splits never share a stream.
"""

from __future__ import annotations

import hashlib

import numpy as np

SPLITS: tuple[str, ...] = ("train", "val", "test-fp", "test-nfp", "wide")


def check_split(split: str) -> None:
    """Raise ``ValueError`` unless ``split`` is one of :data:`SPLITS`."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")


def split_kind_rng(kind: str, split: str, index: int, seed: int = 0) -> np.random.Generator:
    """The random stream of sample ``index`` of ``split`` for one kind of draw.

    ``kind`` names what is drawn ("pose", "subject", ...), so that different samplers of
    the same sample are independent. The key is ``SeedSequence([seed, h, index])`` with
    ``h`` the first 8 bytes of ``sha256(f"{kind}/{split}")`` (stable across processes and
    Python versions, unlike ``hash()``).

    Not the same streams as :func:`icon.synth.generate.split_stream_rng` (numbered streams,
    keyed by ``crc32(split)``, for outfits, hair, views and occupancy): both families key
    the synthetic data sets and the pinned draws of the tests, so they stay apart.
    """
    check_split(split)
    if index < 0 or seed < 0:
        raise ValueError(f"index and seed must be >= 0, got {index} and {seed}")
    digest = hashlib.sha256(f"{kind}/{split}".encode()).digest()
    key = int.from_bytes(digest[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([int(seed), key, int(index)]))
