"""``python -m icon.bench eval``: the evaluation table's main figures (icon/eval/).

Runs :func:`icon.eval.evaluate.evaluate` with its defaults (the same settings as the
workflow's ``evaluate`` target: 5 subjects per test split, one view each, meshes at 256,
20,000 surface points, normal error at 512^2) and prints, as its last line, one JSON
object: Chamfer (cm) per row and split (``<row>_chamfer_fp`` / ``_nfp``; ``ours`` is the
full method from a perturbed body, i.e. ours + BR; ``ours_ourfit`` what a user gets: our
HPS fit, the loop, the implicit function, ICP-aligned; ``body_only_ourfit`` the refined
body of that chain alone; ``ours_gtbody`` the full method from the ground-truth body;
``body_only`` the ground-truth body itself; ``global`` the PIFu*-like
global-encoder baseline), ``missing`` (rows that could not be produced, and why) and
``minutes`` (target: <= 30 on 2 cores).
"""

from __future__ import annotations

from icon.eval.evaluate import EvalSettings, evaluate, summary


def add_arguments(parser) -> None:
    parser.add_argument("--subjects", type=int, default=None, help="subjects per test split "
                        "(default: EvalSettings')")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rows", nargs="+", default=None,
                        help="only these rows (keys of icon.eval.evaluate.ROWS; default all)")


def run(subjects: int | None = None, seed: int = 0, rows: list[str] | None = None) -> dict:
    settings = EvalSettings(seed=seed, rows=rows)
    if subjects is not None:
        settings.subjects = int(subjects)
    out = summary(evaluate(settings))
    out["subjects_per_split"] = settings.subjects
    out["targets"] = {"minutes": 30, "claim": "ours_chamfer_nfp < global_chamfer_nfp",
                      "ours_ourfit_chamfer_nfp": 2.5, "body_only_ourfit_chamfer_nfp": 3.5}
    return out
