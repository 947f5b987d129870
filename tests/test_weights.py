"""The packaged checkpoints are named without torch, and the evaluation's inputs include a
configured checkpoint that a training rule has yet to make."""

import subprocess
import sys
from pathlib import Path

from icon import weights


def test_packaged_files_exist_and_naming_them_imports_no_torch() -> None:
    for path in (weights.NORMALS, weights.NORMALS_NOPRIOR, weights.IMPLICIT, weights.LIFTER):
        assert path.is_file(), path
    code = ("import sys, icon.weights, icon.stages.refine, icon.stages.reconstruct, "
            "icon.stages.clean, icon.stages.colour; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_evaluation_inputs_include_configured_files_not_made_yet(tmp_path: Path) -> None:
    default = weights.evaluation_checkpoints({})
    assert str(weights.IMPLICIT) in default and str(weights.NORMALS) in default
    assert all(Path(p).is_file() for p in default)
    later = "results/train/implicit/implicit.pt"  # rule train_implicit makes it
    inputs = weights.evaluation_checkpoints({"implicit": later})
    assert later in inputs and str(weights.IMPLICIT) not in inputs
    assert str(weights.IMPLICIT_7D) in inputs
