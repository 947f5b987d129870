"""Training the implicit function on the synthetic shards.

Each training row is one occupancy sample of one subject seen in one view: its ICON
feature (ground-truth body, ground-truth clothed normal maps of that view) and its
inside/outside label. The samples are the subject's own (near its surface, and uniform in
its box), plus, with ``domain_samples``, points drawn per view where reconstruction will
query the function (:func:`domain_points`). The loss is the paper's: mean squared error
between the predicted occupancy and the label. Adam, fixed seeds, progress and
validation in the log, a loss-curve PNG, resumable checkpoints (written atomically); CPU
by default, CUDA when present.

Resumption (:mod:`icon.training`): the checkpoint holds the batch stream's random state
(one numpy Generator drawn once per step), so a run resumed from step k draws the batches
an uninterrupted run draws from k on and ends with the same weights, bit for bit at a fixed
thread count. With ``train_dir`` (the workflow) the checkpoint is ``train_dir/checkpoint.pt``
and ``implicit.pt`` is written once, at the end; without, ``out_dir/implicit.pt`` is both.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch

from icon import weights
from icon.body import BodyParams, load_body_model
from icon.body.perturb import perturb_params
from icon.device import pick_device
from icon.geometry.query import MeshQuery
from icon.implicit.features import BodyFeatures, View, feature_names
from icon.implicit.model import WIDTHS, ImplicitMLP
from icon.implicit.reconstruct import DEFAULT_MARGIN_M, extraction_box, in_silhouette
from icon.io import atomic_path, write_json
from icon.normals.fitted import read_fitted
from icon.normals.predict import load_normals, predict_from_body
from icon.plots import curve_png
from icon.render.camera import OrthoCamera
from icon.synth.shards import Shard
from icon.training import (
    CHECKPOINT_NAME,
    adam_exponential,
    fingerprint_arrays,
    generator_from_state,
    load_resumable,
    rng_state,
    save_checkpoint,
    set_rng_state,
)

log = logging.getLogger(__name__)

#: the checkpoint shipped with the package (see icon/implicit/weights/README.md)
PACKAGED_CHECKPOINT = weights.IMPLICIT
#: the paper's "w/o F_n^b" ablation, same recipe (config/implicit_nobodynormal_v4.yaml)
PACKAGED_NOBODYNORMAL = weights.IMPLICIT_NOBODYNORMAL
#: ICON's function on the paper's 7-d feature alone (config/implicit_v1.yaml)
PACKAGED_7D = weights.IMPLICIT_7D
CHECKPOINT_FORMAT = 1


@dataclasses.dataclass
class TrainSettings:
    steps: int = 3000
    batch_size: int = 8192
    lr: float = 1e-3
    lr_final: float = 1e-4
    seed: int = 0
    val_every: int = 250
    checkpoint_every: int | None = None  # also checkpoint every k steps (None: at validations)
    use_body_normal: bool = True  # False: the paper's "w/o F_n^b" ablation
    robust_fraction: float = 0.0  # views with perturbed bodies + predicted normals
    fitted_fraction: float = 0.0  # views with the pipeline's fitted body + predicted normals
    view_stride: int = 1  # use every view_stride-th view of each subject (8 views, 2 -> 4)
    silhouette: bool = True  # the two silhouette channels (False: ICON's 7-d feature alone)
    domain_samples: int = 4096  # extra points per view where reconstruction queries (0: none)
    init_from: str | None = None  # an implicit.pt to start from (fine-tuning); None: scratch

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def shard_features(shard_paths, *, use_body_normal: bool = True, body=None,
                   max_views: int | None = None, robust_fraction: float = 0.0,
                   normals=None, seed: int = 0, view_stride: int = 1,
                   silhouette: bool = False, domain_samples: int = 0,
                   fitted_paths=None, fitted_fraction: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(M, 7) float32 features ((M, 9) with ``silhouette``) and (M,) float32 labels of
    every sample in the shards.

    A view's features come from the ground-truth body and the ground-truth clothed normal
    maps, except, with probability ``robust_fraction``, from the subject's body perturbed
    (:func:`icon.body.perturb.perturb_params`, a random fraction of the paper's scale) and
    the clothed normals that ``normals`` (a :class:`icon.normals.model.NormalPair`,
    default: the packaged one) predicts from the image and that body: what the function
    meets at inference. With probability ``fitted_fraction`` (of the views left), they come
    instead from the body the pipeline itself fitted to that view's image
    (``fitted_paths``: one :mod:`icon.normals.fitted` file per shard, same order; views whose
    fit failed keep the ground truth) and the normals predicted from it: a body that matches
    the clothed silhouette rather than the body under the clothes, with the fit's own
    errors of depth and pose, so the function learns how far to trust it. Labels always
    come from the ground-truth clothed mesh.
    ``view_stride`` keeps every k-th view of a subject (views are evenly spaced yaws from a
    per-subject offset, so views 0, 2, 4, 6 of an 8-view shard are the 4-view shard's yaws).

    ``domain_samples`` adds that many points per view drawn uniformly from the region where
    :func:`icon.implicit.reconstruct.reconstruct` asks the function (the view's silhouette
    and the margin around the body, :func:`domain_points`), labelled by the ground-truth
    clothed mesh: the subject's own samples crowd its surface, while extraction queries the
    whole band along every ray of the silhouette, where unseen feature combinations (rows
    at a hem, a hand's edge) otherwise leave thin false sheets.
    """
    body = body if body is not None else load_body_model("anny")
    faces = body.faces.numpy()
    rng = np.random.default_rng(seed)
    if fitted_fraction > 0 and (fitted_paths is None or len(fitted_paths) != len(shard_paths)):
        raise ValueError(f"fitted_fraction {fitted_fraction} needs one fitted-bodies file per "
                         f"shard ({len(shard_paths)}), got {fitted_paths and len(fitted_paths)}")
    if (robust_fraction > 0 or fitted_fraction > 0) and normals is None:
        normals = load_normals()
    feats, labels = [], []
    for k, path in enumerate(shard_paths):
        shard = Shard(path)
        fitted = None
        if fitted_fraction > 0:
            fitted = read_fitted(fitted_paths[k], samples=len(shard))
        by_subject: dict[int, list[int]] = {}
        for i, meta in enumerate(shard.manifest["samples"]):
            by_subject.setdefault(meta["subject"], []).append(i)
        for s, samples in by_subject.items():
            meta = shard.manifest["subjects"][s]
            params = BodyParams.from_numpy(meta["body_params"], dtype=body.dtype)
            with torch.no_grad():
                verts = body(params).vertices[0].numpy()
            sub = shard.subject(s)
            extractor = BodyFeatures(verts, faces)
            cp = extractor.query.closest(sub["occ_points"], sign=True)
            gt = MeshQuery(sub["mesh_vertices"].astype(np.float64), sub["mesh_faces"]) \
                if domain_samples else None
            robust = None
            for i in samples[::view_stride][:max_views]:
                sample = shard.sample(i)
                camera = OrthoCamera.from_dict(sample["meta"]["camera"])
                draw = rng.random()
                if fitted is not None and fitted["ok"][i] and \
                        draw >= 1 - fitted_fraction * (1 - robust_fraction):
                    ex = BodyFeatures(fitted["vertices"][i], faces)
                    ex_cp = ex.query.closest(sub["occ_points"], sign=True)
                    view = predicted_view(normals, sample["rgb"], sample["mask"], ex.vertices,
                                          faces, camera)
                elif draw < robust_fraction:
                    if robust is None:  # one perturbed body per subject
                        noisy = perturb_params(body, params, rng, scale=float(rng.uniform()))
                        with torch.no_grad():
                            noisy_verts = body(noisy).vertices[0].numpy()
                        ex = BodyFeatures(noisy_verts, faces)
                        robust = (ex, ex.query.closest(sub["occ_points"], sign=True))
                    ex, ex_cp = robust
                    view = predicted_view(normals, sample["rgb"], sample["mask"], ex.vertices,
                                          faces, camera)
                else:
                    ex, ex_cp = extractor, cp
                    view = View.from_encoded(camera, sample["normal_front"],
                                             sample["normal_back"])
                feats.append(ex.from_closest(sub["occ_points"], ex_cp, view,
                                             use_body_normal=use_body_normal,
                                             silhouette=silhouette))
                labels.append(sub["occ_inside"].astype(np.float32))
                if domain_samples:
                    points, dom_cp = domain_points(ex, view, domain_samples, rng)
                    feats.append(ex.from_closest(points, dom_cp, view,
                                                 use_body_normal=use_body_normal,
                                                 silhouette=silhouette))
                    labels.append(gt.occupancy(points).astype(np.float32))
        shard.close()
    if not feats:
        raise ValueError(f"no samples in {list(map(str, shard_paths))}")
    return np.concatenate(feats), np.concatenate(labels)


def domain_points(features: BodyFeatures, view: View, n: int, rng: np.random.Generator, *,
                  margin_m: float = DEFAULT_MARGIN_M, max_rounds: int = 20):
    """(n, 3) float32 points uniform in the region where reconstruction evaluates the
    function for this body and view (the extraction cube of
    :func:`~icon.implicit.reconstruct.extraction_box`, restricted as
    :func:`~icon.implicit.reconstruct.in_domain` restricts it: in the silhouette, within
    ``margin_m`` of the body), and their closest body points.
    Rejection sampling in rounds of ``4 n`` candidates (fewer than ``n`` points only if
    the region is nearly empty after ``max_rounds``)."""
    lo, hi = extraction_box(features.vertices, margin_m)
    kept, total = [], 0
    for _ in range(max_rounds):
        cand = rng.uniform(lo, hi, size=(4 * n, 3)).astype(np.float32)
        cand = cand[in_silhouette(cand, view)]
        near = features.query.closest(cand, sign=False).distance < margin_m
        kept.append(cand[near])
        total += int(near.sum())
        if total >= n:
            break
    points = np.concatenate(kept)[:n]
    return points, features.query.closest(points, sign=True)


def predicted_view(normals, rgb: np.ndarray, mask: np.ndarray, body_vertices: np.ndarray,
                   faces: np.ndarray, camera) -> View:
    """A :class:`View` whose clothed normal maps the normal networks predict from the image
    (H, W, 3) uint8, the person mask (H, W) bool and the body's own normal maps (rendered
    with ``camera``)."""
    return View(camera, *predict_from_body(normals, rgb, mask, body_vertices, faces, camera))


def _metrics(model, feats: torch.Tensor, labels: torch.Tensor) -> dict[str, float]:
    with torch.no_grad():
        pred = torch.cat([model(f) for f in feats.split(65536)])
    return occupancy_metrics(pred, labels)


def occupancy_metrics(pred: torch.Tensor, labels: torch.Tensor) -> dict[str, float]:
    """MSE, accuracy and IoU (at 0.5) of (N,) predicted occupancies against (N,) labels."""
    inside, truth = pred > 0.5, labels > 0.5
    iou = (inside & truth).sum().item() / max((inside | truth).sum().item(), 1)
    return {"mse": float(((pred - labels) ** 2).mean()), "accuracy":
            float((inside == truth).float().mean()), "iou": iou}


def train_implicit(train_shards, val_shards, out_dir: str | Path,
                   settings: TrainSettings | None = None, device: str | None = None, *,
                   fitted_train=None, fitted_val=None, train_dir: str | Path | None = None,
                   restart_on_mismatch: bool = False, stop_after: int | None = None
                   ) -> Path | None:
    """Train (or resume) and write ``out_dir/implicit.pt``, ``history.json``, ``loss.png``.

    Args:
        fitted_train, fitted_val: the shards' fitted bodies (:mod:`icon.normals.fitted`),
            needed when ``settings.fitted_fraction`` > 0.
        train_dir: where the resumable ``checkpoint.pt`` lives (the workflow's
            ``results/train/implicit_train``, not a declared output); None: the checkpoint
            is ``out_dir/implicit.pt`` itself.
        restart_on_mismatch: a checkpoint of other settings or data is ignored and the run
            starts afresh (logged); by default it is a ValueError.
        stop_after: stop after this many steps of this call without writing anything more,
            as a killed run would (tests of resumption); returns None then.

    Returns:
        The path of ``implicit.pt`` (None when stopped by ``stop_after``).
    """
    s = settings or TrainSettings()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = pick_device(device)
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    t0 = time.perf_counter()
    x, y = shard_features(train_shards, use_body_normal=s.use_body_normal,
                          robust_fraction=s.robust_fraction, seed=s.seed,
                          view_stride=s.view_stride, silhouette=s.silhouette,
                          domain_samples=s.domain_samples, fitted_paths=fitted_train,
                          fitted_fraction=s.fitted_fraction)
    xv, yv = shard_features(val_shards, use_body_normal=s.use_body_normal,
                            robust_fraction=s.robust_fraction, seed=s.seed + 1,
                            view_stride=s.view_stride, silhouette=s.silhouette,
                            domain_samples=s.domain_samples, fitted_paths=fitted_val,
                            fitted_fraction=s.fitted_fraction)
    fingerprint = fingerprint_arrays(x, y, xv, yv)
    log.info("features: %d train rows, %d val rows (%.1f s)", len(x), len(xv),
             time.perf_counter() - t0)
    x, y = torch.from_numpy(x).to(device), torch.from_numpy(y).to(device)
    xv, yv = torch.from_numpy(xv).to(device), torch.from_numpy(yv).to(device)
    model = ImplicitMLP(in_dim=x.shape[1]).to(device)
    opt, sched = adam_exponential(model, s.lr, s.lr_final, s.steps)
    final_path = out_dir / "implicit.pt"
    ckpt_path = Path(train_dir) / CHECKPOINT_NAME if train_dir is not None else final_path
    start, history = 0, []
    ckpt = load_resumable(ckpt_path, s.as_dict(), device, fingerprint=fingerprint,
                          restart_on_mismatch=restart_on_mismatch)
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start, history = ckpt["step"], ckpt["history"]
        # checkpoints before the batch stream's state was saved: a stream of (seed, step)
        rng = generator_from_state(ckpt["data_rng"]) if "data_rng" in ckpt else \
            np.random.default_rng([s.seed, start])
        set_rng_state(ckpt.get("rng"))
        log.info("resumed from %s at step %d", ckpt_path, start)
    elif s.init_from:
        initial = load_implicit(s.init_from, device=device)
        if initial.in_dim != model.in_dim:
            raise ValueError(f"{s.init_from}: a function of {initial.in_dim} inputs cannot start "
                             f"one of {model.in_dim} (silhouette={s.silhouette})")
        model.load_state_dict(initial.state_dict())
        log.info("started from %s", s.init_from)
    for step in range(start, s.steps):
        if stop_after is not None and step - start >= stop_after:
            return None
        idx = torch.from_numpy(rng.integers(0, len(x), s.batch_size)).to(device)
        loss = ((model(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        done = step + 1
        validate = done % s.val_every == 0 or done == s.steps
        if validate:
            val = _metrics(model, xv, yv)
            history.append({"step": done, "train_mse": float(loss.detach()), **{f"val_{k}": v
                            for k, v in val.items()}, "seconds": time.perf_counter() - t0})
            log.info("step %d/%d train mse %.4f val mse %.4f acc %.4f iou %.4f", done,
                     s.steps, float(loss.detach()), val["mse"], val["accuracy"], val["iou"])
        if validate or (s.checkpoint_every and done % s.checkpoint_every == 0):
            _save(ckpt_path, model, opt, sched, done, history, s, len(x), rng, fingerprint)
            log.info("checkpoint at step %d: %s", done, ckpt_path)
    if ckpt_path != final_path:  # the last checkpoint is the function
        with atomic_path(final_path) as tmp:
            tmp.write_bytes(ckpt_path.read_bytes())
    curve_png(history, {"train": "train_mse", "val": "val_mse"}, out_dir / "loss.png",
              title="MSE")
    write_json(out_dir / "history.json", history)
    return final_path


def _save(path, model, opt, sched, step, history, settings, rows, rng, fingerprint) -> None:
    payload = {"format": CHECKPOINT_FORMAT, "model": model.state_dict(),
               "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "step": step,
               "history": history, "settings": settings.as_dict(), "train_rows": rows,
               "in_dim": model.in_dim, "features": list(feature_names(settings.silhouette)),
               "widths": list(WIDTHS), "data_rng": rng.bit_generator.state, "rng": rng_state(),
               "fingerprint": fingerprint}
    save_checkpoint(path, payload)


def load_implicit(path: str | Path | None = None, device: str = "cpu") -> ImplicitMLP:
    """The trained implicit function (default: the checkpoint shipped with the package)."""
    path = Path(path) if path is not None else PACKAGED_CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no implicit-function checkpoint; train one with "
            "`snakemake train_implicit` (see icon/implicit/weights/README.md)")
    ckpt = torch.load(path, map_location=device, weights_only=False)
    known = {len(feature_names(flag)) for flag in (False, True)}
    if ckpt.get("format") != CHECKPOINT_FORMAT or ckpt.get("in_dim") not in known or \
            tuple(ckpt.get("widths", ())) != WIDTHS:
        raise ValueError(f"{path}: checkpoint does not match this version of the implicit "
                         f"function (format {ckpt.get('format')}, in_dim {ckpt.get('in_dim')},"
                         f" widths {ckpt.get('widths')}); retrain it")
    model = ImplicitMLP(in_dim=ckpt["in_dim"]).to(device)
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model


def read_history(path: str | Path) -> list[dict]:
    return json.loads(Path(path).read_text())
