"""Body-part labels per vertex, derived from skinning weights.

Parts are coarse and side-specific; garments (which vertices a sleeve covers) and losses
(per-part weights) use them. A vertex belongs to the part whose bones carry most of its
skinning weight.
"""

from __future__ import annotations

import torch

PART_NAMES: tuple[str, ...] = (
    "torso", "head",
    "upper_arm_l", "upper_arm_r", "lower_arm_l", "lower_arm_r", "hand_l", "hand_r",
    "upper_leg_l", "upper_leg_r", "lower_leg_l", "lower_leg_r", "foot_l", "foot_r",
)  # fmt: skip


def part_index(name: str) -> int:
    """Index of a part name in :data:`PART_NAMES`."""
    return PART_NAMES.index(name)


def labels_from_weights(weights: torch.Tensor, bone_part: torch.Tensor) -> torch.Tensor:
    """Per-vertex part label from dense skinning weights.

    Args:
        weights: (V, J) float, skinning weights, rows sum to 1.
        bone_part: (J,) int64, part index (into :data:`PART_NAMES`) of each bone.

    Returns:
        (V,) int64 part index per vertex (argmax of the weights summed per part).
    """
    if weights.ndim != 2 or bone_part.shape != (weights.shape[1],):
        raise ValueError(f"weights (V, J) and bone_part (J,) expected, got "
                         f"{tuple(weights.shape)} and {tuple(bone_part.shape)}")
    per_part = torch.zeros(weights.shape[0], len(PART_NAMES), dtype=weights.dtype,
                           device=weights.device)
    per_part.index_add_(1, bone_part.to(weights.device), weights)
    return per_part.argmax(dim=1)
