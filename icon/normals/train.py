"""Training G_front and G_back (and their ablations) on the synthetic shards.

One run trains, on the same batches:

- ``prior``: the two networks with the body normal input (what the pipeline uses);
- ``noprior``: the same design without the body input (the paper's ICON_N-dagger), when
  ``settings.noprior`` — so the ablation sees exactly the same data, steps and seeds;
- ``l1``: a front network with the body input trained with L1 alone, for the first
  ``settings.l1_control_steps`` steps, when that is > 0: the control that shows what the
  gradient (perceptual substitute) loss changes. Its validation rows sit next to the
  ``prior`` front network's at the same step; the learning rate is constant over that
  span (see :func:`lr_at`), so the comparison is like for like.

Loss per network: masked L1 + ``detail_weight`` x :func:`icon.normals.losses.detail_loss`.
Adam; constant learning rate for the first 70% of the steps, then a cosine decay to
``lr_final``. Validation every ``val_every`` steps on whole 512^2 validation images with
*perturbed* bodies (what inference sees): mean angular error per side and variant, the
body-copy baseline, and a grid image (input | body normals | predicted | ground truth).
Resumable (``checkpoint.pt`` in the train folder, atomic, see :mod:`icon.training`: it
holds the batch stream's random state and the running train losses, so a resumed run ends
with the weights of an uninterrupted one, bit for bit at a fixed thread count), seeded, CPU
by default and CUDA when present, bfloat16 autocast where the hardware has it
(``precision``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from icon.device import autocast, pick_device
from icon.io import atomic_path, write_image, write_json
from icon.normals.data import Augment, Batches, Samples, decode_maps, load_samples
from icon.normals.losses import (
    angular_error_deg,
    detail_loss,
    gradient_energy_ratio,
    gradient_error,
    masked_l1,
    masked_sq,
)
from icon.normals.model import CHECKPOINT_FORMAT, SHUFFLE, WIDTHS, NormalNet, NormalPair
from icon.plots import curve_png
from icon.training import (
    CHECKPOINT_NAME,
    fingerprint_arrays,
    load_resumable,
    rng_state,
    save_checkpoint,
    set_rng_state,
)

log = logging.getLogger(__name__)

#: the packaged checkpoints (see icon/normals/weights/README.md)
WEIGHTS_DIR = Path(__file__).with_name("weights")


@dataclasses.dataclass
class TrainSettings:
    steps: int = 1500
    batch_size: int = 8
    crop: int = 256
    lr: float = 1e-3
    lr_final: float = 5e-5
    detail_weight: float = 2.0
    perturb_prob: float = 0.75
    fill_prob: float = 0.0  # perturbed bodies also fattened into their clothes (data.py)
    reshape_prob: float = 0.0  # perturbed bodies of another build (data.load_samples)
    fitted_prob: float = 0.0  # of the perturbed inputs, this share the pipeline's fitted body
    pattern_prob: float = 0.0  # albedo patterns painted over the person (data.paint_pattern)
    #: weight of the pattern leak loss (:func:`_pair_loss`): on the painted crops, the
    #: masked squared distance between the prediction and the same network's prediction
    #: for the crop without the pattern (no gradient through that one); 0: off (needs
    #: pattern_prob > 0)
    leak_weight: float = 0.0
    seed: int = 0
    val_every: int = 100
    checkpoint_every: int | None = None  # also checkpoint every k steps (None: at validations)
    val_samples: int = 24
    noprior: bool = True
    prior: bool = True  # False: train the image-only pair alone (e.g. fine-tune it)
    l1_control_steps: int = 0
    precision: str = "auto"
    max_train_samples: int | None = None
    init_from: str | None = None  # folder of exported weights to start from (fine-tuning)
    #: start the image-only pair from ``init_from``'s pair *with* the body input
    #: (normals.pt), the stem's weights on the body channels dropped (:func:`init_weights`)
    noprior_from_prior: bool = False

    def __post_init__(self) -> None:
        if self.leak_weight < 0:
            raise ValueError(f"train_normals.leak_weight must be >= 0, got {self.leak_weight}")
        if self.leak_weight > 0 and self.pattern_prob <= 0:
            raise ValueError("train_normals.leak_weight > 0 needs painted crops: set "
                             "train_normals.pattern_prob > 0 too")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def lr_at(step: int, s: TrainSettings) -> float:
    """Constant for the first 70% of the steps, then cosine decay to ``lr_final``."""
    flat = int(0.7 * s.steps)
    if step < flat:
        return s.lr
    t = (step - flat) / max(s.steps - flat, 1)
    return s.lr_final + 0.5 * (s.lr - s.lr_final) * (1 + math.cos(math.pi * min(t, 1.0)))


def _variants(s: TrainSettings) -> dict[str, torch.nn.Module]:
    if not (s.prior or s.noprior):
        raise ValueError("train_normals: prior and noprior are both false; nothing to train")
    nets: dict[str, torch.nn.Module] = {}
    if s.prior:
        nets["prior"] = NormalPair(use_body=True)
    if s.noprior:
        nets["noprior"] = NormalPair(use_body=False)
    if s.l1_control_steps > 0:
        nets["l1"] = NormalNet(use_body=True)
    return nets


def _pair_loss(net, batch, detail_weight: float,
               leak_weight: float = 0.0) -> tuple[torch.Tensor, dict[str, float]]:
    """Per network: masked L1 + ``detail_weight`` x detail loss against the targets, plus
    ``leak_weight`` x the pattern leak on the crops a pattern was painted over (the batch's
    ``painted``): the masked squared distance between the prediction and the network's
    own prediction for the same crop without the pattern (``rgb_plain``, no gradient).
    The targets alone do not teach a network to ignore a print: a 5-degree ridge along a
    stripe is a small part of a 16-degree error, while here it is the whole of the term.
    Squared, not L1: the leak is near zero almost everywhere, and an L1 term's gradient
    there (as large as for a big residual) swamped the targets' (measured: at weight 10,
    ``config/normals_v4.yaml``'s recipe took the train L1 of version 3 from 0.41 to 0.51
    in 30 steps, and its validation from 16.3 / 18.1 to 23.9 / 28.5 deg in 200)."""
    out: dict[str, float] = {}
    total = 0.0
    sides = (("front", net.front, batch.body_front, batch.target_front),
             ("back", net.back, batch.body_back, batch.target_back)) if isinstance(
        net, NormalPair) else (("front", net, batch.body_front, batch.target_front),)
    painted = None
    if leak_weight and batch.painted is not None:
        painted = torch.nonzero(batch.painted.reshape(-1) > 0).squeeze(1)
    for side, g, body, target in sides:
        body = body if g.use_body else None
        pred = g(batch.rgb, batch.mask_in, body)
        l1 = masked_l1(pred, target, batch.mask)
        loss = l1 + detail_weight * detail_loss(pred, target, batch.mask) if detail_weight else l1
        out[f"{side}_l1"] = float(l1.detach())
        if painted is not None and len(painted):
            with torch.no_grad():
                ref = g(batch.rgb_plain[painted], batch.mask_in[painted],
                        None if body is None else body[painted])
            leak = masked_sq(pred[painted], ref, batch.mask[painted])
            loss = loss + leak_weight * leak
            out[f"{side}_leak"] = float(leak.detach())
        total = total + loss
    return total, out


class _Val:
    """Whole validation images with perturbed (or fitted: ``body_key`` "fit_") bodies, as
    tensors (1, C, H, W) each."""

    def __init__(self, samples: Samples, n: int, seed: int, body_key: str = "pert_"):
        idx = np.random.default_rng(seed).permutation(len(samples))[:n]
        self.idx = idx
        t = torch.from_numpy
        self.rgb = t(np.moveaxis(samples.rgb[idx].astype(np.float32) / 255.0, -1, 1).copy())
        self.mask = t(samples.mask[idx][:, None].astype(np.float32))
        self.body = {side: t(decode_maps(samples.maps[f"{body_key}normal_{side}"][idx]))
                     for side in ("front", "back")}
        self.target = {side: t(decode_maps(samples.maps[f"normal_{side}"][idx]))
                       for side in ("front", "back")}

    def baseline(self) -> dict[str, float]:
        return {side: float(angular_error_deg(copy_body(self.body[side], side),
                                              self.target[side], self.mask).mean())
                for side in ("front", "back")}


def copy_body(body: torch.Tensor, side: str) -> torch.Tensor:
    """The body-copy baseline: the body's normals, and where the body does not cover the
    pixel the normal facing that side's camera ((0, 0, 1) front, (0, 0, -1) back)."""
    facing = torch.tensor([0.0, 0.0, 1.0 if side == "front" else -1.0]).view(1, 3, 1, 1)
    empty = (body.abs().sum(1, keepdim=True) == 0).to(body.dtype)
    return body + empty * facing.to(body)


@torch.no_grad()
def _validate(nets, val: _Val, device: str, precision: str) -> tuple[dict, dict]:
    row: dict[str, float] = {}
    preds: dict[str, dict[str, torch.Tensor]] = {}
    for name, net in nets.items():
        net.eval()
        pairs = (("front", net.front), ("back", net.back)) if isinstance(net, NormalPair) \
            else (("front", net),)
        preds[name] = {}
        for side, g in pairs:
            outs = []
            for i in range(len(val.rgb)):
                with autocast(device, precision):
                    body = val.body[side][i:i + 1].to(device) if g.use_body else None
                    outs.append(g(val.rgb[i:i + 1].to(device), val.mask[i:i + 1].to(device),
                                  body).float().cpu())
            pred = torch.cat(outs)
            preds[name][side] = pred
            row[f"val_{name}_{side}_deg"] = float(
                angular_error_deg(pred, val.target[side], val.mask).mean())
            row[f"val_{name}_{side}_graderr"] = gradient_error(pred, val.target[side], val.mask)
            row[f"val_{name}_{side}_gradratio"] = gradient_energy_ratio(
                pred, val.target[side], val.mask)
        net.train()
    return row, preds


def _grid(val: _Val, preds: dict, path: Path, n: int = 4) -> None:
    """Rows: validation samples; columns: input | body front | pred front | gt front |
    body back | pred back | gt back (normals encoded as in icon.render.camera); the
    predictions of the first variant trained (the prior pair, when it is trained)."""
    def enc(t):  # (3, H, W) unit -> (H, W, 3) uint8, black background
        n_ = t.permute(1, 2, 0).numpy()
        m = np.abs(n_).sum(-1, keepdims=True) > 0
        return np.where(m, np.clip(np.rint((n_ + 1) * 127.5), 0, 255), 0).astype(np.uint8)

    rows = []
    for i in range(min(n, len(val.rgb))):
        rgb = np.rint(val.rgb[i].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        cells = [rgb]
        for side in ("front", "back"):
            cells += [enc(val.body[side][i]), enc(next(iter(preds.values()))[side][i]),
                      enc(val.target[side][i])]
        rows.append(np.concatenate(cells, 1))
    grid = np.concatenate(rows, 0)
    grid = cv2.resize(grid, (grid.shape[1] // 2, grid.shape[0] // 2),
                      interpolation=cv2.INTER_AREA)
    write_image(path, grid)


def train_normals(train_shards, val_shards, out_dir: str | Path,
                  settings: TrainSettings | None = None, device: str | None = None, *,
                  fitted_train=None, fitted_val=None, train_dir: str | Path | None = None,
                  restart_on_mismatch: bool = False, stop_after: int | None = None
                  ) -> dict | None:
    """Train (or resume) and write into ``out_dir``: ``normals.pt`` (and
    ``normals_noprior.pt``, ``normals_l1.pt``), ``history.json``, ``loss.png``,
    ``val_grid.png``. Returns the last validation row.

    Args:
        fitted_train, fitted_val: one :mod:`icon.normals.fitted` file per shard, needed
            when ``fitted_prob`` > 0; validation then gives the networks the fitted bodies
            (what inference sees; a failed fit: the perturbed body) instead of the
            perturbed ones.
        train_dir: the train folder: the resumable ``checkpoint.pt`` and the latest
            validation grid (the workflow's ``results/train/normals_train``, not a declared
            output); None: ``out_dir``.
        restart_on_mismatch: a checkpoint of other settings or data is ignored and the run
            starts afresh (logged); by default it is a ValueError.
        stop_after: stop after this many steps of this call without writing anything more,
            as a killed run would (tests of resumption); returns None then.
    """
    s = settings or TrainSettings()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = pick_device(device)
    torch.manual_seed(s.seed)
    t0 = time.perf_counter()
    if s.fitted_prob > 0 and not (fitted_train and fitted_val):
        raise ValueError("train_normals: fitted_prob > 0 needs the fitted bodies of the train "
                         "and val shards (rule fitted_bodies)")
    fitted = s.fitted_prob > 0
    train = load_samples(train_shards, perturb_seed=s.seed, max_samples=s.max_train_samples,
                         fill_prob=s.fill_prob, fitted_paths=fitted_train if fitted else None,
                         reshape_prob=s.reshape_prob)
    val = _Val(load_samples(val_shards, perturb_seed=s.seed + 1, fill_prob=s.fill_prob,
                            fitted_paths=fitted_val if fitted else None),
               s.val_samples, s.seed, body_key="fit_" if fitted else "pert_")
    log.info("%d training samples, %d validation images (%.0f s)", len(train), len(val.rgb),
             time.perf_counter() - t0)
    fingerprint = fingerprint_arrays(
        train.rgb, train.mask, *(train.maps[k] for k in sorted(train.maps)),
        *([] if train.fitted is None else [train.fitted]), val.rgb, val.mask,
        *val.body.values(), *val.target.values())
    nets = {k: v.to(device) for k, v in _variants(s).items()}
    opts = {k: torch.optim.Adam(v.parameters(), lr=s.lr) for k, v in nets.items()}
    train_dir = Path(train_dir) if train_dir is not None else out_dir
    train_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path, start, history = train_dir / CHECKPOINT_NAME, 0, []
    running: dict[str, list[float]] = {}
    ckpt = load_resumable(ckpt_path, s.as_dict(), device, fingerprint=fingerprint,
                          restart_on_mismatch=restart_on_mismatch)
    if s.init_from and ckpt is None:  # the L1 control starts from scratch
        noprior_file = "normals.pt" if s.noprior_from_prior else "normals_noprior.pt"
        for name, file in (("prior", "normals.pt"), ("noprior", noprior_file)):
            if name in nets:
                init_weights(nets[name], Path(s.init_from) / file,
                             drop_body=name == "noprior" and s.noprior_from_prior)
    batches = Batches(train, batch_size=s.batch_size, crop=s.crop, perturb_prob=s.perturb_prob,
                      fitted_prob=s.fitted_prob, augment=Augment(pattern=s.pattern_prob),
                      seed=s.seed * 1000, plain=s.leak_weight > 0)
    if ckpt is not None:
        for k in nets:
            nets[k].load_state_dict(ckpt["models"][k])
            opts[k].load_state_dict(ckpt["optimizers"][k])
        start, history = ckpt["step"], ckpt["history"]
        running = {k: list(v) for k, v in ckpt.get("running", {}).items()}
        if "data_rng" in ckpt:
            batches.rng.bit_generator.state = ckpt["data_rng"]
        else:  # a checkpoint before the batch stream's state was saved
            batches.rng = np.random.default_rng(s.seed * 1000 + start)
        set_rng_state(ckpt.get("rng"))
        log.info("resumed from %s at step %d", ckpt_path, start)
    baseline = val.baseline()
    log.info("validation baseline (copy the input body): front %.2f deg, back %.2f deg",
             baseline["front"], baseline["back"])
    if s.init_from and start == 0:  # a fine-tune's starting point, on the same validation
        vrow, _ = _validate(nets, val, device, s.precision)
        history.append({"step": 0, "lr": 0.0, "seconds": time.perf_counter() - t0,
                        **{f"val_baseline_{k}_deg": v for k, v in baseline.items()}, **vrow})
        log.info("validation of init_from: %s", ", ".join(
            f"{k[4:]} {v:.2f}" for k, v in vrow.items() if k.endswith("_deg")))
    t_steps = time.perf_counter()
    for step in range(start, s.steps):
        if stop_after is not None and step - start >= stop_after:
            return None
        batch = next(batches).to(device)
        for group in opts.values():
            for g in group.param_groups:
                g["lr"] = lr_at(step, s)
        for name, net in nets.items():
            if name == "l1" and step >= s.l1_control_steps:
                continue
            with autocast(device, s.precision):
                loss, parts = _pair_loss(net, batch, 0.0 if name == "l1" else s.detail_weight,
                                         0.0 if name == "l1" else s.leak_weight)
            opts[name].zero_grad(set_to_none=True)
            loss.backward()
            opts[name].step()
            for k, v in parts.items():
                running.setdefault(f"train_{name}_{k}", []).append(v)
        done = step + 1
        if done % 10 == 0:
            rate = (time.perf_counter() - t_steps) / (done - start)
            first = next(iter(nets))
            log.info("step %d/%d  %.2f s/step  eta %.0f min  %s front L1 %.3f", done, s.steps,
                     rate, rate * (s.steps - done) / 60, first,
                     np.mean(running[f"train_{first}_front_l1"][-10:]))
        validate = done % s.val_every == 0 or done == s.steps
        if validate:
            vrow, preds = _validate(nets, val, device, s.precision)
            row = {"step": done, "lr": lr_at(step, s), "seconds": time.perf_counter() - t0,
                   **{k: float(np.mean(v)) for k, v in running.items()},
                   **{f"val_baseline_{k}_deg": v for k, v in baseline.items()}, **vrow}
            running = {}
            history.append(row)
            log.info("validation at step %d: %s", done, ", ".join(
                f"{k[4:]} {v:.2f}" for k, v in vrow.items() if k.endswith("_deg")))
            _grid(val, preds, train_dir / "val_grid.png")
            _curve(history, nets, train_dir / "loss.png")
        if validate or (s.checkpoint_every and done % s.checkpoint_every == 0):
            save_checkpoint(ckpt_path, {"format": CHECKPOINT_FORMAT, "step": done,
                                        "history": history, "settings": s.as_dict(),
                                        "models": {k: v.state_dict() for k, v in nets.items()},
                                        "optimizers": {k: o.state_dict()
                                                       for k, o in opts.items()},
                                        "running": running,
                                        "data_rng": batches.rng.bit_generator.state,
                                        "rng": rng_state(), "fingerprint": fingerprint})
            log.info("checkpoint at step %d: %s", done, ckpt_path)
    if train_dir != out_dir and (train_dir / "val_grid.png").exists():
        with atomic_path(out_dir / "val_grid.png") as tmp:
            tmp.write_bytes((train_dir / "val_grid.png").read_bytes())
    _curve(history, nets, out_dir / "loss.png")
    for name, net in nets.items():
        export_weights(net, out_dir / f"normals{'' if name == 'prior' else '_' + name}.pt",
                       s, len(train), history)
    write_json(out_dir / "history.json", history)
    return history[-1] if history else {}


def _curve(history: list[dict], nets: dict, path: Path) -> None:
    curve_png(history, {k: f"val_{k}_front_deg" for k in nets} |
              {f"{k} back": f"val_{k}_back_deg" for k in nets if k != "l1"} |
              {"copy body front": "val_baseline_front_deg",
               "copy body back": "val_baseline_back_deg"},
              path, title="val angular error (deg)", log_scale=False)


def init_weights(net: torch.nn.Module, path: Path, drop_body: bool = False) -> None:
    """Load an export (:func:`export_weights`) into ``net`` to fine-tune it.

    Args:
        net: a :class:`NormalPair` (or :class:`NormalNet`).
        path: the export.
        drop_body: ``path`` holds networks *with* the body input and ``net`` is without it:
            every layer is loaded as it is except the stem's first convolution, whose
            weights on the body channels are dropped (:func:`drop_body_input`). The image
            channels keep what the export learnt from photographs; the body's contribution
            is gone, so such a start needs fine-tuning before it predicts anything useful.

    Raises:
        FileNotFoundError: no such export; ValueError: it is another kind of network.
    """
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no exported network to start from (init_from)")
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    wanted_body = net.use_body or drop_body
    if ckpt.get("kind") != type(net).__name__ or bool(ckpt.get("use_body")) != wanted_body \
            or tuple(ckpt.get("widths", ())) != WIDTHS or (drop_body and net.use_body):
        raise ValueError(f"{path}: a {ckpt.get('kind')} (use_body {ckpt.get('use_body')}, widths "
                         f"{ckpt.get('widths')}) cannot start a {type(net).__name__} (use_body "
                         f"{net.use_body}, widths {list(WIDTHS)}, drop_body {drop_body})")
    net.load_state_dict(drop_body_input(ckpt["model"]) if drop_body else ckpt["model"])
    log.info("started from %s%s", path, " (its body input dropped)" if drop_body else "")


def drop_body_input(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict of networks with the body input, made one of networks without it.

    The stem reads ``pixel_unshuffle`` of [masked RGB, mask, body normals]: channel ``c`` of
    the 7 becomes the ``SHUFFLE**2`` input channels from ``c * SHUFFLE**2`` on, so the body's
    are the last ``3 * SHUFFLE**2``. Those columns of every stem weight (``*enc.0.0.0.weight``,
    shape (out, 7 * SHUFFLE**2, 3, 3)) are dropped; all other tensors are returned as they are.
    """
    n_image = (3 + 1) * SHUFFLE**2
    out = {}
    for key, value in state.items():
        if key.endswith("enc.0.0.0.weight"):
            if value.shape[1] != n_image + 3 * SHUFFLE**2:
                raise ValueError(f"{key}: {value.shape[1]} input channels, expected "
                                 f"{n_image + 3 * SHUFFLE**2} (a network with the body input)")
            value = value[:, :n_image].clone()
        out[key] = value
    return out


def export_weights(net: torch.nn.Module, path: Path, settings: TrainSettings, samples: int,
                   history: list[dict]) -> None:
    """Weights only (no optimiser state), with what is needed to check them on load."""
    save_checkpoint(path, {"format": CHECKPOINT_FORMAT, "kind": type(net).__name__,
                           "use_body": net.use_body, "widths": list(WIDTHS),
                           "model": {k: v.detach().cpu() for k, v in net.state_dict().items()},
                           "settings": settings.as_dict(), "train_samples": samples,
                           "final_validation": history[-1] if history else None})
