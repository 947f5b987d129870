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


#: the ``evaluate`` config keys naming checkpoints, and the packaged file of each
EVALUATION_KEYS = {"implicit": IMPLICIT, "implicit_nobodynormal": IMPLICIT_NOBODYNORMAL,
                   "implicit_7d": IMPLICIT_7D, "global_model": GLOBAL}


def evaluation_checkpoints(settings: Mapping[str, Any] | None = None) -> list[str]:
    """The checkpoint files the evaluation's rows read (the evaluate rule's inputs, so that
    a retrained network reruns the evaluation): every path the ``evaluate`` config
    section names, whether it exists yet or not (a training rule may make it, e.g.
    results/train/implicit/implicit.pt, and then runs first), and the packaged ones
    where a key is null and the file is there (a missing one makes its row say so)."""
    s = dict(settings or {})
    named = [str(s[k]) for k in EVALUATION_KEYS if s.get(k)]
    packaged = [str(p) for k, p in EVALUATION_KEYS.items() if not s.get(k)]
    packaged += [str(NORMALS), str(NORMALS_NOPRIOR)]
    return named + [p for p in packaged if Path(p).is_file()]
