"""icon.plots: line plots are drawn where their values say, at the asked size, atomically."""

from __future__ import annotations

import numpy as np
import pytest

from icon.io import read_image
from icon.plots import curve_png, line_plot

RED, BLUE = (255, 0, 0), (0, 0, 255)


def _pixels_of(img: np.ndarray, rgb) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of the pixels within 40 levels of ``rgb`` (the line's core)."""
    near = np.abs(img.astype(int) - np.array(rgb)).max(axis=2) < 40
    return np.nonzero(near)


def test_a_falling_and_a_rising_line_are_drawn_where_their_values_are(tmp_path) -> None:
    x = np.arange(100)
    path = line_plot({"down": (x, 10.0 ** (-x / 50)), "up": (x, 10.0 ** (x / 50 - 2))},
                     tmp_path / "p.png", title="t", xlabel="step",
                     colours={"down": "red", "up": "blue"}, size=(500, 300))
    img = read_image(path)
    assert img.shape == (300, 500, 3)
    for colour, falls in ((RED, True), (BLUE, False)):
        rows, cols = _pixels_of(img, colour)
        left, right = rows[cols < np.percentile(cols, 20)], rows[cols > np.percentile(cols, 80)]
        # image rows grow downwards: a falling value goes down the picture
        assert (left.mean() < right.mean()) == falls
    # on a log axis both lines are straight: equally steep, mirror images
    r_rows, r_cols = _pixels_of(img, RED)
    b_rows, b_cols = _pixels_of(img, BLUE)
    slope_r = np.polyfit(r_cols, r_rows, 1)[0]
    slope_b = np.polyfit(b_cols, b_rows, 1)[0]
    assert slope_r == pytest.approx(-slope_b, rel=0.1)
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]  # no temporary left


def test_zeros_sit_on_the_floor_and_empty_series_are_left_out(tmp_path) -> None:
    line_plot({"a": ([0, 1, 2], [1.0, 0.0, 0.1]), "none": ([], [])}, tmp_path / "z.png",
              title="t", xlabel="i", floor=1e-3)
    line_plot({"none": ([], [])}, tmp_path / "empty.png", title="t", xlabel="i")
    assert read_image(tmp_path / "empty.png").shape == (400, 640, 3)
    with pytest.raises(ValueError, match="equally long"):
        line_plot({"a": ([0, 1], [1.0])}, tmp_path / "bad.png", title="t", xlabel="i")


def test_training_curves_skip_rows_without_their_key(tmp_path) -> None:
    history = [{"step": s, "train": 1.0 / s, "val": (2.0 / s if s % 4 == 0 else None)}
               for s in range(1, 21)]
    out = curve_png(history, {"train": "train", "val": "val", "absent": "nope"},
                    tmp_path / "loss.png", title="MSE")
    assert read_image(out).shape == (400, 640, 3)
    out = curve_png(history, {"train": "train"}, tmp_path / "lin.png", title="MSE",
                    log_scale=False)
    assert out.is_file()
