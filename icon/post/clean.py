"""Clean a reconstructed mesh: repair, keep the person, fill holes, remesh, smooth.

:func:`clean_mesh` runs these steps, in this order, each one optional (see
:class:`CleanSettings`):

1. **repair** (pymeshlab): merge exactly coincident vertices, drop duplicate and
   zero-area faces, cut non-manifold edges (their extra faces are removed) and split
   non-manifold vertices, drop unreferenced vertices;
2. **components**: keep only the largest connected piece (``keep_largest``), or every
   piece with at least ``min_component_fraction`` of the faces;
3. **fill holes** (pymeshlab ``meshing_close_holes``): close every hole whose boundary
   has at most ``fill_holes`` edges;
4. **remesh** (pymeshlab ``meshing_isotropic_explicit_remeshing``) to a target edge
   length in metres;
5. **smooth** (pymeshlab ``apply_coord_taubin_smoothing`` or
   ``apply_coord_laplacian_smoothing``): Taubin keeps the volume, Laplacian shrinks.

Watertight, here, means closed, edge-manifold and consistently oriented
(:class:`icon.geometry.topology.MeshTopology`); the edge counts and connected components
are those of :mod:`icon.geometry.topology`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import pymeshlab

from icon.geometry.check import check_mesh
from icon.geometry.topology import face_components, keep_faces, mesh_topology

#: smoothing filters by name
SMOOTHERS = ("taubin", "laplacian")
#: Taubin's shrink / inflate factors (pymeshlab's defaults; mu < -lambda < 0)
TAUBIN_LAMBDA, TAUBIN_MU = 0.5, -0.53


@dataclasses.dataclass(frozen=True)
class CleanSettings:
    """What :func:`clean_mesh` does. Defaults: repair and keep the largest piece only.

    Attributes:
        repair: merge duplicate vertices, drop degenerate/duplicate faces, repair
            non-manifold edges and vertices (step 1).
        keep_largest: keep only the connected piece with the most faces (step 2).
        min_component_fraction: with ``keep_largest=False``, drop the pieces with fewer
            than this fraction of all faces (0 keeps everything).
        fill_holes: close holes with at most this many boundary edges; 0 = no filling.
        remesh_edge_m: isotropic remeshing to this edge length (metres); None = off.
        remesh_iterations: remeshing passes.
        smooth_iterations: smoothing steps; 0 = off.
        smoother: "taubin" (volume-preserving) or "laplacian" (shrinks; cotangent weights).
    """

    repair: bool = True
    keep_largest: bool = True
    min_component_fraction: float = 0.0
    fill_holes: int = 0
    remesh_edge_m: float | None = None
    remesh_iterations: int = 10
    smooth_iterations: int = 0
    smoother: str = "taubin"

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_component_fraction <= 1.0:
            raise ValueError(f"min_component_fraction must be in [0, 1], got "
                             f"{self.min_component_fraction}")
        if self.fill_holes < 0:
            raise ValueError(f"fill_holes must be >= 0 (0 = off), got {self.fill_holes}")
        if self.remesh_edge_m is not None and not self.remesh_edge_m > 0:
            raise ValueError(f"remesh_edge_m must be > 0 or None, got {self.remesh_edge_m}")
        if self.remesh_iterations < 1:
            raise ValueError(f"remesh_iterations must be >= 1, got {self.remesh_iterations}")
        if self.smooth_iterations < 0:
            raise ValueError(f"smooth_iterations must be >= 0, got {self.smooth_iterations}")
        if self.smoother not in SMOOTHERS:
            raise ValueError(f"smoother must be one of {SMOOTHERS}, got {self.smoother!r}")


@dataclasses.dataclass
class CleanResult:
    """A cleaned mesh and what was done to it.

    Attributes:
        vertices: (V', 3) float64, the input's frame and units (body frame, metres).
        faces: (F', 3) int64, the input's winding.
        watertight: closed, edge-manifold and consistently oriented
            (:class:`~icon.geometry.topology.MeshTopology`).
        components_removed: connected pieces dropped in step 2.
        report: JSON-ready record: input and output counts and topology, each step's
            seconds and effect, total seconds.
    """

    vertices: np.ndarray
    faces: np.ndarray
    watertight: bool
    components_removed: int
    report: dict[str, Any]


def _meshset(vertices: np.ndarray, faces: np.ndarray):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.ascontiguousarray(vertices, dtype=np.float64),
                               face_matrix=np.ascontiguousarray(faces, dtype=np.int32)))
    return ms


def _arrays(ms) -> tuple[np.ndarray, np.ndarray]:
    m = ms.current_mesh()
    return (np.asarray(m.vertex_matrix(), dtype=np.float64),
            np.asarray(m.face_matrix(), dtype=np.int64))


def _repair(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ms = _meshset(v, f)
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_repair_non_manifold_edges(method="Remove Faces")
    ms.meshing_repair_non_manifold_vertices()
    ms.meshing_remove_unreferenced_vertices()
    return _arrays(ms)


def _components(v: np.ndarray, f: np.ndarray,
                settings: CleanSettings) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Keep the pieces the settings ask for; (v, f, pieces found, pieces removed)."""
    label, n = face_components(f, len(v))
    if n == 0:
        return v, f, 0, 0
    if settings.keep_largest:
        keep_piece = np.arange(n) == 0
    else:
        sizes = np.bincount(label, minlength=n)
        keep_piece = sizes >= settings.min_component_fraction * len(f)
    v, f, _ = keep_faces(v, f, keep_piece[label])
    return v, f, n, int((~keep_piece).sum())


def _fill_holes(v: np.ndarray, f: np.ndarray, max_edges: int) -> tuple[np.ndarray, np.ndarray]:
    ms = _meshset(v, f)
    # pymeshlab refuses holes on non-manifold meshes; the repair step makes them manifold
    ms.meshing_close_holes(maxholesize=int(max_edges), newfaceselected=False,
                           selfintersection=True)
    return _arrays(ms)


def _remesh(v: np.ndarray, f: np.ndarray, edge_m: float,
            iterations: int) -> tuple[np.ndarray, np.ndarray]:
    ms = _meshset(v, f)
    ms.meshing_isotropic_explicit_remeshing(iterations=int(iterations),
                                            targetlen=pymeshlab.PureValue(float(edge_m)))
    return _arrays(ms)


def _smooth(v: np.ndarray, f: np.ndarray, smoother: str,
            iterations: int) -> tuple[np.ndarray, np.ndarray]:
    ms = _meshset(v, f)
    if smoother == "taubin":
        ms.apply_coord_taubin_smoothing(lambda_=TAUBIN_LAMBDA, mu=TAUBIN_MU,
                                        stepsmoothnum=int(iterations))
    else:
        ms.apply_coord_laplacian_smoothing(stepsmoothnum=int(iterations), boundary=True,
                                           cotangentweight=True)
    return _arrays(ms)


def _counts(v: np.ndarray, f: np.ndarray) -> dict[str, Any]:
    out = {"vertices": len(v), "faces": len(f), **mesh_topology(f).as_dict()}
    out["watertight"] = bool(out["watertight"] and len(f) > 0)  # an empty mesh is not
    return out


def clean_mesh(vertices: np.ndarray, faces: np.ndarray,
               settings: CleanSettings | None = None) -> CleanResult:
    """Clean one reconstructed mesh (see the module docstring for the steps).

    Args:
        vertices: (V, 3) float, body frame, metres (any frame works; only
            ``remesh_edge_m`` has units).
        faces: (F, 3) int, counter-clockwise = outward.
        settings: default :class:`CleanSettings()`.

    Returns:
        :class:`CleanResult`; vertex order is not kept (a step may re-index).
    """
    settings = settings or CleanSettings()
    v, f = check_mesh(vertices, faces)
    t_all = time.perf_counter()
    report: dict[str, Any] = {"settings": dataclasses.asdict(settings),
                              "input": _counts(v, f), "steps": []}

    def step(name: str, fn, *args) -> None:
        nonlocal v, f
        t0 = time.perf_counter()
        before = (len(v), len(f))
        out = fn(v, f, *args)
        v, f = out[0], out[1]
        report["steps"].append({"step": name, "seconds": round(time.perf_counter() - t0, 4),
                                "vertices": [before[0], len(v)], "faces": [before[1], len(f)]})

    if settings.repair and len(f):
        step("repair", _repair)
    found = removed = 0
    if len(f) and (settings.keep_largest or settings.min_component_fraction > 0):
        t0 = time.perf_counter()
        before = (len(v), len(f))
        v, f, found, removed = _components(v, f, settings)
        report["steps"].append({"step": "components", "seconds":
                                round(time.perf_counter() - t0, 4), "found": found,
                                "removed": removed, "vertices": [before[0], len(v)],
                                "faces": [before[1], len(f)]})
    if settings.fill_holes > 0 and len(f):
        holes = mesh_topology(f).holes
        step("fill_holes", _fill_holes, settings.fill_holes)
        report["steps"][-1]["holes"] = [holes, mesh_topology(f).holes]
    if settings.remesh_edge_m is not None and len(f):
        step("remesh", _remesh, settings.remesh_edge_m, settings.remesh_iterations)
    if settings.smooth_iterations > 0 and len(f):
        step("smooth", _smooth, settings.smoother, settings.smooth_iterations)
    out = _counts(v, f)
    report["output"] = out
    report["seconds"] = round(time.perf_counter() - t_all, 4)
    return CleanResult(vertices=v, faces=f, watertight=out["watertight"],
                       components_removed=removed, report=report)
