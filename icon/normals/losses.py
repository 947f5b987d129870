"""Losses and errors of the normal networks (all on (B, 3, H, W) normal maps).

The paper trains with L1 plus a VGG perceptual term (lambda_VGG = 5). VGG weights cannot be
downloaded here, so the perceptual term is replaced by a **multi-scale gradient loss**:
the L1 distance between the finite differences of the predicted and true normal maps
along x and y, at 1, 1/2 and 1/4 resolution (:func:`detail_loss`). What a perceptual
loss buys for normal maps is that blurry predictions (the L1 median of possible wrinkle
placements) are penalised; matching the maps' spatial derivatives does that directly,
needs no pretrained network, and is defined only where both pixels of a difference lie
in the mask (no edges invented at the silhouette). Whether it sharpens detail is
measured by training the same network with L1 alone (``l1_control`` in
:mod:`icon.normals.train`) and comparing :func:`gradient_energy_ratio` and
:func:`gradient_error` on validation images.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from icon.normals.model import unit_normals

#: scales of the gradient loss (average-pool factors)
DETAIL_SCALES = (1, 2, 4)


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over mask pixels of the L1 distance summed over the 3 channels. mask: (B,1,H,W)."""
    return ((pred - target).abs().sum(1, keepdim=True) * mask).sum() / mask.sum().clamp(min=1)


def masked_sq(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over mask pixels of the squared distance (summed over the 3 channels): for
    residuals that are small almost everywhere, where L1's gradient (the same size
    however small the residual) would swamp every other term. mask: (B,1,H,W)."""
    return ((pred - target).square().sum(1, keepdim=True) * mask).sum() / mask.sum().clamp(min=1)


def _diffs(x: torch.Tensor, mask: torch.Tensor):
    dx, dy = x[..., :, 1:] - x[..., :, :-1], x[..., 1:, :] - x[..., :-1, :]
    mx, my = mask[..., :, 1:] * mask[..., :, :-1], mask[..., 1:, :] * mask[..., :-1, :]
    return (dx, mx), (dy, my)


def detail_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor,
                scales=DETAIL_SCALES) -> torch.Tensor:
    """Multi-scale gradient-matching loss (see the module docstring)."""
    total = pred.new_zeros(())
    for s in scales:
        p, t, m = pred, target, mask
        if s > 1:
            p, t = F.avg_pool2d(pred, s), F.avg_pool2d(target, s)
            m = (F.avg_pool2d(mask, s) > 0.999).to(mask.dtype)
        for (dp, mp), (dt, _) in zip(_diffs(p, m), _diffs(t, m), strict=True):
            total = total + masked_l1(dp, dt, mp) * s  # differences grow with the pool
    return total / (2 * len(scales))


def angular_error_deg(pred: torch.Tensor, target: torch.Tensor,
                      mask: torch.Tensor) -> torch.Tensor:
    """(B,) mean angle in degrees between unit normal maps inside ``mask`` (B, 1, H, W)."""
    cos = (unit_normals(pred) * target).sum(1, keepdim=True).clamp(-1, 1)
    ang = torch.rad2deg(torch.acos(cos)) * mask
    return ang.sum((1, 2, 3)) / mask.sum((1, 2, 3)).clamp(min=1)


def gradient_error(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
    """Mean |grad pred - grad target| at full resolution inside the mask (lower: the
    detail is where it should be)."""
    return float(sum(masked_l1(dp, dt, mp) for (dp, mp), (dt, _) in
                     zip(_diffs(pred, mask), _diffs(target, mask), strict=True)) / 2)


def gradient_energy_ratio(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
    """Mean |grad pred| / mean |grad target| inside the mask (1: as much detail as the
    truth; blurry predictions are below 1)."""
    num = sum(masked_l1(d, torch.zeros_like(d), m) for d, m in _diffs(pred, mask))
    den = sum(masked_l1(d, torch.zeros_like(d), m) for d, m in _diffs(target, mask))
    return float(num / den.clamp(min=1e-9))
