"""Stage ``clean``: one frame's raw surface repaired into the mesh of the person.

:func:`clean_frame` (:mod:`icon.post.clean`): repair, keep the person, fill holes, ...;
the mesh is written as OBJ, PLY and GLB (no colours yet) with ``clean.json`` (the folder
of :mod:`icon.stages.per_frame`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import Any

from icon.io import atomic_directory, write_json
from icon.stages.per_frame import (
    CLEAN_RECORD,
    MESH_GLB,
    MESH_OBJ,
    MESH_PLY,
    read_mesh,
    settings_from,
)

log = logging.getLogger(__name__)


def clean_frame(raw_mesh: str | os.PathLike, out_dir: str | os.PathLike,
                settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Clean a raw mesh (:func:`icon.post.clean.clean_mesh`) and write it as OBJ, PLY and
    GLB (no colours yet) with ``clean.json``.

    Args:
        raw_mesh: PLY of :func:`~icon.stages.reconstruct.reconstruct_frame`.
        out_dir: the folder to write (replaced; atomically).
        settings: fields of :class:`~icon.post.clean.CleanSettings` (the workflow's
            ``clean`` section).

    Returns:
        What was written to ``clean.json``: ``watertight``, ``components_removed`` and
        the cleaning report (input and output counts and topology, steps, seconds).
    """
    # lazy: pymeshlab and torch (icon.post.export imports icon.render.camera), which a
    # rerun whose stages are all restored does not load (icon.stages.chain)
    from icon.post.clean import CleanSettings, clean_mesh
    from icon.post.export import write_glb, write_obj, write_ply

    s = settings_from(CleanSettings, settings, "clean")
    vertices, faces = read_mesh(raw_mesh)
    result = clean_mesh(vertices, faces, s)
    if len(result.faces) == 0:
        raise ValueError(f"{raw_mesh}: nothing is left after cleaning")
    record = {"raw_mesh": str(raw_mesh), "watertight": bool(result.watertight),
              "components_removed": int(result.components_removed), **result.report}
    with atomic_directory(out_dir) as tmp:
        write_obj(tmp / MESH_OBJ, result.vertices, result.faces)
        write_ply(tmp / MESH_PLY, result.vertices, result.faces)
        write_glb(tmp / MESH_GLB, result.vertices, result.faces)
        write_json(tmp / CLEAN_RECORD, record)
    log.info("%s: %d -> %d faces, watertight %s, %d pieces removed (%.2f s)", raw_mesh,
             len(faces), len(result.faces), result.watertight, result.components_removed,
             result.report["seconds"])
    return record
