"""A global-encoder baseline in the spirit of the paper's PIFu*: pixel-aligned image
features plus the point's depth, fed to the same MLP as ICON's local features.

ICON's claim (Sec. 4.2, Tab. 1) is that features local to the body (signed distance,
body normal, clothed normal) generalise to unseen poses better than features an image
encoder computes from the whole image. To test it on our data this module keeps
everything of :mod:`icon.implicit` except the feature:

- **Encoder** (:class:`ImageEncoder`): a small U-Net (4 stride-2 levels below the input,
  skips, GroupNorm + SiLU) on the masked image and the mask, (B, 4, 256, 256) in [0, 1]
  (the 512^2 crop resized), giving a (B, :data:`FEATURE_CHANNELS`, 128, 128) feature map:
  PIFu's stacked hourglass gives 256 channels at 128^2 for 512^2 input; we use fewer
  channels to train on 2 CPU cores.
- **Point feature**: the feature map sampled bilinearly at the point's projection
  (:func:`sample_pixel_features`, pixel-aligned: a point that projects into feature
  pixel (c, r) at its centre reads exactly that pixel), concatenated with the point's
  depth, its NDC z (camera frame, towards the viewer; the person spans about [-1, 1]).
- **MLP**: :class:`icon.implicit.model.ImplicitMLP` with the same widths
  (512, 256, 128), the input concatenated to every layer, sigmoid occupancy; only its
  input width differs (``FEATURE_CHANNELS + 1`` instead of 7).
- **Training** (:func:`train_global`): the same occupancy samples, labels, MSE loss,
  Adam and learning-rate schedule as :func:`icon.implicit.train.train_implicit`; a
  batch is ``views_per_batch`` views x ``batch_size / views_per_batch`` points, so the
  number of points per step equals the packaged implicit function's.
- **Reconstruction** (:func:`reconstruct_global`): the same coarse-to-fine extraction
  (:func:`icon.geometry.surface.extract_surface`) at the same resolution, over the
  camera's NDC cube (this baseline has no body to bound the box), the same one-view
  visual hull (a point outside the mask is outside) and largest connected piece.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from icon import weights
from icon.device import pick_device
from icon.geometry.surface import extract_surface
from icon.image import bilinear
from icon.implicit.model import WIDTHS, ImplicitMLP
from icon.implicit.reconstruct import largest_component
from icon.implicit.train import occupancy_metrics
from icon.io import write_json
from icon.plots import curve_png
from icon.render.camera import OrthoCamera, ndc_to_pixel
from icon.synth.shards import Shard
from icon.training import adam_exponential, resume_checkpoint, save_checkpoint

log = logging.getLogger(__name__)

#: channels of the pixel-aligned feature map
FEATURE_CHANNELS = 32
#: the encoder's input resolution (the 512^2 crop is resized to it)
INPUT_SIZE = 256
#: encoder channels at 128^2, 64^2, 32^2, 16^2 (for a 256^2 input)
ENCODER_WIDTHS = (16, 32, 64, 96)
PACKAGED_GLOBAL = weights.GLOBAL
GLOBAL_FORMAT = 1


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
                         nn.GroupNorm(4, c_out), nn.SiLU(inplace=True))


class ImageEncoder(nn.Module):
    """(B, 4, S, S) masked RGB + mask in [0, 1] -> (B, C, S/2, S/2) feature map."""

    def __init__(self, channels: int = FEATURE_CHANNELS, widths=ENCODER_WIDTHS):
        super().__init__()
        w = tuple(widths)
        self.down = nn.ModuleList([nn.Sequential(_conv(4 if i == 0 else w[i - 1], w[i], 2),
                                                 _conv(w[i], w[i])) for i in range(len(w))])
        self.up = nn.ModuleList([_conv(w[i + 1] + w[i], w[i])
                                 for i in reversed(range(len(w) - 1))])
        self.head = nn.Conv2d(w[0], channels, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        skips = []
        h = image
        for block in self.down:
            h = block(h)
            skips.append(h)
        for block, skip in zip(self.up, reversed(skips[:-1]), strict=True):
            h = F.interpolate(h, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            h = block(torch.cat([h, skip], dim=1))
        return self.head(h)


def sample_pixel_features(fmap: torch.Tensor, ndc: torch.Tensor) -> torch.Tensor:
    """Pixel-aligned features: (B, C, h, w) maps sampled at (B, P, 2+) NDC x, y -> (B, P, C).

    NDC x right, y up, [-1, 1] spanning the image's outer pixel edges (as
    :func:`icon.render.camera.ndc_to_pixel`), so feature pixel (c, r) is read exactly at
    its centre; bilinear in between, clamped at the border.
    """
    grid = torch.stack([ndc[..., 0], -ndc[..., 1]], dim=-1)[:, None]  # (B, 1, P, 2)
    out = F.grid_sample(fmap, grid, mode="bilinear", padding_mode="border",
                        align_corners=False)
    return out[:, :, 0].transpose(1, 2)


class GlobalImplicit(nn.Module):
    """Encoder + MLP; :meth:`forward` maps images and NDC points to occupancy."""

    def __init__(self, channels: int = FEATURE_CHANNELS):
        super().__init__()
        self.channels = channels
        self.encoder = ImageEncoder(channels)
        self.mlp = ImplicitMLP(in_dim=channels + 1, widths=WIDTHS)

    def point_features(self, fmap: torch.Tensor, ndc: torch.Tensor) -> torch.Tensor:
        """(B, P, C + 1): pixel-aligned feature and the point's depth (NDC z)."""
        return torch.cat([sample_pixel_features(fmap, ndc), ndc[..., 2:3]], dim=-1)

    def forward(self, image: torch.Tensor, ndc: torch.Tensor) -> torch.Tensor:
        """image (B, 4, S, S) in [0, 1]; ndc (B, P, 3) camera NDC -> (B, P) occupancy."""
        f = self.point_features(self.encoder(image), ndc)
        return self.mlp(f.reshape(-1, f.shape[-1])).reshape(f.shape[:2])


def encoder_input(rgb: np.ndarray, mask: np.ndarray, size: int = INPUT_SIZE) -> np.ndarray:
    """(4, size, size) uint8: the masked RGB (H, W, 3) uint8 and the mask (H, W) bool,
    resized (area averaging)."""
    m = np.asarray(mask, bool)
    x = np.concatenate([np.asarray(rgb) * m[..., None], m[..., None] * 255], -1).astype(np.uint8)
    if x.shape[0] != size:
        x = cv2.resize(x, (size, size), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def shard_views(shard_paths, view_stride: int = 1, size: int = INPUT_SIZE):
    """Every (subject, view) of the shards: images (N, 4, S, S) uint8, occupancy points in
    each view's NDC (N, P, 3) float32 and labels (N, P) uint8 (the same samples and
    subjects :func:`icon.implicit.train.shard_features` uses, view for view)."""
    images, points, labels = [], [], []
    for path in shard_paths:
        shard = Shard(path)
        by_subject: dict[int, list[int]] = {}
        for i, meta in enumerate(shard.manifest["samples"]):
            by_subject.setdefault(meta["subject"], []).append(i)
        for s, samples in by_subject.items():
            sub = shard.subject(s)
            for i in samples[::view_stride]:
                sample = shard.sample(i)
                camera = OrthoCamera.from_dict(sample["meta"]["camera"])
                images.append(encoder_input(sample["rgb"], sample["mask"], size))
                points.append(camera.to_ndc(sub["occ_points"].astype(np.float64))
                              .astype(np.float32))
                labels.append(sub["occ_inside"].astype(np.uint8))
        shard.close()
    if not images:
        raise ValueError(f"no samples in {list(map(str, shard_paths))}")
    return np.stack(images), np.stack(points), np.stack(labels)


@dataclasses.dataclass
class GlobalTrainSettings:
    steps: int = 2000
    batch_size: int = 8192  # points per step (as the packaged implicit function)
    views_per_batch: int = 4
    lr: float = 1e-3
    lr_final: float = 1e-4
    seed: int = 0
    val_every: int = 250
    view_stride: int = 1
    threads: int | None = None  # torch CPU threads (None: leave torch's default)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _to_image(x: np.ndarray, device: str) -> torch.Tensor:
    return torch.from_numpy(x).to(device).float() / 255.0


def _val_metrics(model, images, points, labels, device) -> dict[str, float]:
    preds = []
    with torch.no_grad():
        for k in range(0, len(images), 4):
            preds.append(model(_to_image(images[k:k + 4], device),
                               torch.from_numpy(points[k:k + 4]).to(device)).reshape(-1))
    return occupancy_metrics(torch.cat(preds), torch.from_numpy(labels).float().reshape(-1))


def train_global(train_shards, val_shards, out_dir: str | Path,
                 settings: GlobalTrainSettings | None = None,
                 device: str | None = None) -> Path:
    """Train (or resume) and write ``out_dir/global.pt``, ``history.json``, ``loss.png``."""
    s = settings or GlobalTrainSettings()
    if s.batch_size % s.views_per_batch:
        raise ValueError("batch_size must be a multiple of views_per_batch")
    if s.threads:
        torch.set_num_threads(s.threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = pick_device(device)
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    t0 = time.perf_counter()
    images, points, labels = shard_views(train_shards, s.view_stride)
    v_images, v_points, v_labels = shard_views(val_shards, s.view_stride)
    log.info("data: %d train views, %d val views, %d points each (%.1f s)", len(images),
             len(v_images), points.shape[1], time.perf_counter() - t0)
    model = GlobalImplicit().to(device)
    opt, sched = adam_exponential(model, s.lr, s.lr_final, s.steps)
    ckpt_path, start, history = out_dir / "global.pt", 0, []
    resumed = resume_checkpoint(ckpt_path, model, opt, sched, device,
                                settings=s.as_dict())
    if resumed is not None:
        start, history = resumed
        rng = np.random.default_rng([s.seed, start])
        log.info("resumed at step %d", start)
    per_view = s.batch_size // s.views_per_batch
    t_train = time.perf_counter()
    for step in range(start, s.steps):
        model.train()
        views = rng.integers(0, len(images), s.views_per_batch)
        idx = rng.integers(0, points.shape[1], (s.views_per_batch, per_view))
        pts = torch.from_numpy(points[views[:, None], idx]).to(device)
        lab = torch.from_numpy(labels[views[:, None], idx]).to(device).float()
        loss = ((model(_to_image(images[views], device), pts) - lab) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if (step + 1) % s.val_every == 0 or step + 1 == s.steps:
            model.eval()
            val = _val_metrics(model, v_images, v_points, v_labels, device)
            history.append({"step": step + 1, "train_mse": float(loss.detach()),
                            **{f"val_{k}": v for k, v in val.items()},
                            "seconds": time.perf_counter() - t0})
            log.info("step %d/%d train mse %.4f val mse %.4f acc %.4f iou %.4f (%.2f s/step)",
                     step + 1, s.steps, float(loss.detach()), val["mse"], val["accuracy"],
                     val["iou"], (time.perf_counter() - t_train) / (step + 1 - start))
            save_checkpoint(ckpt_path, {
                "format": GLOBAL_FORMAT, "model": model.state_dict(),
                "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                "step": step + 1, "history": history, "settings": s.as_dict(),
                "channels": model.channels, "input_size": INPUT_SIZE})
    curve_png(history, {"train": "train_mse", "val": "val_mse"}, out_dir / "loss.png",
              title="MSE")
    write_json(out_dir / "history.json", history)
    return ckpt_path


def load_global(path: str | Path | None = None, device: str = "cpu") -> GlobalImplicit:
    """The trained baseline (default: the packaged ``weights/global.pt``)."""
    path = Path(path) if path is not None else PACKAGED_GLOBAL
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no global-encoder checkpoint; train one with "
                                "icon.implicit.global_model.train_global (see "
                                "icon/implicit/weights/README.md)")
    ckpt = torch.load(path, map_location=device, weights_only=False)
    if ckpt.get("format") != GLOBAL_FORMAT or ckpt.get("input_size") != INPUT_SIZE:
        raise ValueError(f"{path}: not a global-encoder checkpoint of this version")
    model = GlobalImplicit(ckpt["channels"]).to(device)
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model


def reconstruct_global(model: GlobalImplicit, rgb: np.ndarray, mask: np.ndarray, camera, *,
                       resolution: int = 256, batch_size: int = 2**18):
    """Mesh the person of one image (H, W, 3) uint8 with mask (H, W) bool, seen by
    ``camera`` (:class:`~icon.render.camera.OrthoCamera`); vertices in the body frame,
    metres (:class:`~icon.geometry.surface.SurfaceResult`)."""
    device = next(model.parameters()).device
    image = _to_image(encoder_input(rgb, mask)[None], device)
    with torch.no_grad():
        fmap = model.encoder(image)
    hull = np.asarray(mask, np.float32)[..., None]
    size = hull.shape[0]

    def field(ndc: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            f = model.point_features(fmap, torch.from_numpy(ndc.astype(np.float32))[None])
            occ = model.mlp(f[0]).cpu().numpy()
        in_hull = bilinear(hull, ndc_to_pixel(ndc.astype(np.float64), size))[:, 0] > 0.5
        return np.where(in_hull, occ, 0.0).astype(np.float32)

    result = extract_surface(field, -np.ones(3), np.ones(3), resolution=resolution,
                             coarse_resolution=resolution // 8, level=0.5, inside="above",
                             batch_size=batch_size)
    vertices = camera.from_ndc(result.vertices.astype(np.float64)).astype(np.float32)
    return largest_component(dataclasses.replace(result, vertices=vertices))
