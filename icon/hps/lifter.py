"""A landmark lifter: MediaPipe's landmarks -> the body's 3D keypoints, learned on our people.

MediaPipe's world landmarks are the fit's only view of depth (its bone-direction term), and
they are the larger part of its error: on the project's synthetic renders the fitted joints
are about twice as wrong along the camera axis as across the image. Their errors are
systematic (limbs in front of the torso pulled back to the torso's plane, depth compressed,
hips placed higher and wider than the joints), so they can be learned: this module trains a
small network on the project's own synthetic clothed people, rendered and run through the
pipeline's own segment and landmarks stages, to map what MediaPipe says to where the
body's keypoints truly are. With ``hps.lifter`` set, the fit uses the lifted keypoints
where it used MediaPipe's world landmarks (:func:`lift_observations`): SPIN's idea of a
regressor trained on the data the fit is judged on, used to steer the optimisation, with
landmarks (not pixels) as input so that it stays tiny and sees little of the
synthetic-to-real gap of appearance.

What it learns is mostly the pose families it is trained on: on val poses of those
families it cuts MediaPipe's PA-MPJPE from 73 to 45 mm, on families left out of its
training (``train --hold-out``) only from 75 to 69 mm, and the fit it steers is worse on
the held-out test families and on the real scan; so it is off by default (see
``icon/hps/weights/README.md``). Training it on a far wider range of poses is the way on.

Input (:func:`features`), per landmark of the 33: the 2D position in the crop (centred on
the hip midpoint, divided by the landmarks' spread), the visibility and MediaPipe's world
position (metres, hip-centred). Output: the body's 33 MediaPipe-convention keypoints
(:meth:`icon.body.BodyModel.keypoints` ``"mediapipe33"``) in MediaPipe's world frame
(metres, x to the image right, y down, z away from the camera), centred on the midpoint of
the body's hips, predicted as a correction of MediaPipe's world landmarks.

Data (:func:`landmark_samples`): subjects of a split made by the generator
(:func:`icon.synth.generate.subject_views`), each view segmented and cropped as a user's
frame would be (:func:`icon.hps.observe.observe_frame`), and the same view mirrored (its
truth mirrored, left and right swapped) for a second sample.

The modules that make and score the data (the synthetic people, the similarity alignment:
with open3d, about 2 s to import) are imported inside those functions: the fit imports this
module for the network alone.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import json
import logging
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from icon import weights
from icon.body import BodyParams, load_body_model
from icon.body.keypoints import MEDIAPIPE33, MEDIAPIPE_TO_COCO
from icon.hps.landmarks import MIRROR_INDEX, create_pose
from icon.hps.observe import observe_frame
from icon.io import atomic_path
from icon.segment import create_segmenter
from icon.training import save_checkpoint

if TYPE_CHECKING:
    from icon.hps.fit import Observation

log = logging.getLogger(__name__)

#: landmarks per frame
NUM = len(MEDIAPIPE33)
#: features per landmark: 2D (2), visibility (1), world (3)
PER_LANDMARK = 6
_I = {name: i for i, name in enumerate(MEDIAPIPE33)}
#: the packaged lifter
PACKAGED = weights.LIFTER


def _hip_mid(points: np.ndarray) -> np.ndarray:
    return 0.5 * (points[..., _I["left_hip"], :] + points[..., _I["right_hip"], :])


def features(keypoints_px: np.ndarray, visibility: np.ndarray, world: np.ndarray,
             size: int) -> np.ndarray:
    """(..., 33 * PER_LANDMARK) float32 network input of MediaPipe's landmarks.

    Args:
        keypoints_px: (..., 33, 2) crop pixels (x right, y down).
        visibility: (..., 33) in [0, 1].
        world: (..., 33, 3) MediaPipe world landmarks, metres (hip-centred, y down, z away).
        size: crop side, pixels (the 2D positions are made scale-free; ``size`` only
            keeps the spread finite for degenerate input).
    """
    kp = np.asarray(keypoints_px, np.float64) / float(size)
    vis = np.clip(np.asarray(visibility, np.float64), 0.0, 1.0)
    centred = kp - _hip_mid(kp)[..., None, :]
    spread = np.sqrt((centred**2).sum(-1).mean(-1))[..., None, None]
    uv = centred / np.maximum(spread, 1e-3)
    w = np.asarray(world, np.float64)
    w = w - _hip_mid(w)[..., None, :]
    x = np.concatenate([uv, vis[..., None], w], -1)
    return x.reshape(*x.shape[:-2], NUM * PER_LANDMARK).astype(np.float32)


class LandmarkLifter(nn.Module):
    """MLP of residual blocks (Martinez et al. 2017's lifting design): features (B, 198)
    -> correction (B, 33, 3) metres, added to the (hip-centred) world landmarks."""

    def __init__(self, width: int = 512, blocks: int = 2, dropout: float = 0.25):
        super().__init__()
        self.config = {"width": width, "blocks": blocks, "dropout": dropout}
        self.inp = nn.Linear(NUM * PER_LANDMARK, width)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.Linear(width, width), nn.LayerNorm(width), nn.ReLU(),
                          nn.Dropout(dropout), nn.Linear(width, width), nn.LayerNorm(width),
                          nn.ReLU(), nn.Dropout(dropout))
            for _ in range(blocks))
        self.out = nn.Linear(width, NUM * 3)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 198) features -> (B, 33, 3) keypoints, MediaPipe's world frame, metres,
        centred on the hip midpoint."""
        h = torch.relu(self.inp(x))
        for block in self.blocks:
            h = h + block(h)
        world = x.reshape(-1, NUM, PER_LANDMARK)[..., 3:]
        return world + self.out(h).reshape(-1, NUM, 3)


def load_lifter(path: str | os.PathLike | None = None) -> LandmarkLifter:
    """The lifter of a checkpoint (default: the packaged one), in eval mode."""
    path = Path(path) if path is not None else PACKAGED
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no lifter checkpoint (train one with "
                                "`python -m icon.hps.lifter train`, see icon/hps/weights)")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or "config" not in state or "weights" not in state:
        raise ValueError(f"{path}: not a lifter checkpoint (expected config and weights)")
    net = LandmarkLifter(**state["config"])
    net.load_state_dict(state["weights"])
    return net.eval()


@functools.lru_cache(maxsize=4)
def _cached(path: str) -> LandmarkLifter:
    return load_lifter(path)


def lifter_of(setting: str | os.PathLike | None) -> LandmarkLifter | None:
    """The lifter a fit setting names: "packaged" (:data:`PACKAGED`), a checkpoint path,
    or None for none. Loaded once per path (the net is used read-only, in eval mode)."""
    if setting is None:
        return None
    path = PACKAGED if str(setting) == "packaged" else Path(setting)
    return _cached(str(path.resolve()))


def lift(net: LandmarkLifter, keypoints_px: np.ndarray, visibility: np.ndarray,
         world: np.ndarray, size: int) -> np.ndarray:
    """(..., 33, 3) float64 lifted keypoints (MediaPipe's world frame) of landmarks
    shaped as in :func:`features`."""
    x = torch.from_numpy(features(keypoints_px, visibility, world, size))
    lead = x.shape[:-1]
    with torch.no_grad():
        y = net(x.reshape(-1, x.shape[-1]))
    return y.reshape(*lead, NUM, 3).numpy().astype(np.float64)


def image_agreement(keypoints_px: np.ndarray, visibility: np.ndarray,
                    points: np.ndarray) -> float:
    """How well 3D landmarks (33, 3), MediaPipe's world frame, agree with the 2D ones
    (33, 2) in the image plane: the visibility-weighted mean cosine between each bone of
    the fit (:data:`icon.hps.fit.BONES`) in 2D and the same bone's (x, y) in 3D. Both
    frames have x to the right and y down, so 1 is perfect agreement; a negative value
    is a body upside down or turned about relative to what the image shows."""
    from icon.hps.fit import BONES  # lazy: icon.hps.fit imports this module

    a = np.array([_I[p] for p, _ in BONES])
    b = np.array([_I[q] for _, q in BONES])
    d2 = keypoints_px[b] - keypoints_px[a]
    d3 = np.asarray(points)[b, :2] - np.asarray(points)[a, :2]
    w = np.minimum(visibility[a], visibility[b])
    cos = (d2 * d3).sum(-1) / np.maximum(np.linalg.norm(d2, axis=-1)
                                         * np.linalg.norm(d3, axis=-1), 1e-9)
    return float((cos * w).sum() / max(w.sum(), 1e-9))


#: 3D landmarks that agree less than this with the 2D ones (:func:`image_agreement`) are
#: not used: the lifted ones fall back to MediaPipe's, those to none. 0.5 is the lifted
#: keypoints' 1st percentile on the val split (median 0.99); below it are mostly poses
#: unlike the training families (an inverted body lifted upright).
MIN_AGREEMENT = 0.5
#: where an observation's 3D landmarks came from (see :func:`lift_observations`)
LIFTED, MEDIAPIPE, NONE = "lifted", "mediapipe", "none"


def lift_observations(net: LandmarkLifter | None, observations: list[Observation]
                      ) -> tuple[list[Observation], list[str]]:
    """The observations with the 3D landmarks the fit should use, and where each came from.

    Each observation's world landmarks become the lifted keypoints (``net`` None: they
    stay MediaPipe's) if those agree with the 2D landmarks (:func:`image_agreement` at
    least :data:`MIN_AGREEMENT`); otherwise MediaPipe's if they agree; otherwise none
    (``world`` None: the fit then has no 3D term for that frame and takes the orientation
    from the 2D landmarks). Observations are copied, never changed.

    Returns:
        ``(observations, sources)``, ``sources[i]`` one of :data:`LIFTED`,
        :data:`MEDIAPIPE`, :data:`NONE`.
    """
    out, sources = [], []
    for o in observations:
        candidates = []
        if o.world is not None:
            if net is not None:
                candidates.append((LIFTED, lift(net, o.keypoints_px, o.visibility, o.world,
                                                o.size)))
            candidates.append((MEDIAPIPE, o.world))
        source, choice = next(((name, points) for name, points in candidates
                               if image_agreement(o.keypoints_px, o.visibility, points)
                               >= MIN_AGREEMENT), (NONE, None))
        out.append(dataclasses.replace(o, world=choice))
        sources.append(source)
    return out, sources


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

    from icon.hps.fit import MP_WORLD_TO_CAMERA  # lazy: icon.hps.fit imports this module

    # lazy: the synthetic data (see the module docstring)
    from icon.synth.generate import SynthSettings, data_settings, subject_views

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
                truth = truth - _hip_mid(truth)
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
    from icon.metrics.align import similarity_align  # lazy: open3d (see the module docstring)

    idx = [_I[n] for n in MEDIAPIPE_TO_COCO]
    if net is None:
        w = np.asarray(data["world"], np.float64)
        pred = w - _hip_mid(w)[:, None]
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
    from icon.synth.poses import families_for_split, split_family  # lazy: the synthetic data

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
    from icon.synth.generate import synthetic_data_arguments  # lazy: the synthetic data

    parser = argparse.ArgumentParser(prog="python -m icon.hps.lifter", description=__doc__,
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
