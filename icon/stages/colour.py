"""Stage ``colour``: vertex colours of one frame's cleaned mesh from its crop, and
pictures to judge it.

:func:`colour_frame` (:mod:`icon.post.colour`, :mod:`icon.post.views`): vertex colours
from the crop, seen from the refined body's camera; the mesh over the crop and a
turntable (the folder of :mod:`icon.stages.per_frame`). A subject's frames make one
contact sheet (:func:`icon.stages.preview.mesh_sheet`).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from icon.io import atomic_directory, write_json
from icon.stages.per_frame import (
    BODY_MESH,
    COLOUR_RECORD,
    MESH_GLB,
    MESH_OVERLAY,
    MESH_PLY,
    TEXTURED_GLB,
    TEXTURED_OBJ,
    TURNTABLE,
    read_crop,
    read_mesh,
    read_refined_camera,
    settings_from,
)

log = logging.getLogger(__name__)

#: yaw views of the turntable (0, 90, 180, 270 degrees)
TURNTABLE_VIEWS = 4


@dataclasses.dataclass(frozen=True)
class ColourSettings:
    """The workflow's ``colour`` section."""

    #: also write the mesh with the crop's pixels as a texture (:func:`colour_frame`)
    texture: bool = False

    def __post_init__(self):
        if not isinstance(self.texture, bool):
            raise ValueError(f"colour setting 'texture' must be true or false, got "
                             f"{self.texture!r}")


def colour_settings(settings: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``colour`` section's settings with defaults filled in (:class:`ColourSettings`),
    as keyword arguments of :func:`colour_frame`.

    Raises:
        ValueError: an unknown key, or a ``texture`` that is not a boolean.
    """
    return dataclasses.asdict(settings_from(ColourSettings, settings, "colour"))


def colour_frame(clean_dir: str | os.PathLike, crop_path: str | os.PathLike,
                 refine_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                 unseen: str = "ray", views: int = TURNTABLE_VIEWS,
                 texture: bool = False, body=None) -> dict[str, Any]:
    """Vertex colours of a cleaned mesh from its crop, and pictures to judge it.

    Args:
        clean_dir: output folder of :func:`~icon.stages.clean.clean_frame`.
        crop_path: the frame's RGBA crop (the colours and the overlay's background).
        refine_dir: output folder of :func:`~icon.stages.refine.refine_frame` (its camera).
        out_dir: the folder to write (replaced; atomically): ``mesh.ply`` / ``mesh.glb``
            with vertex colours, ``overlay.png`` (the mesh, grey and shaded, over the
            crop), ``turntable.png`` (``views`` yaw views, coloured) and ``colour.json``;
            with ``texture``, also ``textured.obj`` (with ``textured.mtl`` and
            ``textured.png``) and ``textured.glb``, the crop's pixels as a texture
            (:func:`~icon.post.texture.projective_texture`).
        unseen: rule for vertices the camera does not see
            (:func:`~icon.post.colour.vertex_colours`); the hidden vertices of the head
            (nearest to the refined body's head, ``refine_dir``'s ``body.ply``) take
            diffused colours whatever the rule.
        body: the body model of the refined body (default: ``load_body_model("anny")``),
            for its part labels.

    Returns:
        What was written to ``colour.json``.
    """
    # lazy: torch (icon.post imports icon.render.camera), which a rerun whose stages are
    # all restored does not load (icon.stages.chain)
    from icon.post.colour import head_vertices, vertex_colours
    from icon.post.export import write_glb, write_obj, write_ply
    from icon.post.texture import FRONT, projective_texture
    from icon.post.views import overlay_png, turntable_png

    t_start = time.perf_counter()
    vertices, faces = read_mesh(Path(clean_dir) / MESH_PLY)
    rgb, mask = read_crop(crop_path)
    camera = dataclasses.replace(read_refined_camera(refine_dir), image_size=rgb.shape[0])
    if body is None:
        from icon.body import load_body_model  # lazy: as vertex_colours

        body = load_body_model("anny")
    body_vertices, _ = read_mesh(Path(refine_dir) / BODY_MESH)
    head = head_vertices(vertices, body_vertices, body.part_labels.cpu().numpy(),
                         body.part_names.index("head"))
    colours, seen = vertex_colours(vertices, faces, rgb, camera, mask, unseen=unseen,
                                   diffuse_where=head)
    textured = (projective_texture(vertices, faces, colours, rgb, mask, camera) if texture
                else None)
    record = {"clean_dir": str(clean_dir), "crop": str(crop_path), "unseen": unseen,
              "unseen_head": "diffuse", "vertices": len(vertices), "faces": len(faces),
              "seen_fraction": round(float(seen.mean()), 4) if len(seen) else 0.0,
              "head_fraction": round(float(head.mean()), 4) if len(head) else 0.0,
              "texture": None if textured is None else list(textured.texture.shape[:2])}
    if textured is not None:
        record["texture_front_faces"] = round(float((textured.chart == FRONT).mean()), 4)
    with atomic_directory(out_dir) as tmp:
        write_ply(tmp / MESH_PLY, vertices, faces, colours)
        write_glb(tmp / MESH_GLB, vertices, faces, colours)
        if textured is not None:
            write_obj(tmp / TEXTURED_OBJ, vertices, faces, uv=textured.uv,
                      uv_faces=textured.faces, texture=textured.texture)
            write_glb(tmp / TEXTURED_GLB, vertices[textured.vertex_map], textured.faces,
                      uv=textured.uv, texture=textured.texture)
        overlay_png(rgb, vertices, faces, camera, tmp / MESH_OVERLAY)
        turntable_png(vertices, faces, colours, tmp / TURNTABLE, views, size=rgb.shape[0])
        record["seconds"] = round(time.perf_counter() - t_start, 3)
        write_json(tmp / COLOUR_RECORD, record)
    log.info("%s: coloured %d vertices (%.0f%% seen) in %.1f s", out_dir, len(vertices),
             100 * record["seen_fraction"], record["seconds"])
    return record
