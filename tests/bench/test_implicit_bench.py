"""``python -m icon.bench implicit``: its options."""

from __future__ import annotations

import argparse

import pytest

from icon.bench import implicit


def test_reconstruct_overrides_are_parsed_and_unknown_keys_refused_before_any_work():
    parser = argparse.ArgumentParser()
    implicit.add_arguments(parser)
    options = parser.parse_args(["--splits", "val", "--reconstruct", "depth_carve_m=0.03"])
    assert options.reconstruct_settings == ["depth_carve_m=0.03"]
    with pytest.raises(ValueError, match="depth_carve_m"):  # the known keys are named
        implicit.run(splits=("val",), reconstruct_settings=["depth_carve=0.03"])
    with pytest.raises(ValueError, match="depth_carve_m must be >= 0"):
        implicit.run(splits=("val",), reconstruct_settings={"depth_carve_m": -1})
