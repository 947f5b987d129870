"""icon.determinism: the gather's gradient is the same bits run after run, and the
caller's torch setting comes back."""

from __future__ import annotations

import hashlib

import torch

from icon.determinism import deterministic


def _gather_gradient() -> str:
    """Hash of the gradient of ``sum(w * x[faces])`` wrt ``x``: what the backward pass of
    ``vertices[faces]`` computes, at a body mesh's size (above torch's GRAIN_SIZE, where
    its CPU scatter goes parallel)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(14000, 3, generator=g).requires_grad_(True)
    faces = torch.randint(0, 14000, (27420, 3), generator=g)
    w = torch.randn(27420, 3, 3, generator=g)
    (x[faces] * w).sum().backward()
    return hashlib.sha256(x.grad.numpy().tobytes()).hexdigest()


def test_gather_gradient_is_bit_identical_with_two_threads(two_threads):
    with deterministic():
        hashes = {_gather_gradient() for _ in range(10)}
    assert len(hashes) == 1


def test_restores_the_callers_setting():
    import torch.utils.deterministic as det

    assert not torch.are_deterministic_algorithms_enabled()
    with deterministic():
        assert torch.are_deterministic_algorithms_enabled()
        assert not det.fill_uninitialized_memory
    assert not torch.are_deterministic_algorithms_enabled()
    assert det.fill_uninitialized_memory
    torch.use_deterministic_algorithms(True)
    try:
        with deterministic():
            pass
        assert torch.are_deterministic_algorithms_enabled()
        assert not torch.is_deterministic_algorithms_warn_only_enabled()
    finally:
        torch.use_deterministic_algorithms(False)


def test_decorates_a_function():
    @deterministic()
    def inside() -> bool:
        return torch.are_deterministic_algorithms_enabled()

    assert inside() and inside()
    assert not torch.are_deterministic_algorithms_enabled()
