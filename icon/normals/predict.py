"""Inference with the trained normal networks.

Typical use::

    g = load_normals()                      # the packaged G_front / G_back
    front, back = predict_normals(g, rgb, mask, body_front, body_back)

Arrays in and out are numpy, one image: ``rgb`` (H, W, 3) uint8, ``mask`` (H, W) bool,
body normal maps (H, W, 3) float32 unit normals (front camera frame, zeros off the body;
decode encoded PNGs with :func:`icon.render.camera.decode_normals`). Outputs: (H, W, 3)
float32 unit normals inside the mask, zeros outside. H and W must be multiples of
``NormalNet.multiple`` (32); the pipeline's crops are 512^2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from icon.device import autocast
from icon.normals.model import (
    CHECKPOINT_FORMAT,
    PACKAGED,
    WIDTHS,
    NormalNet,
    NormalPair,
    unit_normals,
)
from icon.render.raycast import RayCaster


def load_normals(path: str | Path | None = None, *, variant: str = "prior",
                 device: str = "cpu") -> NormalPair:
    """A trained :class:`NormalPair` (default: the packaged checkpoint of ``variant``,
    "prior" or "noprior"), in eval mode."""
    if path is None:
        if variant not in PACKAGED:
            raise ValueError(f"variant must be one of {sorted(PACKAGED)}, not {variant!r}")
        path = PACKAGED[variant]
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no normal-network checkpoint; train one with `snakemake train_normals` "
            "(see icon/normals/weights/README.md)")
    ckpt = torch.load(path, map_location=device, weights_only=False)
    if ckpt.get("format") != CHECKPOINT_FORMAT or ckpt.get("kind") != "NormalPair" or \
            tuple(ckpt.get("widths", ())) != WIDTHS:
        raise ValueError(f"{path}: not a normal-network pair of this version (format "
                         f"{ckpt.get('format')}, kind {ckpt.get('kind')}, widths "
                         f"{ckpt.get('widths')}); retrain it with `snakemake train_normals`")
    net = NormalPair(use_body=bool(ckpt["use_body"])).to(device)
    net.load_state_dict(ckpt["model"])
    net.eval()
    return net


def _tensor(image: np.ndarray, device) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(np.moveaxis(image, -1, 0)))[None].to(device)


def mirror_maps(x: torch.Tensor, normals: bool = False) -> torch.Tensor:
    """(B, C, H, W) images or maps mirrored left to right; ``normals``: (B, 3, H, W) unit
    normals in the camera frame, whose x component (image right) is negated as well."""
    x = torch.flip(x, dims=(-1,))
    if normals:
        x = torch.cat([-x[:, :1], x[:, 1:]], 1)
    return x


@torch.no_grad()
def predict_normals_torch(net: NormalPair, rgb: torch.Tensor, mask: torch.Tensor,
                          body_front: torch.Tensor | None, body_back: torch.Tensor | None,
                          precision: str = "fp32",
                          mirror: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched tensors in and out, as :meth:`NormalPair.forward` (no gradients).

    ``mirror``: also predict from the mirrored inputs (image, mask and body maps flipped
    left to right, the normals' x negated), mirror that prediction back and average the
    two unit normals per pixel (renormalised). The networks were trained with random
    flips, so both are predictions of the same map whose errors partly differ; it costs a
    second pass (the two run as one batch)."""
    device = str(rgb.device)
    n = rgb.shape[0]
    if mirror:
        rgb = torch.cat([rgb, mirror_maps(rgb)])
        mask = torch.cat([mask, mirror_maps(mask)])
        body_front, body_back = (None if b is None else torch.cat([b, mirror_maps(b, True)])
                                 for b in (body_front, body_back))
    with autocast(device, precision):
        front, back = net(rgb, mask, body_front, body_back)
    front, back = front.float(), back.float()
    if mirror:
        front, back = (unit_normals(m[:n] + mirror_maps(m[n:], True)) * mask[:n]
                       for m in (front, back))
    return front, back


def predict_normals(net: NormalPair, rgb: np.ndarray, mask: np.ndarray,
                    body_front: np.ndarray | None = None, body_back: np.ndarray | None = None,
                    precision: str = "fp32", mirror: bool = False
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Clothed normal maps front and back of one image (see the module docstring;
    ``mirror``: see :func:`predict_normals_torch`)."""
    h, w = mask.shape
    if rgb.shape != (h, w, 3):
        raise ValueError(f"rgb has shape {rgb.shape}, the mask {mask.shape}")
    if net.use_body and (body_front is None or body_back is None):
        raise ValueError("these networks take the body's normal maps: pass body_front/back")
    device = next(net.parameters()).device
    t_rgb = _tensor(rgb.astype(np.float32) / 255.0, device)
    t_mask = torch.from_numpy(mask.astype(np.float32))[None, None].to(device)
    bodies = [None if b is None else _tensor(b.astype(np.float32), device)
              for b in (body_front, body_back)]
    front, back = predict_normals_torch(net, t_rgb, t_mask, *bodies, precision=precision,
                                        mirror=mirror)
    return (np.moveaxis(front[0].cpu().numpy(), 0, -1), np.moveaxis(back[0].cpu().numpy(), 0, -1))


def predict_from_body(net: NormalPair, rgb: np.ndarray, mask: np.ndarray,
                      body_vertices: np.ndarray, faces: np.ndarray, camera,
                      precision: str = "fp32", mirror: bool = False
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`predict_normals` with the body's normal maps ray-cast here: ``body_vertices``
    (V, 3) body frame, metres, seen through ``camera`` (an
    :class:`~icon.render.camera.OrthoCamera`) at the image's resolution."""
    front, back = RayCaster(body_vertices, faces, size=mask.shape[0]).render_pair(camera)
    return predict_normals(net, rgb, mask, front.normal, back.normal, precision=precision,
                           mirror=mirror)


__all__ = ["NormalNet", "NormalPair", "load_normals", "predict_from_body", "predict_normals",
           "predict_normals_torch", "mirror_maps"]
