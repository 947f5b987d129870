"""Stage ``reconstruct``: the raw clothed surface of one frame from its refine folder.

:func:`reconstruct_frame` (:mod:`icon.implicit`): ICON's local features of the refined
body and the final normal maps (the folder of :mod:`icon.stages.refine`) -> implicit
function -> raw surface, written as a PLY with its stats as JSON (in the meshes job
``mesh_raw/{frame}.ply`` and ``.json``). Frames and units: :mod:`icon.stages.per_frame`.

Heavy imports (torch, the body model, the implicit function) happen inside the functions,
so that the workflow can import this module (for the checkpoint path and the settings) at
no cost.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from icon import weights
from icon.geometry.topology import mesh_topology
from icon.io import read_image, write_json
from icon.stages.hps import read_fit_params
from icon.stages.per_frame import (
    NORMAL_BACK,
    NORMAL_FRONT,
    REFINED_BODY,
    body_vertices,
    settings_from,
)

if TYPE_CHECKING:
    from icon.body.model import BodyModel

log = logging.getLogger(__name__)

#: the packaged implicit function (icon.weights)
PACKAGED_IMPLICIT = weights.IMPLICIT


class ReconstructError(RuntimeError):
    """The implicit function found no surface for a frame."""


@dataclasses.dataclass(frozen=True)
class ReconstructSettings:
    """Settings of :func:`reconstruct_frame` (the workflow's ``reconstruct`` section,
    without ``checkpoint``).

    Attributes:
        resolution: final grid cells per axis of the surface extraction over the cube
            around the body (a multiple of 8; the coarse level is ``resolution // 8``).
        margin_m: how far clothes may reach from the body, metres (the cube's margin).
        use_body_normal: feed the body-normal feature (False: the paper's ablation; it
            must match how the checkpoint was trained).
        thin_radius_m, thin_body_m: the removal of thin horizontal plates away from the
            body (:func:`icon.implicit.reconstruct.thin_sheet_filter`; 0: off).
        depth_carve_m: how far a point may lie in front of the clothed surface integrated
            from the front normal map, or behind the back one, before it is outside
            (:func:`icon.implicit.reconstruct.depth_bounds`; metres; 0: off; the default
            is :data:`icon.implicit.reconstruct.DEPTH_CARVE_M`'s).
    """

    resolution: int = 256
    margin_m: float = 0.15
    use_body_normal: bool = True
    thin_radius_m: float = 0.0
    thin_body_m: float = 0.03
    depth_carve_m: float = 0.03

    def __post_init__(self) -> None:
        if self.resolution < 16 or self.resolution % 8:
            raise ValueError(f"reconstruct resolution must be a multiple of 8 and >= 16, "
                             f"got {self.resolution}")
        if not self.margin_m > 0:
            raise ValueError(f"reconstruct margin_m must be > 0, got {self.margin_m}")
        if self.thin_radius_m < 0 or self.thin_body_m < 0:
            raise ValueError(f"reconstruct thin_radius_m and thin_body_m must be >= 0, got "
                             f"{self.thin_radius_m} and {self.thin_body_m}")
        if self.depth_carve_m < 0:
            raise ValueError(f"reconstruct depth_carve_m must be >= 0 (0: off), got "
                             f"{self.depth_carve_m}")


def reconstruct_frame(refine_dir: str | os.PathLike, out_path: str | os.PathLike,
                      settings: Mapping[str, Any] | ReconstructSettings | None = None,
                      implicit_checkpoint: str | os.PathLike | None = None, *,
                      stats_path: str | os.PathLike | None = None,
                      body: BodyModel | None = None, model: Any = None) -> dict[str, Any]:
    """The clothed surface of one frame from its refine folder (the refined body and the
    final clothed normal maps), by :func:`icon.implicit.reconstruct.reconstruct`.

    Args:
        refine_dir: output folder of :func:`~icon.stages.refine.refine_frame`.
        out_path: the raw mesh to write (PLY, body frame, metres; atomically).
        settings: fields of :class:`ReconstructSettings`.
        implicit_checkpoint: the implicit function (None: the packaged one).
        stats_path: JSON of what was done (default: ``out_path`` with ``.json``).
        body: the body model (default: anny).
        model: the function of ``implicit_checkpoint`` already loaded
            (:func:`icon.implicit.train.load_implicit`; None: loaded here).

    Returns:
        The stats written: vertex and face counts, topology, field queries, seconds,
        settings.

    Raises:
        ReconstructError: no surface was found.
    """
    # lazy: torch and the implicit function, which the Snakefile's parse does not load
    # (see the module docstring)
    from icon.implicit.features import View
    from icon.implicit.reconstruct import reconstruct
    from icon.implicit.train import load_implicit
    from icon.post.export import write_ply

    t_start = time.perf_counter()
    s = settings_from(ReconstructSettings, settings, "reconstruct")
    refine_dir = Path(refine_dir)
    front = read_image(refine_dir / NORMAL_FRONT)
    back = read_image(refine_dir / NORMAL_BACK)
    if body is None:
        from icon.body import load_body_model  # lazy: torch (see the module docstring)

        body = load_body_model("anny")
    params, camera = read_fit_params(refine_dir / REFINED_BODY, body,
                                     image_size=front.shape[0])
    if model is None:
        model = load_implicit(implicit_checkpoint)
    vertices = body_vertices(body, params)
    view = View.from_encoded(camera, front, back)
    surface = reconstruct(model, vertices, body.faces.cpu().numpy(), view,
                          resolution=s.resolution, margin_m=s.margin_m,
                          use_body_normal=s.use_body_normal,
                          thin_radius_m=s.thin_radius_m, thin_body_m=s.thin_body_m,
                          depth_carve_m=s.depth_carve_m)
    if len(surface.faces) == 0:
        raise ReconstructError(f"{refine_dir}: the implicit function found no surface "
                               "(check the normal maps and the refined body)")
    write_ply(out_path, surface.vertices, surface.faces)
    stats = {
        "refine_dir": str(refine_dir),
        "implicit_checkpoint": str(implicit_checkpoint) if implicit_checkpoint else "packaged",
        "settings": dataclasses.asdict(s),
        "vertices": len(surface.vertices),
        "faces": len(surface.faces),
        "topology": mesh_topology(surface.faces).as_dict(),
        "bounds_m": [surface.vertices.min(0).tolist(), surface.vertices.max(0).tolist()],
        "queries": int(surface.queries),
        "seconds": {"extraction": round(float(surface.seconds), 3),
                    "field": round(float(surface.field_seconds), 3),
                    "total": round(time.perf_counter() - t_start, 3)},
    }
    write_json(stats_path or Path(out_path).with_suffix(".json"), stats)
    log.info("%s: %d vertices, %d faces in %.1f s", out_path, stats["vertices"],
             stats["faces"], stats["seconds"]["total"])
    return stats
