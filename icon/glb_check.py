"""The Khronos glTF-Validator, run on a ``.glb`` file the project wrote.

The project's GLB files (:func:`icon.post.export.write_glb`'s meshes,
:func:`icon.avatar.export.write_rigged_glb`'s rigged avatars) are also checked by the
project's own :func:`icon.avatar.export.validate_glb` and read back by its own decoder;
those share any misreading of the spec with the writers. The reference validator (the
npm package ``gltf-validator``, Dart compiled to JavaScript) does not. It is installed by
the Makefile's set-up (``make setup``, when ``npm`` exists) into
``$ICON_CACHE_DIR/node`` (:func:`icon.paths.cache_dir`), never by this module, and run
with ``node`` on a tiny inline script through the package's ``validateBytes``.

The report is the validator's JSON (``issues.numErrors``, ``numWarnings``, ``numInfos``,
``numHints``, ``messages``: each a dict with ``code``, ``message``, ``severity`` 0-3 for
error / warning / info / hint, and ``pointer``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

from icon.paths import cache_dir

#: npm package name of the Khronos glTF-Validator
PACKAGE = "gltf-validator"
#: severities of the validator's messages
SEVERITIES = ("error", "warning", "info", "hint")

# reads the file named by argv, validates it, prints the report as JSON on stdout
_SCRIPT = r"""
const fs = require('fs');
const validator = require(process.argv[1]);
const file = process.argv[2];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: require('path').basename(file),
    format: 'glb',
    maxIssues: 0,
}).then(
    (report) => { process.stdout.write(JSON.stringify(report)); },
    (error) => { process.stderr.write(String(error) + '\n'); process.exit(2); });
"""


class ValidatorUnavailable(RuntimeError):
    """node or the ``gltf-validator`` package is not installed."""


def validator_dir() -> Path:
    """The package's folder: ``$ICON_CACHE_DIR/node/node_modules/gltf-validator``."""
    return cache_dir() / "node" / "node_modules" / PACKAGE


def validator_missing() -> str | None:
    """Why the validator cannot run (node or the package missing), or None when it can."""
    if shutil.which("node") is None:
        return "node is not on PATH (install Node.js, then `make setup`)"
    if not (validator_dir() / "package.json").is_file():
        return (f"the npm package {PACKAGE} is not in {validator_dir()} "
                f"(`make setup` installs it when npm exists)")
    return None


def validator_version() -> str:
    """The installed package's version."""
    reason = validator_missing()
    if reason:
        raise ValidatorUnavailable(reason)
    return json.loads((validator_dir() / "package.json").read_text())["version"]


def validate_with_khronos(path: str | os.PathLike, timeout: float = 120.0) -> dict[str, Any]:
    """Run the Khronos glTF-Validator on the ``.glb`` at ``path``; return its report.

    Raises:
        ValidatorUnavailable: node or the package is missing.
        RuntimeError: the validator could not run or parse the file as GLB at all.
    """
    reason = validator_missing()
    if reason:
        raise ValidatorUnavailable(reason)
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(path)
    proc = subprocess.run(["node", "-e", _SCRIPT, str(validator_dir()), str(path)],
                          capture_output=True, text=True, timeout=timeout, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"glTF-Validator failed on {path} (exit {proc.returncode}): "
                           f"{proc.stderr.strip()}")
    return json.loads(proc.stdout)


def format_messages(report: dict[str, Any]) -> str:
    """One line per message of ``report``: ``severity CODE pointer: message``."""
    lines = []
    for m in report.get("issues", {}).get("messages", []):
        severity = SEVERITIES[m.get("severity", 0)] if 0 <= m.get("severity", 0) < 4 else "?"
        lines.append(f"{severity} {m.get('code')} {m.get('pointer', '')}: {m.get('message')}")
    return "\n".join(lines)
