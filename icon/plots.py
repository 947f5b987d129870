"""Line plots of losses and metrics against steps, drawn with matplotlib and written
atomically as RGB PNG (:func:`icon.io.write_image`).

One helper, :func:`line_plot`, draws every curve picture of the project: the refinement
loop's loss per iteration (:func:`icon.refine.loop.loss_curve_png`) and every training's
curves (:func:`curve_png`: implicit, global, normals, avatar). Figures are
made without :mod:`matplotlib.pyplot` (no global figure state, no backend switch at
import): a :class:`~matplotlib.figure.Figure` drawn by the Agg canvas, so that importing
this module has no side effect and plots can be drawn from any thread or job.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from icon.io import write_image

#: default picture size (width, height) in pixels, and the resolution it is drawn at
PLOT_SIZE = (640, 400)
PLOT_DPI = 100
#: a series with at most this many points also gets a marker at each point
MARKER_MAX_POINTS = 30


def line_plot(series: Mapping[str, tuple[Sequence[float], Sequence[float]]],
              path: str | os.PathLike, *, title: str, xlabel: str, ylabel: str = "",
              log_y: bool = True, floor: float | None = None,
              colours: Mapping[str, str] | None = None, integer_x: bool = True,
              size: tuple[int, int] = PLOT_SIZE) -> Path:
    """Plot ``label: (x, y)`` curves on one axes with a legend; write an RGB PNG atomically.

    Args:
        series: label -> (x, y), two equally long 1-D sequences per curve (the x values,
            e.g. steps or iterations, and the values). A series with no point is left out
            (and out of the legend); NaN values leave a gap.
        path: the PNG to write.
        title: the axes' title; xlabel / ylabel: the axis labels.
        log_y: a logarithmic value axis (values at or below zero are raised to ``floor``).
        floor: the lowest plotted value on a log axis (default: the smallest positive
            value of any series); terms at exactly 0 sit on it.
        colours: label -> matplotlib colour; other labels take the default colour cycle.
        integer_x: x ticks on whole numbers only (steps, iterations).
        size: (width, height) of the picture in pixels.

    Returns:
        ``path``.
    """
    colours = dict(colours or {})
    curves = []
    for label, (x, y) in series.items():
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        if x.ndim != 1 or x.shape != y.shape:
            raise ValueError(f"series {label!r}: x and y must be 1-D and equally long, got "
                             f"{x.shape} and {y.shape}")
        if len(x):
            curves.append((label, x, y))
    if log_y:
        if floor is None:
            positive = [y[y > 0] for _, _, y in curves]
            floor = min((float(p.min()) for p in positive if p.size), default=1.0)
        curves = [(label, x, np.where(y > floor, y, floor)) for label, x, y in curves]

    width, height = size
    fig = Figure(figsize=(width / PLOT_DPI, height / PLOT_DPI), dpi=PLOT_DPI,
                 layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for label, x, y in curves:
        ax.plot(x, y, label=label, color=colours.get(label), linewidth=1.6,
                marker="o" if len(x) <= MARKER_MAX_POINTS else None, markersize=3)
    if log_y:
        ax.set_yscale("log")
    if integer_x:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, which="major", color="0.85", linewidth=0.8)
    if log_y:
        ax.grid(True, which="minor", axis="y", color="0.93", linewidth=0.5)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if not curves:
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center",
                color="0.4")
    if curves:
        ax.legend(loc="best", fontsize="small", framealpha=0.85)
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3]
    write_image(path, np.ascontiguousarray(rgb))
    return Path(path)


def curve_png(history: list[dict], series: dict[str, str], path: str | Path, *,
              title: str, log_scale: bool = True) -> Path:
    """Plot ``history[i][key]`` against ``history[i]["step"]`` for each ``label: key`` of
    ``series`` (rows lacking a key, or holding None, are skipped) and write it atomically
    as PNG with a legend (:func:`icon.plots.line_plot`; a log value axis unless
    ``log_scale`` is False)."""
    curves = {}
    for label, key in series.items():
        rows = [r for r in history if r.get(key) is not None]
        curves[label] = ([r["step"] for r in rows], [r[key] for r in rows])
    return line_plot(curves, path, title=title, xlabel="step", log_y=log_scale)
