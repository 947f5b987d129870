"""The landmark lifter's data and training (:mod:`icon.hps.lifter` is the network and its
use in the fit).

Data (:func:`landmark_samples`): subjects of a split made by the generator
(:func:`icon.synth.generate.subject_views`), each view segmented and cropped as a user's
frame would be (:func:`icon.hps.observe.observe_frame`), and the same view mirrored (its
truth mirrored, left and right swapped) for a second sample. Training
(:func:`train_lifter`): AdamW with a cosine learning rate on the mean per-keypoint
distance, the weights of the lowest validation MPJPE kept. ``python -m
icon.hps.lifter_train data|train`` (see ``icon/hps/weights/README.md``). ``data --split
wide`` draws the people of the split "wide", whose poses span the joints' range instead
of coming from the families (:mod:`icon.synth.poses`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import logging
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.hps.fit import MP_WORLD_TO_CAMERA
from icon.hps.landmarks import MIRROR_INDEX, create_pose
from icon.hps.lifter import (
    COCO_SUBSET,
    NUM,
    PER_LANDMARK,
    LandmarkLifter,
    features,
    hip_mid,
    lift,
)
from icon.hps.observe import observe_frame
from icon.io import atomic_path
from icon.metrics.align import similarity_align
from icon.segment import create_segmenter
from icon.synth.generate import (
    SynthSettings,
    data_settings,
    subject_views,
    synthetic_data_arguments,
)
from icon.synth.poses import families_for_split, split_family
from icon.training import save_checkpoint

log = logging.getLogger(__name__)


# ---------------------------------------------------------------- data


def mirror_truth(points: np.ndarray) -> np.ndarray:
    """(..., 33, 3) keypoints in a camera-aligned frame, as seen in the mirrored image:
    x negated, left and right swapped."""
    p = np.array(points, dtype=np.float64)[..., MIRROR_INDEX, :]
    p[..., 0] *= -1.0
    return p


def landmark_samples(split: str, indices: Iterable[int], seed: int = 0,
                     cloth: str | None = None, look: str | None = None, views: int = 8,
                     segment_settings: Mapping[str, Any] | None = None,
                     progress: Any = None) -> dict[str, np.ndarray]:
    """Training samples of the lifter: MediaPipe's landmarks of rendered synthetic people
    and the true keypoints.

    Every view of every subject is observed as a user's frame (segmented, cropped,
    landmarks on the crop), then again mirrored. Views the pipeline would drop are left
    out.

    ``progress``, if given, is called with the samples so far (as returned) after each
    subject.

    Returns:
        ``keypoints_px`` (N, 33, 2), ``visibility`` (N, 33), ``world`` (N, 33, 3) as
        MediaPipe gave them; ``truth`` (N, 33, 3) the body's keypoints in MediaPipe's world
        frame (metres, hip-centred); ``size`` (N,) crop side; ``subject`` (N,),
        ``mirrored`` (N,).
    """


    body = load_body_model("anny")
    settings = SynthSettings(size=512, views=views, resolution=128,
                             **data_settings(cloth, look))
    rows: dict[str, list] = {k: [] for k in ("keypoints_px", "visibility", "world", "truth",
                                             "size", "subject", "mirrored")}
    with create_segmenter() as seg_pose, create_pose() as lm_pose:
        for index in indices:
            for view in subject_views(body, split, index, seed, settings):
                gt = BodyParams.from_numpy(view.subject.meta["body_params"])
                with torch.no_grad():
                    mp33 = body.keypoints(body(gt), "mediapipe33")[0].numpy().astype(np.float64)
                rot = np.asarray(view.camera.rotation, np.float64)
                to_world = MP_WORLD_TO_CAMERA @ rot  # body frame -> MediaPipe's world axes
                truth = mp33 @ to_world.T
                truth = truth - hip_mid(truth)
                for mirrored in (False, True):
                    rgb = view.images["rgb"][:, ::-1] if mirrored else view.images["rgb"]
                    seen = observe_frame(seg_pose, lm_pose, np.ascontiguousarray(rgb),
                                         segment_settings)
                    if not seen.ok or seen.landmarks.world is None:
                        continue
                    marks = seen.landmarks
                    t = mirror_truth(truth) if mirrored else truth
                    rows["keypoints_px"].append(marks.keypoints_px)
                    rows["visibility"].append(marks.visibility)
                    rows["world"].append(marks.world)
                    rows["truth"].append(t)
                    rows["size"].append(seen.mask.shape[0])
                    rows["subject"].append(index)
                    rows["mirrored"].append(mirrored)
            log.info("%s subject %d: %d samples so far", split, index, len(rows["size"]))
            if progress is not None:
                progress({k: np.asarray(v) for k, v in rows.items()})
    return {k: np.asarray(v) for k, v in rows.items()}


# ---------------------------------------------------------------- training


@dataclasses.dataclass
class TrainSettings:
    """Training of the lifter (AdamW, cosine learning rate, mean per-keypoint distance)."""

    steps: int = 4000
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    width: int = 512
    blocks: int = 2
    dropout: float = 0.25
    #: augmentation: Gaussian noise on the scale-free 2D input and the world input (m)
    noise_2d: float = 0.02
    noise_world_m: float = 0.01
    seed: int = 0
    eval_every: int = 500


def _arrays(data: Mapping[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    x = features(data["keypoints_px"], data["visibility"], data["world"],
                 int(np.max(data["size"])))
    return torch.from_numpy(x), torch.as_tensor(np.asarray(data["truth"]), dtype=torch.float32)


def evaluate(net: LandmarkLifter | None, data: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Errors (mm) of the lifted keypoints (``net`` None: MediaPipe's world landmarks,
    hip-centred) against the truth: ``mpjpe_mm`` (hip-centred), ``pa_mpjpe_mm`` (after a
    similarity alignment per sample), ``depth_mm`` (mean |z| error, hip-centred), over the
    17 landmarks that are COCO-17 keypoints."""
    idx = COCO_SUBSET
    if net is None:
        w = np.asarray(data["world"], np.float64)
        pred = w - hip_mid(w)[:, None]
    else:
        pred = lift(net, data["keypoints_px"], data["visibility"], data["world"],
                    int(np.max(data["size"])))
    truth = np.asarray(data["truth"], np.float64)
    p, t = pred[:, idx], truth[:, idx]
    pa = np.stack([similarity_align(a, b).apply(a) for a, b in zip(p, t, strict=True)])
    return {"mpjpe_mm": float(np.linalg.norm(p - t, axis=-1).mean() * 1e3),
            "pa_mpjpe_mm": float(np.linalg.norm(pa - t, axis=-1).mean() * 1e3),
            "depth_mm": float(np.abs(p - t)[..., 2].mean() * 1e3)}


def train_lifter(train: Mapping[str, np.ndarray], val: Mapping[str, np.ndarray],
                 settings: TrainSettings | None = None) -> tuple[LandmarkLifter, dict[str, Any]]:
    """Train a lifter on ``train`` (arrays of :func:`landmark_samples`), keep the weights
    with the lowest validation MPJPE (checked every ``eval_every`` steps).

    Returns:
        ``(net, history)``: the net in eval mode and ``{"settings", "val": [{step, ...}],
        "best_step", "mediapipe": errors of the world landmarks on val}``.
    """
    s = settings or TrainSettings()
    torch.manual_seed(s.seed)
    gen = torch.Generator().manual_seed(s.seed)
    x, y = _arrays(train)
    net = LandmarkLifter(s.width, s.blocks, s.dropout)
    opt = torch.optim.AdamW(net.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(s.steps, 1))
    noise = torch.tensor([s.noise_2d] * 2 + [0.0] + [s.noise_world_m] * 3)
    history: dict[str, Any] = {"settings": dataclasses.asdict(s), "val": [],
                               "mediapipe": evaluate(None, val), "train_samples": len(x)}
    best, best_state = math.inf, None
    for step in range(1, s.steps + 1):
        net.train()
        b = torch.randint(len(x), (s.batch_size,), generator=gen)
        xb = x[b].reshape(-1, NUM, PER_LANDMARK)
        xb = (xb + torch.randn(xb.shape, generator=gen) * noise).reshape(len(b), -1)
        loss = (net(xb) - y[b]).norm(dim=-1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % s.eval_every == 0 or step == s.steps:
            net.eval()
            errors = evaluate(net, val)
            history["val"].append({"step": step, "train_mpjpe_mm": loss.item() * 1e3, **errors})
            log.info("step %d: train %.1f mm, val %s", step, loss.item() * 1e3,
                     {k: round(v, 1) for k, v in errors.items()})
            if errors["mpjpe_mm"] < best:
                best, best_state = errors["mpjpe_mm"], copy.deepcopy(net.state_dict())
                history["best_step"] = step
    net.load_state_dict(best_state)
    return net.eval(), history


def save_lifter(net: LandmarkLifter, path: str | os.PathLike, meta: Mapping[str, Any]) -> None:
    """Write a checkpoint :func:`load_lifter` reads (weights in float32, no optimiser)."""
    state = {"config": dict(net.config), "weights": net.state_dict(), "meta": dict(meta)}
    save_checkpoint(path, state)


def split_by_family(data: Mapping[str, np.ndarray], split: str, families: Iterable[str]
                    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``data`` (of :func:`landmark_samples` on ``split``) parted into the samples whose
    subject's pose family is not / is one of ``families``."""
    families = set(families)
    unknown = families - set(families_for_split(split))
    if unknown:
        raise ValueError(f"pose families {sorted(unknown)} do not occur in split {split!r} "
                         f"(its families: {', '.join(families_for_split(split))})")
    held = np.array([split_family(split, int(i)) in families for i in data["subject"]])
    return ({k: v[~held] for k, v in data.items()}, {k: v[held] for k, v in data.items()})


def _load_samples(paths: Iterable[str]) -> dict[str, np.ndarray]:
    parts = [dict(np.load(p)) for p in paths]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _main_data(args) -> None:
    def save(data: dict[str, np.ndarray]) -> None:
        with atomic_path(args.out) as tmp:
            np.savez_compressed(tmp, **data)

    data = landmark_samples(args.split, range(args.start, args.stop), args.seed, args.cloth,
                            args.look, args.views, progress=save)
    save(data)
    print(f"{args.out}: {len(data['size'])} samples")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m icon.hps.lifter_train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    data = sub.add_parser("data", help="observe synthetic subjects, write samples (.npz)")
    data.add_argument("out")
    data.add_argument("--split", default="train")
    data.add_argument("--start", type=int, default=0)
    data.add_argument("--stop", type=int, default=120)
    data.add_argument("--seed", type=int, default=0)
    data.add_argument("--views", type=int, default=8)
    synthetic_data_arguments(data)
    tr = sub.add_parser("train", help="train a lifter on sample files, write a checkpoint")
    tr.add_argument("out")
    tr.add_argument("--train", nargs="+", required=True, help="sample files (.npz)")
    tr.add_argument("--val", nargs="+", required=True, help="validation sample files")
    tr.add_argument("--hold-out", nargs="+", default=[], metavar="FAMILY",
                    help="leave these pose families out of training and validation; their "
                         "val samples are scored apart (val_held_out): how the lifter does "
                         "on poses unlike its training")
    for field in dataclasses.fields(TrainSettings):
        tr.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default),
                        default=field.default)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.command == "data":
        _main_data(args)
    else:
        settings = TrainSettings(**{f.name: getattr(args, f.name)
                                    for f in dataclasses.fields(TrainSettings)})
        train, val = _load_samples(args.train), _load_samples(args.val)
        held = None
        if args.hold_out:
            train, _ = split_by_family(train, "train", args.hold_out)
            val, held = split_by_family(val, "val", args.hold_out)
        net, history = train_lifter(train, val, settings)
        if held is not None:
            history["hold_out"] = list(args.hold_out)
            history["val_held_out"] = {"mediapipe": evaluate(None, held),
                                       "lifted": evaluate(net, held),
                                       "samples": int(len(held["size"]))}
        history["train_files"] = [Path(p).name for p in args.train]
        history["val_files"] = [Path(p).name for p in args.val]
        save_lifter(net, args.out, history)
        print(json.dumps(history))


if __name__ == "__main__":
    main()
