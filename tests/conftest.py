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

    from icon.body.anny_body import example_params

    p = example_params(body)
    with torch.no_grad():
        out = body(p)
    return out.vertices[0].double().numpy(), body.faces.numpy()


@pytest.fixture
def two_threads():
    """torch with two intra-op threads for the test (the workflow's ``threads: 2``), the
    caller's count restored afterwards: where thread-parallel float atomics would show."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)
