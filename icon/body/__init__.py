"""Parametric bodies behind one interface (:class:`BodyModel`).

``load_body_model("anny")`` is the default. Other backends (SMPL/SMPL-X from the
``smplx`` package with model files a user supplies) plug in by subclassing
:class:`BodyModel` and registering a constructor in :data:`BACKENDS`.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from icon.body.anny_body import AnnyBody
from icon.body.anny_body import setup_cache as _setup
from icon.body.keypoints import COCO17, KEYPOINT_SETS, MEDIAPIPE33, correspondence
from icon.body.model import BodyModel, BodyOutput, BodyParams, lbs
from icon.body.parts import PART_NAMES


def _anny(**kwargs) -> BodyModel:
    return AnnyBody(**kwargs)


#: backend name -> constructor
BACKENDS: dict[str, Callable[..., BodyModel]] = {"anny": _anny}


def load_body_model(backend: str = "anny", *, dtype: torch.dtype = torch.float32,
                    device: str | torch.device = "cpu", **kwargs) -> BodyModel:
    """Construct a body model by backend name."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown body backend {backend!r}; available: {', '.join(BACKENDS)}")
    return BACKENDS[backend](dtype=dtype, device=device, **kwargs)


def setup_cache() -> str:
    """Build the anny model cache once (set-up; see :func:`icon.body.anny_body.setup_cache`)
    and the coarse mesh of its silhouettes beside it (:meth:`AnnyBody.coarse_mesh`)."""
    folder = _setup()
    AnnyBody().coarse_mesh()
    return folder


__all__ = ["BACKENDS", "COCO17", "KEYPOINT_SETS", "MEDIAPIPE33", "PART_NAMES", "BodyModel",
           "BodyOutput", "BodyParams", "correspondence", "lbs", "load_body_model",
           "setup_cache"]
