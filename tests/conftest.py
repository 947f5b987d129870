"""Shared fixtures. The anny cache is built by `make test` set-up (icon setup-cache);
running pytest by hand uses $ICON_CACHE_DIR, defaulting to the checkout's .cache/."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("ICON_CACHE_DIR", str(REPO / ".cache"))


@pytest.fixture(scope="session")
def body():
    """The anny body, float32 (one instance for the whole session)."""
    from icon.body import load_body_model

    return load_body_model("anny")


@pytest.fixture(scope="session")
def body64():
    """The anny body in float64, for gradient checks."""
    import torch

    from icon.body import load_body_model

    return load_body_model("anny", dtype=torch.float64)


@pytest.fixture(scope="session")
def posed_body(body):
    """(vertices (V, 3) float64 numpy, faces (F, 3) int64) of a non-trivial pose."""
    import torch

    p = body.default_params(1)
    j = body.joint_names.index
    p.body_pose[0, j("upperarm01.L")] = torch.tensor([-0.5, -0.6, 0.0])
    p.body_pose[0, j("lowerarm01.R")] = torch.tensor([-0.7, 0.0, 0.2])
    p.body_pose[0, j("upperleg01.R")] = torch.tensor([-0.8, 0.0, 0.0])
    p.body_pose[0, j("lowerleg01.R")] = torch.tensor([0.8, 0.0, 0.0])
    p.body_pose[0, j("spine03")] = torch.tensor([0.2, 0.1, 0.3])
    p.global_orient[0] = torch.tensor([0.0, 0.0, 0.4])
    with torch.no_grad():
        out = body(p)
    return out.vertices[0].double().numpy(), body.faces.numpy()
