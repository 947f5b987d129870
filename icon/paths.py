"""Where the project keeps its caches.

One environment variable decides it: ``ICON_CACHE_DIR`` (default ``~/.cache/icon``).
The body-model cache lives in ``$ICON_CACHE_DIR/anny`` and warp's kernel cache in
``$ICON_CACHE_DIR/warp``. The Makefile points ``ICON_CACHE_DIR`` at ``.cache/`` inside
the checkout and builds the anny cache once during set-up, so that parallel jobs only
ever read it. ``ICON_SHARED_DIR`` names the shared data folder (:func:`shared_dir`).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_CACHE_DIR = "ICON_CACHE_DIR"


def cache_dir() -> Path:
    """The project's cache root, from ``$ICON_CACHE_DIR`` (default ``~/.cache/icon``)."""
    value = os.environ.get(ENV_CACHE_DIR)
    return Path(value).expanduser().resolve() if value else Path.home() / ".cache" / "icon"


def anny_cache_dir() -> Path:
    """Folder holding anny's compact model data (built once by ``icon setup-cache``)."""
    return cache_dir() / "anny"


def warp_cache_dir() -> Path:
    """Folder holding warp's compiled CPU kernels."""
    return cache_dir() / "warp"


#: environment variable naming the shared data folder (real photos, scans: measuring only)
ENV_SHARED_DIR = "ICON_SHARED_DIR"


def shared_dir() -> Path:
    """The shared data folder: ``$ICON_SHARED_DIR``, default ``<repository>/../shared``.

    It holds data the project may measure on but never commits or trains on (see
    ``icon.bench.real``); it may be absent.
    """
    value = os.environ.get(ENV_SHARED_DIR)
    if value:
        return Path(value).expanduser().resolve()
    return Path(__file__).resolve().parents[2] / "shared"
