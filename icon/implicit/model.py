"""The implicit function: an MLP from ICON's local feature to occupancy.

As in the paper: 7 -> 512 -> 256 -> 128 -> 1, with the input feature concatenated again
to the input of every inner layer, LeakyReLU activations and a sigmoid output
(occupancy in [0, 1], the surface at 0.5). About 170 k multiply-adds per point. With the
two silhouette channels of :mod:`icon.implicit.features` the input is 9-d (the packaged
function).
"""

from __future__ import annotations

import torch
from torch import nn

from icon.implicit.features import NUM_FEATURES, feature_names

WIDTHS = (512, 256, 128)


class ImplicitMLP(nn.Module):
    """Occupancy from (N, 7) features; see the module docstring."""

    def __init__(self, in_dim: int = NUM_FEATURES, widths: tuple[int, ...] = WIDTHS):
        super().__init__()
        self.in_dim = in_dim
        self.widths = tuple(widths)
        dims = [in_dim, *widths]
        self.layers = nn.ModuleList(
            nn.Linear(dims[i] + (in_dim if i > 0 else 0), dims[i + 1]) for i in range(len(widths)))
        self.out = nn.Linear(widths[-1] + in_dim, 1)
        self.act = nn.LeakyReLU(0.1)

    @property
    def silhouette(self) -> bool:
        """Whether the function reads the two silhouette channels (9-d input)."""
        return self.in_dim == len(feature_names(silhouette=True))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(N, in_dim) -> (N,) occupancy in [0, 1]."""
        h = self.act(self.layers[0](features))
        for layer in self.layers[1:]:
            h = self.act(_skip_linear(layer, h, features))
        return torch.sigmoid(_skip_linear(self.out, h, features)).squeeze(-1)


def _skip_linear(layer: nn.Linear, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``layer(torch.cat([h, x], -1))`` for (N, k) ``h`` and (N, d) ``x``, without making
    the concatenation: the products with the weight's two column blocks (the same sums,
    float rounding aside; the reconstruction's network 0.59 -> 0.51 s a frame)."""
    k = h.shape[-1]
    return torch.addmm(layer.bias, h, layer.weight[:, :k].T).addmm_(x, layer.weight[:, k:].T)
