"""Where the networks run and at what precision: the device (CUDA when present, else the
CPU) and bfloat16 autocast where the hardware makes it fast. Shared by the trainings
(:mod:`icon.training`) and by prediction, which must not load the training code.
"""

from __future__ import annotations

import contextlib

import torch


def pick_device(device: str | None = None) -> str:
    """``device`` if given, else CUDA when present, else the CPU."""
    return device or ("cuda" if torch.cuda.is_available() else "cpu")


def bf16_supported(device: str) -> bool:
    """Whether bfloat16 autocast is fast here: CUDA with bf16, or a CPU with native bf16
    matrix units (oneDNN reports it; elsewhere bf16 on the CPU is emulated and slower)."""
    if device.startswith("cuda"):
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def autocast(device: str, precision: str):
    """A context for the forward pass: ``precision`` "fp32", "bf16" or "auto" (bf16 where
    :func:`bf16_supported`)."""
    if precision not in ("fp32", "bf16", "auto"):
        raise ValueError(f"precision must be fp32, bf16 or auto, not {precision!r}")
    use = precision == "bf16" or (precision == "auto" and bf16_supported(device))
    if not use:
        return contextlib.nullcontext()
    return torch.autocast("cuda" if device.startswith("cuda") else "cpu", dtype=torch.bfloat16)
