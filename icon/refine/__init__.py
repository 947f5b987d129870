"""Normal-guided body refinement (the paper's Sec. 3.1): see :mod:`icon.refine.loop`."""

from icon.refine.loop import (
    PARAM_FIELDS,
    LossHistory,
    NormalPredictor,
    RefineLosses,
    RefineResult,
    RefineSettings,
    loop_gif,
    loss_curve_png,
    overlay_png,
    refine_body,
    refine_losses,
    render_snapshots,
)

__all__ = ["PARAM_FIELDS", "LossHistory", "NormalPredictor", "RefineLosses", "RefineResult",
           "RefineSettings", "loop_gif", "loss_curve_png", "overlay_png", "refine_body",
           "refine_losses", "render_snapshots"]
