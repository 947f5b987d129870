"""Bit-deterministic gradient loops on the CPU at a fixed thread count.

The one source of run-to-run differences found in the body fit, the refinement loop and
the avatar's training is torch's CPU ``index_put_(accumulate=True)``: the backward pass
of every gather ``x[index]`` (``vertices[faces]`` in the face and vertex normals,
``uv[edges[nearest]]`` in the soft silhouette, anny's own bone gathers). With more than
one intra-op thread and at least ``GRAIN_SIZE`` (32768) values, torch scatters the
gradient with float atomic adds, so the order of the additions, and with it the last
bits of the gradient, changes from run to run; Adam and the piecewise-constant
rasteriser then grow those bits into different bodies. With one thread, or with
``torch.use_deterministic_algorithms(True)``, torch adds in index order instead. (torch
uses every core by default, two on the laptops the project targets: the likely reason
why one validation setting of the refinement gave 9.81 and 9.88 cm in two runs.)

:func:`deterministic` turns the latter on for the duration of a loop and restores the
caller's setting afterwards (importing this module changes nothing). Its cost, measured
on a 2-core x86-64 CPU (torch 2.13): at one thread, none (the fit and the loop took the
same time within noise, 2.5 s and 2.4 s); at two, the serial scatter of one face gather
(82 260 values into a 13 718-vertex mesh) takes 0.75 ms against 1.4 ms with atomics
(best of 300), so none either.

Across thread counts results are not promised identical: the body model's matrix
products split their reductions by thread; the figures measured for each loop are in
the docstrings of :mod:`icon.hps.fit` and :mod:`icon.refine.loop`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
import torch.utils.deterministic as det


@contextlib.contextmanager
def deterministic() -> Iterator[None]:
    """Run the body with torch's deterministic algorithms (warnings, not errors, for ops
    without one), restoring the previous setting on exit. Also a decorator
    (``@deterministic()``).

    Uninitialised memory is not filled (``torch.utils.deterministic``): the project never
    reads it, and filling every ``torch.empty`` would cost time for nothing.
    """
    was_on = torch.are_deterministic_algorithms_enabled()
    was_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    was_fill = det.fill_uninitialized_memory
    torch.use_deterministic_algorithms(True, warn_only=True)
    det.fill_uninitialized_memory = False
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was_on, warn_only=was_warn)
        det.fill_uninitialized_memory = was_fill
