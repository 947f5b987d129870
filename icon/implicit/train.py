"""Training the implicit function on the synthetic shards.

Each training row is one occupancy sample of one subject seen in one view: its ICON
feature (ground-truth body, ground-truth clothed normal maps of that view) and its
inside/outside label. The loss is the paper's: mean squared error between the predicted
occupancy and the label. Adam, fixed seeds, progress and validation in the log, a
loss-curve PNG, resumable checkpoints (written atomically); CPU by default, CUDA when
present.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch

from icon.implicit.features import NUM_FEATURES, BodyFeatures, View
from icon.implicit.model import WIDTHS, ImplicitMLP
from icon.io import atomic_path, write_json

log = logging.getLogger(__name__)

#: the checkpoint shipped with the package (see icon/implicit/weights/README.md)
PACKAGED_CHECKPOINT = Path(__file__).with_name("weights") / "implicit.pt"
CHECKPOINT_FORMAT = 1


@dataclasses.dataclass
class TrainSettings:
    steps: int = 3000
    batch_size: int = 8192
    lr: float = 1e-3
    lr_final: float = 1e-4
    seed: int = 0
    val_every: int = 250
    use_body_normal: bool = True  # False: the paper's "w/o F_n^b" ablation

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def shard_features(shard_paths, *, use_body_normal: bool = True, body=None,
                   max_views: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(M, 7) float32 features and (M,) float32 labels of every sample in the shards."""
    from icon.body import BodyParams, load_body_model
    from icon.render.camera import OrthoCamera
    from icon.synth.shards import Shard

    body = body if body is not None else load_body_model("anny")
    faces = body.faces.numpy()
    feats, labels = [], []
    for path in shard_paths:
        shard = Shard(path)
        by_subject: dict[int, list[int]] = {}
        for i, meta in enumerate(shard.manifest["samples"]):
            by_subject.setdefault(meta["subject"], []).append(i)
        for s, samples in by_subject.items():
            meta = shard.manifest["subjects"][s]
            params = BodyParams.from_numpy({k: np.asarray(v) for k, v in
                                            meta["body_params"].items()}, dtype=body.dtype)
            with torch.no_grad():
                verts = body(params).vertices[0].numpy()
            sub = shard.subject(s)
            extractor = BodyFeatures(verts, faces)
            cp = extractor.query.closest(sub["occ_points"], sign=True)
            for i in samples[:max_views]:
                sample = shard.sample(i)
                view = View.from_encoded(OrthoCamera.from_dict(sample["meta"]["camera"]),
                                         sample["normal_front"], sample["normal_back"])
                feats.append(extractor.from_closest(sub["occ_points"], cp, view,
                                                    use_body_normal=use_body_normal))
                labels.append(sub["occ_inside"].astype(np.float32))
        shard.close()
    if not feats:
        raise ValueError(f"no samples in {list(map(str, shard_paths))}")
    return np.concatenate(feats), np.concatenate(labels)


def _metrics(model, feats: torch.Tensor, labels: torch.Tensor) -> dict[str, float]:
    with torch.no_grad():
        pred = torch.cat([model(f) for f in feats.split(65536)])
    inside, truth = pred > 0.5, labels > 0.5
    iou = (inside & truth).sum().item() / max((inside | truth).sum().item(), 1)
    return {"mse": float(((pred - labels) ** 2).mean()), "accuracy":
            float((inside == truth).float().mean()), "iou": iou}


def train_implicit(train_shards, val_shards, out_dir: str | Path,
                   settings: TrainSettings | None = None, device: str | None = None) -> Path:
    """Train (or resume) and write ``out_dir/implicit.pt``, ``log.jsonl``, ``loss.png``."""
    s = settings or TrainSettings()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    t0 = time.perf_counter()
    x, y = shard_features(train_shards, use_body_normal=s.use_body_normal)
    xv, yv = shard_features(val_shards, use_body_normal=s.use_body_normal)
    log.info("features: %d train rows, %d val rows (%.1f s)", len(x), len(xv),
             time.perf_counter() - t0)
    x, y = torch.from_numpy(x).to(device), torch.from_numpy(y).to(device)
    xv, yv = torch.from_numpy(xv).to(device), torch.from_numpy(yv).to(device)
    model = ImplicitMLP().to(device)
    opt = torch.optim.Adam(model.parameters(), lr=s.lr)
    gamma = (s.lr_final / s.lr) ** (1.0 / max(s.steps, 1))
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma)
    ckpt_path, start, history = out_dir / "implicit.pt", 0, []
    if ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location=device, weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start, history = ckpt["step"], ckpt["history"]
        rng = np.random.default_rng([s.seed, start])
        log.info("resumed at step %d", start)
    for step in range(start, s.steps):
        idx = torch.from_numpy(rng.integers(0, len(x), s.batch_size)).to(device)
        loss = ((model(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if (step + 1) % s.val_every == 0 or step + 1 == s.steps:
            val = _metrics(model, xv, yv)
            history.append({"step": step + 1, "train_mse": float(loss), **{f"val_{k}": v
                            for k, v in val.items()}, "seconds": time.perf_counter() - t0})
            log.info("step %d/%d train mse %.4f val mse %.4f acc %.4f iou %.4f", step + 1,
                     s.steps, float(loss), val["mse"], val["accuracy"], val["iou"])
            _save(ckpt_path, model, opt, sched, step + 1, history, s, len(x))
    _loss_png(history, out_dir / "loss.png")
    write_json(out_dir / "history.json", history)
    return ckpt_path


def _save(path, model, opt, sched, step, history, settings, rows) -> None:
    payload = {"format": CHECKPOINT_FORMAT, "model": model.state_dict(),
               "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "step": step,
               "history": history, "settings": settings.as_dict(), "train_rows": rows,
               "in_dim": NUM_FEATURES, "widths": list(WIDTHS)}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def _loss_png(history, path) -> None:
    import cv2

    from icon.io import write_image

    h, w = 300, 500
    img = np.full((h, w, 3), 255, np.uint8)
    if len(history) >= 2:
        steps = np.array([r["step"] for r in history], float)
        for key, color in (("train_mse", (40, 90, 200)), ("val_mse", (220, 80, 40))):
            v = np.log10(np.maximum([r[key] for r in history], 1e-6))
            lo, hi = v.min() - 0.1, v.max() + 0.1
            pts = np.stack([40 + (steps - steps[0]) / max(np.ptp(steps), 1) * (w - 60),
                            h - 30 - (v - lo) / max(hi - lo, 1e-6) * (h - 60)], 1)
            cv2.polylines(img, [pts.astype(np.int32)], False, color, 2, cv2.LINE_AA)
        cv2.putText(img, "log10 MSE: train (blue), val (orange) vs step", (10, 18),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    write_image(path, img)


def load_implicit(path: str | Path | None = None, device: str = "cpu") -> ImplicitMLP:
    """The trained implicit function (default: the checkpoint shipped with the package)."""
    path = Path(path) if path is not None else PACKAGED_CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no implicit-function checkpoint; train one with "
            "`snakemake train_implicit` (see icon/implicit/weights/README.md)")
    ckpt = torch.load(path, map_location=device, weights_only=False)
    if ckpt.get("format") != CHECKPOINT_FORMAT or ckpt.get("in_dim") != NUM_FEATURES or \
            tuple(ckpt.get("widths", ())) != WIDTHS:
        raise ValueError(f"{path}: checkpoint does not match this version of the implicit "
                         f"function (format {ckpt.get('format')}, in_dim {ckpt.get('in_dim')},"
                         f" widths {ckpt.get('widths')}); retrain it")
    model = ImplicitMLP().to(device)
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model


def read_history(path: str | Path) -> list[dict]:
    return json.loads(Path(path).read_text())
