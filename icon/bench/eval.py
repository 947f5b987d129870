"""``python -m icon.bench eval``: the evaluation table's main figures (icon/eval/).

Runs :func:`icon.eval.evaluate.evaluate` with its defaults (the same settings as the
workflow's ``evaluate`` target: 5 subjects per test split, one view each, meshes at 256,
20,000 surface points, normal error at 512^2) and prints, as its last line, one JSON
object: Chamfer (cm) per row and split (``<row>_chamfer_fp`` / ``_nfp``; ``ours`` is the
full method from a perturbed body, i.e. ours + BR; ``ours_gtbody`` the same from the
ground-truth body; ``body_only`` the ground-truth body itself; ``global`` the PIFu*-like
global-encoder baseline), ``missing`` (rows that could not be produced, and why) and
``minutes`` (target: <= 30 on 2 cores).
"""

from __future__ import annotations


def run(subjects: int | None = None, seed: int = 0) -> dict:
    from icon.eval.evaluate import EvalSettings, evaluate, summary

    settings = EvalSettings(seed=seed) if subjects is None else EvalSettings(subjects, seed)
    out = summary(evaluate(settings))
    out["subjects_per_split"] = settings.subjects
    out["targets"] = {"minutes": 30, "claim": "ours_chamfer_nfp < global_chamfer_nfp"}
    return out
