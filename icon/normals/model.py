"""The clothed-normal networks G_front and G_back: one compact U-Net design, two weight sets.

Input (per side), at the image resolution (512^2 by default), batched:

- ``rgb``: (B, 3, H, W) float32 in [0, 1], the person crop;
- ``mask``: (B, 1, H, W) float32 in {0, 1}, the person mask (the RGB is masked by it);
- ``body``: (B, 3, H, W) float32, the body's normal map of that side (unit normals in the
  front camera frame, :mod:`icon.render.camera`; zeros off the body). Absent in the
  ablation without the body prior (the paper's ICON_N-dagger).

Output: (B, 3, H, W) unit normals in the front camera frame, zeros outside ``mask``.

Why this design and not the paper's
-----------------------------------
The paper uses pix2pixHD's global generator (a 7x7 stem at full resolution, 4
down-samplings, 9 residual blocks at 64 channels). On 2 CPU cores that costs ~1.3 s per
256^2 forward pass at its full width and 350 ms per 512^2 pass even at width 16
(``../shared/STACK.md``); two of them must run in 500 ms at 512^2 here. So:

1. **Space-to-depth in and out.** The 512^2 input is rearranged into 256^2 x 28 channels
   (``pixel_unshuffle``) and the output is predicted as 256^2 x 12 and rearranged back
   (``pixel_shuffle``). No convolution runs at full resolution, yet every input pixel is
   seen and every output pixel is predicted on its own (no bilinear up-sampling blur).
2. **A U-Net with skip connections** (4 down-samplings below 256^2, as the paper's 4):
   normals are a per-pixel, edge-aligned quantity, and skips carry the image's edges
   straight to the decoder, which residual bottlenecks alone do not.
3. **Width where the pixels are few**: 16 channels at 256^2 growing to 128 at 16^2, and
   two residual blocks at 32^2 (receptive field > 300 px at 512^2, enough to relate a
   wrinkle to the whole torso and, for the back, to the body's silhouette).

About 3 GMAC and 1.2 M parameters per network at 512^2 (4.7 MB in float32).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from icon import weights

#: version of the checkpoint layout written by training and read by prediction
CHECKPOINT_FORMAT = 1
#: the packaged checkpoints by variant (see icon/normals/weights/README.md)
PACKAGED = {"prior": weights.NORMALS, "noprior": weights.NORMALS_NOPRIOR}

#: channels per level: 256^2, 128^2, 64^2, 32^2, 16^2 (for a 512^2 input)
WIDTHS = (16, 32, 64, 96, 128)
#: the space-to-depth factor of the stem and the head
SHUFFLE = 2


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
                         nn.GroupNorm(_groups(c_out), c_out), nn.SiLU(inplace=True))


def _groups(c: int) -> int:
    return 4 if c % 4 == 0 else 1


def unit_normals(x: torch.Tensor, dim: int = 1, eps: float = 1e-6) -> torch.Tensor:
    """``x / max(|x|, eps)`` along ``dim``: ``F.normalize``'s answer (to float rounding),
    as a sum of squares. Why: on the CPU, torch's vector norm over a dimension that is not
    the innermost one is pathologically slow (torch 2.13: a (2, 3, 512, 512) map over
    dim 1 takes 87 ms, the sum of squares 2 ms, for the same numbers). The clamp comes
    before the square root so that a zero vector's gradient is 0, not NaN."""
    return x / x.square().sum(dim, keepdim=True).clamp(min=eps * eps).sqrt()


class _Residual(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.a = _conv(c, c)
        self.b = nn.Sequential(nn.Conv2d(c, c, 3, padding=1, bias=False),
                               nn.GroupNorm(_groups(c), c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.silu(x + self.b(self.a(x)))


class NormalNet(nn.Module):
    """One of G_front / G_back (see the module docstring).

    Args:
        use_body: take the body normal map as input (False: the ablation without it).
        widths: channels per level (:data:`WIDTHS`).
    """

    def __init__(self, use_body: bool = True, widths: tuple[int, ...] = WIDTHS):
        super().__init__()
        self.use_body = bool(use_body)
        self.widths = tuple(widths)
        c_in = (3 + 1 + (3 if use_body else 0)) * SHUFFLE**2
        w = self.widths
        self.enc = nn.ModuleList([nn.Sequential(_conv(c_in, w[0]), _conv(w[0], w[0]))])
        for i in range(1, len(w)):
            blocks = [_conv(w[i - 1], w[i], stride=2), _conv(w[i], w[i])]
            if i == len(w) - 2:
                blocks += [_Residual(w[i]), _Residual(w[i])]
            self.enc.append(nn.Sequential(*blocks))
        self.dec = nn.ModuleList([_conv(w[i + 1] + w[i], w[i]) for i in range(len(w) - 1)])
        self.head = nn.Conv2d(w[0], 3 * SHUFFLE**2, 3, padding=1)

    @property
    def multiple(self) -> int:
        """Input sides must be multiples of this."""
        return SHUFFLE * 2 ** (len(self.widths) - 1)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor,
                body: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 3, H, W) unit normals inside ``mask`` (see the module docstring)."""
        if rgb.ndim != 4 or rgb.shape[1] != 3 or mask.shape[1:2] != (1,):
            raise ValueError(f"expected rgb (B,3,H,W) and mask (B,1,H,W), got "
                             f"{tuple(rgb.shape)} and {tuple(mask.shape)}")
        h, w = rgb.shape[-2:]
        if h % self.multiple or w % self.multiple:
            raise ValueError(f"image sides must be multiples of {self.multiple}, got {h}x{w}")
        parts = [rgb * mask * 2.0 - mask, mask]  # masked RGB in [-1, 1], 0 off the person
        if self.use_body:
            if body is None:
                raise ValueError("this network takes the body normal map: pass `body`")
            parts.append(body)
        # channels-last: oneDNN's convolutions on the CPU are about 1.6x faster in it
        # (one 512^2 pass, batch 2: 553 -> 349 ms on one thread, 404 -> 235 on two; the
        # outputs agree to 3e-5); every layer keeps the layout of its input
        x = F.pixel_unshuffle(torch.cat(parts, 1), SHUFFLE).contiguous(
            memory_format=torch.channels_last)
        skips = []
        for block in self.enc:
            x = block(x)
            skips.append(x)
        x = skips.pop()
        for block in reversed(self.dec):
            skip = skips.pop()
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, skip], 1))
        n = F.pixel_shuffle(self.head(x), SHUFFLE).float().contiguous()
        return unit_normals(n) * mask


class NormalPair(nn.Module):
    """G_front and G_back together (separate weights), as the checkpoint stores them."""

    def __init__(self, use_body: bool = True, widths: tuple[int, ...] = WIDTHS):
        super().__init__()
        self.front = NormalNet(use_body, widths)
        self.back = NormalNet(use_body, widths)

    @property
    def use_body(self) -> bool:
        return self.front.use_body

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor, body_front: torch.Tensor | None = None,
                body_back: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Front and back clothed normal maps, each (B, 3, H, W)."""
        return self.front(rgb, mask, body_front), self.back(rgb, mask, body_back)
