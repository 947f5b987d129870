"""A wheel of the package works without the checkout: built, installed (``--no-deps``) into a
folder of its own and imported from outside the repository, it finds its config schema and
its packaged checkpoints (every file the package reads relative to itself is package data).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: run in a fresh interpreter with -I (no PYTHONPATH, no user site, no script folder), the
#: installed wheel first on sys.path: the checkout's icon (editable install) must not win
PROBE = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    target = Path(sys.argv[1]).resolve()
    sys.path.insert(0, str(target))
    import icon, icon.config, icon.weights
    paths = {name: getattr(icon.weights, name) for name in dir(icon.weights)
             if isinstance(getattr(icon.weights, name), Path) and not name.startswith("_")}
    schema = icon.config.load_schema()
    config = icon.config.load_config(sys.argv[2])
    print(json.dumps({
        "icon": icon.__file__, "schema": str(icon.config.DEFAULT_SCHEMA_PATH),
        "schema_keys": sorted(schema["properties"]), "config_keys": sorted(config),
        "weights": {k: [str(p), p.is_file()] for k, p in paths.items()},
        "evaluation_checkpoints": icon.weights.evaluation_checkpoints(),
    }))
""")


@pytest.mark.slow
def test_a_wheel_installed_apart_finds_its_schema_and_checkpoints(tmp_path) -> None:
    # build from a copy of what the wheel is made of: an in-tree setuptools build would
    # leave build/ and icon.egg-info/ in the checkout
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    shutil.copytree(REPO / "icon", src / "icon",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    subprocess.run(pip + ["wheel", "-q", "--no-deps", "--no-build-isolation",
                          "-w", str(tmp_path / "wheels"), str(src)],
                   check=True, cwd=tmp_path, capture_output=True)
    (wheel,) = (tmp_path / "wheels").glob("icon-*.whl")
    target = tmp_path / "site"
    subprocess.run(pip + ["install", "-q", "--no-deps", "--no-compile", "--target",
                          str(target), str(wheel)],
                   check=True, cwd=tmp_path, capture_output=True)
    shutil.rmtree(src)  # nothing may be read from the copy either

    out = subprocess.run([sys.executable, "-I", "-c", PROBE, str(target),
                          str(REPO / "config" / "config.yaml")],
                         check=True, cwd=tmp_path, capture_output=True, text=True)
    found = json.loads(out.stdout.splitlines()[-1])
    assert Path(found["icon"]).is_relative_to(target), found["icon"]
    assert Path(found["schema"]).is_relative_to(target)
    repo_schema = (REPO / "workflow" / "schemas" / "config.schema.yaml").read_bytes()
    assert (Path(found["schema"])).read_bytes() == repo_schema  # the workflow's own schema
    assert {"frames", "refine", "avatar"} <= set(found["schema_keys"])
    assert set(found["config_keys"]) == set(found["schema_keys"])  # defaults filled
    assert len(found["weights"]) >= 7
    for name, (path, exists) in found["weights"].items():
        assert exists and Path(path).is_relative_to(target), (name, path)
    # with no keys set, every evaluation row reads a packaged checkpoint from the wheel
    assert len(found["evaluation_checkpoints"]) == 6
    assert all(Path(p).is_relative_to(target) for p in found["evaluation_checkpoints"])
