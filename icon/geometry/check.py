"""The one check of a triangle mesh given as arrays, used at every public boundary that
takes ``vertices`` and ``faces`` (cleaning, colours, export, pictures, the ray caster,
the metrics, the avatar's GLB and training).

It sits in :mod:`icon.geometry`, the layer below every package that takes meshes, so
that they all import it downwards.
"""

from __future__ import annotations

import numpy as np


def check_mesh(vertices, faces, *, name: str = "",
               allow_empty: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Validate a triangle mesh and return it as plain arrays.

    Checked: ``vertices`` is (V, 3) numeric and finite; ``faces`` is (F, 3) integer
    vertex indices (an empty face array may have any dtype), each in [0, V); with
    ``allow_empty=False`` at least one face. Each failure raises a ValueError that names
    the mesh (``name``), the argument and what is wrong with it.

    Args:
        vertices: (V, 3) float (any frame and units; returned as given).
        faces: (F, 3) int, counter-clockwise = outward.
        name: what the mesh is, for the messages ("gt", "frame 3"); "" for none.
        allow_empty: whether a mesh without faces passes.

    Returns:
        ((V, 3) float64, (F, 3) int64) arrays (copies only where the dtype changes).
    """
    where = f"{name}: " if name else ""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{where}vertices must be (V, 3), got shape {v.shape}")
    if not (np.issubdtype(v.dtype, np.floating) or np.issubdtype(v.dtype, np.integer)):
        raise ValueError(f"{where}vertices must be numbers, got dtype {v.dtype}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"{where}faces must be (F, 3), got shape {f.shape}")
    if len(f) == 0:
        if not allow_empty:
            raise ValueError(f"{where}faces must not be empty: the mesh has no triangle")
        f = f.astype(np.int64)
    elif not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{where}faces must be integer vertex indices, got dtype {f.dtype}")
    v = v.astype(np.float64, copy=False)
    f = f.astype(np.int64, copy=False)
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{where}faces index vertices that do not exist: indices span "
                         f"[{f.min()}, {f.max()}], the mesh has {len(v)} vertices")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise ValueError(f"{where}vertices contain NaN or infinity ({int(bad.sum())} of "
                         f"{len(v)} vertices, the first at row {int(np.argmax(bad))})")
    return v, f
