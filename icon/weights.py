"""The checkpoints this project trained and ships inside the package (each folder's
README says how to reproduce them). Torch-free, so that the workflow names them when it
is parsed without importing torch (every dry run and every job pays what parsing costs).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

_ROOT = Path(__file__).resolve().parent

#: G_front / G_back (icon.normals), and the image-only pair that gives the loop its targets
NORMALS = _ROOT / "normals" / "weights" / "normals.pt"
NORMALS_NOPRIOR = _ROOT / "normals" / "weights" / "normals_noprior.pt"
#: the implicit function (icon.implicit.train) and its two ablations
IMPLICIT = _ROOT / "implicit" / "weights" / "implicit.pt"
IMPLICIT_NOBODYNORMAL = _ROOT / "implicit" / "weights" / "implicit_nobodynormal.pt"
IMPLICIT_7D = _ROOT / "implicit" / "weights" / "implicit_7d.pt"
#: the global (PIFu-style) baseline of the evaluation (icon.implicit.global_model)
GLOBAL = _ROOT / "implicit" / "weights" / "global.pt"
#: the landmark lifter (icon.hps.lifter)
LIFTER = _ROOT / "hps" / "weights" / "lifter.pt"


def evaluation_checkpoints(settings: Mapping[str, Any] | None = None) -> list[str]:
    """The checkpoint files the evaluation's rows read that exist now (the ``evaluate``
    config section's paths, the packaged ones where null): the evaluate rule's inputs, so
    that a retrained network reruns the evaluation; a missing one makes its row say so."""
    s = dict(settings or {})
    paths = [s.get("implicit") or IMPLICIT, s.get("implicit_nobodynormal") or IMPLICIT_NOBODYNORMAL,
             s.get("implicit_7d") or IMPLICIT_7D, s.get("global_model") or GLOBAL,
             NORMALS, NORMALS_NOPRIOR]
    return [str(p) for p in paths if Path(p).is_file()]
