"""The paper's body refinement: optimise the body so that its normals match predicted clothed
normals and its silhouette the person mask.

ICON (Sec. 3.1, "Refining SMPL") alternates two things: the clothed-normal networks predict
the front and back normal maps of the clothed person from the image *and the body's own
normal maps*; the body's pose and shape are then moved, by gradient descent, towards those
predictions. Per iteration the loss is

    lambda_N * ( mean |N_body_front - N_cloth_front| + mean |N_body_back - N_cloth_back| )
  + lambda_S *   mean ( relu(S_body - S_mask) + w_U * relu(S_mask - S_body) )

- ``N_body_*``: the body's front / back normal maps from :class:`icon.render.diff.DiffRenderer`
  (unit normals, front camera frame, see :mod:`icon.render.camera`); ``N_cloth_*`` the
  predictions, used as constant targets (no gradient flows into the predictor). Each normal
  mean is the element-wise L1 mean (over pixels and the 3 channels) over the pixels where
  BOTH the body and the prediction have a normal, so that its size does not depend on how
  much of the image the person covers.
- ``S_body``: the renderer's soft silhouette, ``S_mask``: the person mask; the mean runs
  over the whole image (as the paper's official code does). The two parts of the
  difference are weighed apart: the body outside the person's mask is always wrong, but
  the mask outside the body is often right, because the mask is of the clothed person
  (``w_U``, :attr:`RefineSettings.uncovered_weight`). With ``w_U`` = 1 the term is the
  paper's ``mean |S_body - S_mask|``.
- The back term is really there: the official code adds the front difference twice
  (``diff_F + diff_F``) and so silently drops the back normals; we do not.

Parameters are moved by Adam and projected into :meth:`BodyModel.bounds` after every step
(``body.clamp``; the joint limits and the phenotype box), as :mod:`icon.hps.fit` does.
The translation moves in the image plane only: an orthographic camera cannot see depth,
so its gradient along the viewing axis is zero up to float noise, and Adam, which
normalises every entry's step, turns that noise into steps of size ``lr`` (measured: a
0.45 m drift in depth over 50 iterations at lr 0.03, which wrecks the vertex error).
The camera (:class:`~icon.render.camera.OrthoCamera`) is fixed; it is applied in torch
(``camera.to_ndc``) so that gradients reach the body parameters.

Determinism: :func:`refine_body` runs under :func:`icon.determinism.deterministic`, so the
same inputs and settings give the same bits run after run at a fixed torch thread count
(without it, with two or more threads, the gradient scatter of the face gathers used
float atomics: the likely reason why one validation setting gave 9.81 and 9.88 cm in
two runs). Across thread counts: measured bit-identical, 1 against 2 threads (torch
2.13, x86-64 CPU, default settings at 256 px, oracle normals, two perturbed bodies, 50
and 43 iterations); not promised, since matrix products may split their reductions by
thread, and the normal networks that predict the targets are not part of that figure.

Drawing helpers for the loop's reports: :func:`loss_curve_png`, :func:`overlay_png`,
:func:`render_snapshots` and :func:`loop_gif`; all write through :mod:`icon.io`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
import torch

from icon.body.model import BodyModel, BodyParams
from icon.determinism import deterministic
from icon.image import resize_mask
from icon.io import atomic_path, write_image
from icon.plots import line_plot
from icon.render.camera import OrthoCamera, encode_normals
from icon.render.diff import DiffMaps, DiffRenderer
from icon.render.raycast import RayCaster
from icon.tiles import tile_grid

#: the fields of :class:`BodyParams` the loop can optimise
PARAM_FIELDS = ("shape", "global_orient", "body_pose", "transl")

#: the networks whose predictions can be the loop's targets (see RefineSettings.loop_normals)
LOOP_NORMALS = ("prior", "noprior")

#: (3, H, W) body normals front, back -> (3, H, W) predicted clothed normals front, back
NormalPredictor = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


@dataclasses.dataclass
class RefineSettings:
    """Settings of :func:`refine_body`.

    Attributes:
        iterations: at most this many loss evaluations (the paper: 50; here 20). Chosen
            on the VALIDATION split (``python -m icon.bench refine_tune --iterations ...
            --clothed``: bodies perturbed at the paper's scale, the mirror-averaged
            image-only targets at lambda_normal 6). On 8 val frames (10.57 cm mean vertex
            error before) the body's error is 9.08 / 7.45 / 7.12 / 8.20 / 8.29 / 8.57 /
            8.97 cm after 1 / 6 / 12 / 20 / 30 / 40 / 50 iterations: the first ones
            correct pose and shape, then the silhouette term swells the body into the
            clothed silhouette. The clothed reconstruction from that body is what the user
            gets, and on 16 val frames its Chamfer distance is 2.45 / 2.41 / 2.40 / 2.53
            cm after 12 / 20 / 30 / 50 iterations (body 7.28 / 7.99 / 8.05 / 8.88 cm):
            20 is within 0.01 cm of the best mesh with a better body than 30, at 40 % of
            the paper's cost. Without normal terms the body is 7.84 / 8.26 / 8.14 / 8.69
            cm; lambda_normal 12 / 24 (8 frames) reach 7.30 / 7.26 after 8 iterations and
            grow faster after, so 6 stays.
        lambda_normal: weight of the normal terms (the paper: 2.0; here 6.0 with the
            image-only targets, see ``loop_normals``).
        lambda_silhouette: weight of the silhouette term (the paper: 1.0; here 160). Our
            silhouette term is a mean over the whole image, mostly exact zeros, so at 1.0
            the normal terms dominate and, with normals predicted from a badly perturbed
            body (the networks lean on the body they are given), the body drifts with its
            own prediction. Chosen on the VALIDATION split (``python -m icon.bench
            refine_tune``: 8 val frames, bodies perturbed at the paper's scale, 10.57 cm
            mean vertex error before): after the loop 12.38 / 11.07 / 11.28 / 10.44 /
            9.81 / 9.50 / 9.09 / 9.07 cm for weights 1 / 5 / 10 / 20 / 40 / 80 / 160 /
            320 (a plateau from 160); with 160
            and no normal terms at all (lambda_normal 0) 9.06 cm, i.e. on the body the
            normal terms add nothing measurable at this weight: the silhouette does the
            fitting (generator-1 people). The test-split figures are the ``frame``
            benchmark's.
        uncovered_weight: weight ``w_U`` of the person-mask pixels the body does not cover,
            relative to body pixels outside the mask (1). 1 is the paper's symmetric
            ``|S_body - S_mask|``, which pulls the body out into loose clothes and hair:
            the swelling that makes the body worse after ~12 iterations. Chosen on the
            VALIDATION split (``python -m icon.bench refine_tune --subjects 16 --values 160
            --uncovered 1 0.5 0.25 0.1 --iterations 12 20 --clothed``; 16 val frames,
            10.03 cm before): after 20 iterations the body is 7.99 / 7.40 / 7.75 / 7.66
            cm and the clothed Chamfer distance 2.41 / 2.32 / 2.48 / 2.58 cm for 1 / 0.5 /
            0.25 / 0.1 (after 12: 7.28 / 6.97 / 7.08 / 7.42 cm, Chamfer 2.45 / 2.42 / 2.53 /
            2.61): 0.5 is best; per frame the body gets better on 11 of the 16, the mesh
            on 9; 16 further val frames (``--first 16``, 11.36 cm before) agree: body
            8.99 -> 8.49 cm, Chamfer 2.74 -> 2.63 cm for 1 -> 0.5. The default stays 1
            all the same: the gain did not carry over. On the test frames (``python -m
            icon.bench frame``) 0.5 is worse (body 7.81 -> 8.90 cm, Chamfer 2.44 ->
            2.50), on the real scan too (``python -m icon.bench real``: Chamfer 2.18 ->
            2.32 cm, refined body 2.40 -> 2.45), and the PIFu hoodie photo's side view
            bulges more at the chest. Our synthetic garments stand off the body more
            evenly than real ones, so the val split over-rewards a thinner body.
            Without normal terms 0.5 gives 7.41 cm after 20 (8.26 at 1), and 0.1 10.35:
            the less the silhouette pulls outwards, the more the body depends on the
            normals to fill the clothes.
        front_weight, back_weight: relative weights of the two normal terms inside
            ``lambda_normal`` (both 1: the paper's loss).
        lr: Adam step size (one for all entries). Adam moves an entry by about ``lr`` per
            step while its gradient's sign is steady, so 0.01 can travel 0.5 rad in 50
            steps, 3x the paper's pose noise (0.15 rad) and 4x its anny shape noise
            (0.125). Measured (perturbed synthetic bodies, oracle normals, 50 iterations;
            mean vertex error after, from ~100-190 mm before): at 128 px over 6 seeds
            0.005 / 0.0075 / 0.01 / 0.015 / 0.02 give 33 / 32 / 33 / 30 / 43 mm, and 0.03 and
            above diverge on some seeds (shape driven to its bounds, up to 450 mm); at
            256 px over 3 seeds 0.005 / 0.01 / 0.015 / 0.02 give 33 / 30 / 32 / 38 mm.
            0.01 is as good as any and 3x below the divergence.
        repredict_every: call the normal predictor at iteration 0 and then every this many
            iterations (1: every iteration, as the paper's code). 2 by default. Measured
            on one CPU core (OMP_NUM_THREADS=1, a busy 2-core machine): the two normal
            networks (:mod:`icon.normals.model`) cost ~0.49 s per call at 512 px, one loop
            iteration ~0.08 s at 256 px (~0.15 s at 512), so 50 iterations at 256 px take
            ~29 s re-predicting every iteration, ~16 s every 2, ~9 s every 5. What
            re-predicting buys depends on how much the prediction leans on its body input.
            With a predictor returning ``normalize((1 - a) * target + a * body)`` (128 px,
            lr 0.01, mean vertex error after 50 iterations), re-predicting every
            1 / 2 / 5 / 10 / 50 iterations gives 30 / 31 / 34 / 34 / 36 mm at a = 0.3 and
            30 / 30 / 34 / 32 / 55 mm at a = 0.6 (3 seeds each), and every 1 / 2 / 5 / 10
            gives 30 / 31 / 40 / 48 mm at a = 0.5 (6 other seeds). Every 2 iterations is
            as accurate as every iteration at half the predictor's cost; every 5 or more
            loses accuracy once the prediction leans on the body.
        patience: stop early when the total loss has not improved by more than
            ``tolerance`` (relative to the best so far) for this many consecutive
            iterations; None never stops early.
        tolerance: relative improvement that counts as progress.
        size: render resolution of the loop, pixels (the mask is resized to it; the
            predictor receives and must return maps of this size).
        optimize: which :class:`BodyParams` fields move; the others stay fixed.
        snapshot_every: keep the body's vertices every this many iterations (and the
            final ones) for an animation; 0 keeps none.
        loop_normals: which networks predict the targets (used by
            :func:`icon.refine.infer.refine_with_networks`; :func:`refine_body` takes any
            predictor). "prior": G_front / G_back, from the image and the current body, as
            the paper. "noprior": the image-only pair, predicted once. The prior networks
            lean on the body they are given, so their targets are close to the body's own
            normals and pull it little; the image-only targets say what the image shows.
            Chosen on the VALIDATION split (``python -m icon.bench refine_tune``, 8 val
            frames of generator-2 people, bodies perturbed at the paper's scale, 10.57 cm
            before, silhouette weight 160): without normal terms 9.56 cm; prior targets
            (6 of the frames) 8.04 against 8.10 without; image-only targets (version-1
            pair) 9.41 / 9.05 / 8.31 cm at lambda_normal 2 / 4 / 6 (6 frames: 7.60 / - /
            7.06, and 8.40 at 12). So "noprior" at 6.0: the normal terms now take 13 % off
            the silhouette-only error, where the prior networks' took 1 %.
        mirror_normals: every clothed normal map (the loop's targets and the final maps)
            is the average of the prediction and that of the mirrored inputs
            (:func:`icon.normals.predict.predict_normals_torch`, ``mirror``). Chosen on
            the VALIDATION split (``python -m icon.bench normals --splits val --mirror``,
            24 val images of generator-2 people): G_front / G_back from the true body
            12.91 / 13.67 -> 12.66 / 13.51 deg front / back, from a perturbed body 17.31 /
            18.54 -> 17.17 / 18.43, perturbed and filled 17.57 / 18.89 -> 17.39 / 18.75,
            the image-only pair 18.59 / 21.40 -> 18.34 / 21.34: smaller in every case,
            for a second pass of the networks (~0.3 s a frame).
    """

    iterations: int = 20
    lambda_normal: float = 6.0
    lambda_silhouette: float = 160.0
    uncovered_weight: float = 1.0
    front_weight: float = 1.0
    back_weight: float = 1.0
    lr: float = 0.01
    repredict_every: int = 2
    patience: int | None = 10
    tolerance: float = 1e-3
    size: int = 256
    optimize: tuple[str, ...] = PARAM_FIELDS
    snapshot_every: int = 0
    loop_normals: str = "noprior"
    mirror_normals: bool = True

    def __post_init__(self) -> None:
        if self.loop_normals not in LOOP_NORMALS:
            raise ValueError(f"RefineSettings.loop_normals must be one of {LOOP_NORMALS}, "
                             f"not {self.loop_normals!r}")
        unknown = [f for f in self.optimize if f not in PARAM_FIELDS]
        if unknown:
            raise ValueError(f"RefineSettings.optimize: unknown field(s) {unknown}; "
                             f"choose from {PARAM_FIELDS}")
        self.optimize = tuple(self.optimize)
        for name in ("iterations", "repredict_every", "size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"RefineSettings.{name} must be >= 1, got {getattr(self, name)}")
        if self.patience is not None and self.patience < 1:
            raise ValueError(f"RefineSettings.patience must be >= 1 or None, got {self.patience}")
        if self.snapshot_every < 0:
            raise ValueError("RefineSettings.snapshot_every must be >= 0")
        if not self.uncovered_weight >= 0:
            raise ValueError(f"RefineSettings.uncovered_weight must be >= 0, got "
                             f"{self.uncovered_weight}")


@dataclasses.dataclass
class RefineLosses:
    """One evaluation of the loss; all 0-dim tensors (differentiable).

    ``normal_front``, ``normal_back`` and ``silhouette`` are the raw means (unweighted);
    ``total`` is the weighted sum that is minimised.
    """

    total: torch.Tensor
    normal_front: torch.Tensor
    normal_back: torch.Tensor
    silhouette: torch.Tensor


@dataclasses.dataclass
class LossHistory:
    """Per-iteration values of :class:`RefineLosses`, as floats, in iteration order."""

    total: list[float] = dataclasses.field(default_factory=list)
    normal_front: list[float] = dataclasses.field(default_factory=list)
    normal_back: list[float] = dataclasses.field(default_factory=list)
    silhouette: list[float] = dataclasses.field(default_factory=list)

    def append(self, losses: RefineLosses) -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).append(float(getattr(losses, f.name).detach()))

    def __len__(self) -> int:
        return len(self.total)

    def as_dict(self) -> dict[str, list[float]]:
        """Plain lists keyed by term, for JSON."""
        return dataclasses.asdict(self)


@dataclasses.dataclass
class RefineResult:
    """What :func:`refine_body` returns.

    Attributes:
        params: refined parameters (B = 1), detached.
        history: the loss at every iteration (evaluated before that iteration's step).
            After an early stop ``params`` are those of the last evaluation; otherwise
            they are the ones after the last step.
        iterations: iterations run (loss evaluations).
        stopped_early: the plateau criterion ended the loop before ``settings.iterations``.
        seconds: wall time of the loop.
        predictor_calls: how often the normal predictor was called.
        normal_before, normal_after: (H, W, 3) float32 front body normal maps (front camera
            frame, zeros off the body) of the initial and of the refined body, at the
            loop's resolution, for :func:`overlay_png`.
        cloth_front, cloth_back: (3, H, W) the last predicted clothed normals (targets).
        snapshots: (V, 3) float32 body-frame vertices every ``snapshot_every`` iterations
            and after the last one (empty when ``snapshot_every`` is 0).
        snapshot_iterations: the iteration of each snapshot (``iterations`` for the final).
    """

    params: BodyParams
    history: LossHistory
    iterations: int
    stopped_early: bool
    seconds: float
    predictor_calls: int
    normal_before: np.ndarray
    normal_after: np.ndarray
    cloth_front: torch.Tensor
    cloth_back: torch.Tensor
    snapshots: list[np.ndarray] = dataclasses.field(default_factory=list)
    snapshot_iterations: list[int] = dataclasses.field(default_factory=list)


# ---------------------------------------------------------------------- the loss


def _masked_l1(body: torch.Tensor, cloth: torch.Tensor, body_mask: torch.Tensor) -> torch.Tensor:
    """Mean |body - cloth| over channels and pixels where both have a normal.

    body: (H, W, 3), cloth: (H, W, 3) with zeros where no prediction, body_mask: (H, W).
    """
    valid = body_mask & (cloth.abs().sum(-1) > 0)
    if not bool(valid.any()):
        return body.sum() * 0.0  # keeps the graph (a zero gradient), no NaN
    return (body[valid] - cloth[valid]).abs().mean()


def refine_losses(maps: DiffMaps, cloth_front: torch.Tensor, cloth_back: torch.Tensor,
                  mask: torch.Tensor, settings: RefineSettings) -> RefineLosses:
    """The loop's loss for one render (see the module docstring).

    Args:
        maps: the body's differentiable render (H = W = size).
        cloth_front, cloth_back: (3, H, W) predicted clothed normals, front camera frame,
            zeros where the predictor has none; treated as constants.
        mask: (H, W) float in [0, 1] (or bool) person mask.
        settings: the weights.
    """
    n = maps.silhouette.shape[0]
    for name, t in (("cloth_front", cloth_front), ("cloth_back", cloth_back)):
        if tuple(t.shape) != (3, n, n):
            raise ValueError(f"{name} must be (3, {n}, {n}), got {tuple(t.shape)}")
    if tuple(mask.shape) != (n, n):
        raise ValueError(f"mask must be ({n}, {n}), got {tuple(mask.shape)}")
    dt = maps.normal_front.dtype
    front = _masked_l1(maps.normal_front, cloth_front.detach().permute(1, 2, 0).to(dt), maps.mask)
    back = _masked_l1(maps.normal_back, cloth_back.detach().permute(1, 2, 0).to(dt), maps.mask)
    excess = maps.silhouette - mask.to(dt)
    sil = (excess.clamp(min=0) + settings.uncovered_weight * (-excess).clamp(min=0)).mean()
    total = settings.lambda_normal * (settings.front_weight * front + settings.back_weight * back) \
        + settings.lambda_silhouette * sil
    return RefineLosses(total=total, normal_front=front, normal_back=back, silhouette=sil)


# ---------------------------------------------------------------------- the loop


def _mask_tensor(mask, size: int, dtype: torch.dtype) -> torch.Tensor:
    """(H, W) bool/float mask -> (size, size) float in [0, 1] (area-resized if needed)."""
    m = mask.detach().cpu().numpy() if isinstance(mask, torch.Tensor) else np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be (H, W), got {m.shape}")
    m = m.astype(np.float32)
    if m.shape != (size, size):
        m = resize_mask(m, size)
    return torch.from_numpy(np.clip(m, 0.0, 1.0)).to(dtype)


def _chw(maps_hw3: torch.Tensor) -> torch.Tensor:
    return maps_hw3.detach().permute(2, 0, 1).contiguous()


def _predict(predict_normals: NormalPredictor, maps: DiffMaps,
             dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        out = predict_normals(_chw(maps.normal_front), _chw(maps.normal_back))
    if not (isinstance(out, tuple | list) and len(out) == 2):
        raise TypeError("predict_normals must return (cloth_front, cloth_back)")
    n = maps.silhouette.shape[0]
    result = []
    for name, t in zip(("cloth_front", "cloth_back"), out, strict=True):
        t = torch.as_tensor(t).detach().to(dtype)
        if tuple(t.shape) != (3, n, n):
            raise ValueError(f"predict_normals returned {name} of shape {tuple(t.shape)}, "
                             f"expected (3, {n}, {n}) (the loop's resolution)")
        result.append(t)
    return result[0], result[1]


@deterministic()
def refine_body(body: BodyModel, params: BodyParams, camera: OrthoCamera,
                mask: np.ndarray | torch.Tensor, predict_normals: NormalPredictor,
                settings: RefineSettings | None = None) -> RefineResult:
    """Refine one body against predicted clothed normals and a person mask.

    Args:
        body: the body model.
        params: initial parameters, B = 1 (e.g. the fitted body); not modified.
        camera: body frame -> NDC of the image (its ``image_size`` is irrelevant: the loop
            renders at ``settings.size``).
        mask: (H, W) bool or float person mask, numpy or torch; resized (area) to
            ``settings.size`` if needed.
        predict_normals: ``(body_front, body_back) -> (cloth_front, cloth_back)``, all
            (3, size, size) unit normals in the front camera frame, zeros off the person /
            body; the image is bound inside the callable by the caller. Called without
            gradients at iteration 0 and every ``settings.repredict_every`` iterations.
        settings: :class:`RefineSettings`.

    Returns:
        :class:`RefineResult`.
    """
    s = settings or RefineSettings()
    if params.batch_size != 1:
        raise ValueError(f"refine_body refines one body, got a batch of {params.batch_size}")
    start = time.perf_counter()
    dt, size = body.dtype, int(s.size)
    target_mask = _mask_tensor(mask, size, dt)
    renderer = DiffRenderer(body.faces, size=size).to(body.device)

    init = body.clamp(params.detach().to(dtype=dt, device=body.device))
    leaves = {f: getattr(init, f).clone().requires_grad_(f in s.optimize)
              for f in ("shape", "global_orient", "body_pose")}
    # the translation's leaf is an offset (metres) along the camera's x and y axes only
    # (depth is invisible to the orthographic camera: see the module docstring)
    transl0 = init.transl.clone()
    leaves["transl"] = torch.zeros(1, 2, dtype=dt, device=body.device,
                                   requires_grad="transl" in s.optimize)
    image_axes = torch.as_tensor(camera.rotation[:2], dtype=dt, device=body.device)  # (2, 3)

    def current() -> BodyParams:
        return BodyParams(shape=leaves["shape"], global_orient=leaves["global_orient"],
                          body_pose=leaves["body_pose"],
                          transl=transl0 + leaves["transl"] @ image_axes)

    opt = torch.optim.Adam([leaves[f] for f in s.optimize], lr=s.lr) if s.optimize else None

    history = LossHistory()
    snapshots: list[np.ndarray] = []
    snapshot_iterations: list[int] = []
    best, waited, stopped_early, calls = math.inf, 0, False, 0
    cloth_front = cloth_back = None
    normal_before = None
    for it in range(int(s.iterations)):
        out = body(current())
        maps = renderer.render(camera.to_ndc(out.vertices[0]))
        if it == 0:
            normal_before = maps.normal_front.detach().cpu().numpy().astype(np.float32)
        if s.snapshot_every and it % s.snapshot_every == 0:
            snapshots.append(out.vertices[0].detach().cpu().numpy().astype(np.float32))
            snapshot_iterations.append(it)
        if it % int(s.repredict_every) == 0:
            cloth_front, cloth_back = _predict(predict_normals, maps, dt)
            calls += 1
        losses = refine_losses(maps, cloth_front, cloth_back, target_mask, s)
        history.append(losses)
        total = history.total[-1]
        if not math.isfinite(total):
            raise FloatingPointError(f"refinement loss is not finite at iteration {it}: {total}")
        if total < best * (1.0 - s.tolerance):
            best, waited = total, 0
        else:
            waited += 1
        if s.patience is not None and waited >= s.patience:
            stopped_early = True
            break
        if opt is not None:
            opt.zero_grad()
            losses.total.backward()
            opt.step()
            with torch.no_grad():  # projection onto the bounds
                clamped = body.clamp(current())
                for f in s.optimize:
                    if f != "transl":  # its +-50 m box cannot bind for a person in view
                        leaves[f].copy_(getattr(clamped, f))

    with torch.no_grad():
        final = current().detach().clone()
        out = body(final)
        after = renderer.render(camera.to_ndc(out.vertices[0]))
    if s.snapshot_every:
        snapshots.append(out.vertices[0].cpu().numpy().astype(np.float32))
        snapshot_iterations.append(len(history))
    return RefineResult(
        params=final, history=history, iterations=len(history), stopped_early=stopped_early,
        seconds=time.perf_counter() - start, predictor_calls=calls,
        normal_before=normal_before,
        normal_after=after.normal_front.cpu().numpy().astype(np.float32),
        cloth_front=cloth_front, cloth_back=cloth_back,
        snapshots=snapshots, snapshot_iterations=snapshot_iterations)


# ---------------------------------------------------------------------- drawing

#: weight of the body's normal colours over the image in overlays
OVERLAY_ALPHA = 0.6
#: colour (RGB) of the person mask's outline in overlays
MASK_OUTLINE_COLOR = (255, 220, 0)
#: matplotlib colour per loss term in the loss curve
CURVE_COLORS = {"total": "black", "normal_front": "tab:blue", "normal_back": "tab:red",
                "silhouette": "tab:green"}
#: the loss curve's lowest plotted value (terms at exactly 0 sit on it)
CURVE_FLOOR = 1e-4


def _put_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float,
              color=(255, 255, 255), outline=(0, 0, 0)) -> None:
    for col, thick in ((outline, 3), (color, 1)):
        if col is not None:
            cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, col, thick, cv2.LINE_AA)


def loss_curve_png(history: LossHistory, path: str | os.PathLike, *, width: int = 640,
                   height: int = 400) -> Path:
    """Plot every loss term per iteration (log scale) and write it atomically as PNG
    (:func:`icon.plots.line_plot`).

    Args:
        history: :attr:`RefineResult.history`.
        path: the PNG to write.
        width, height: the picture's size in pixels.
    """
    if len(history) == 0:
        raise ValueError("loss_curve_png: the history is empty")
    series = {k: (np.arange(len(v)), v) for k, v in history.as_dict().items()}
    return line_plot(series, path, title="refinement loss", xlabel="iteration",
                     ylabel="loss (log scale)", floor=CURVE_FLOOR, colours=CURVE_COLORS,
                     size=(width, height))


def _normal_rgb(maps) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) float normals or uint8 encoded map -> (uint8 RGB, (H, W) bool valid)."""
    m = maps.detach().cpu().numpy() if isinstance(maps, torch.Tensor) else np.asarray(maps)
    if m.ndim != 3 or m.shape[2] != 3:
        raise ValueError(f"normal maps must be (H, W, 3), got {m.shape}")
    if m.dtype == np.uint8:
        return m, np.any(m != 0, axis=-1)
    valid = np.linalg.norm(m, axis=-1) > 0
    return encode_normals(m, valid), valid


def _blend_panel(image: np.ndarray, mask: np.ndarray, maps, label: str) -> np.ndarray:
    rgb, valid = _normal_rgb(maps)
    size = rgb.shape[0]
    base = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32)
    out = np.where(valid[..., None], OVERLAY_ALPHA * rgb + (1.0 - OVERLAY_ALPHA) * base, base)
    out = np.ascontiguousarray(np.clip(np.rint(out), 0, 255).astype(np.uint8))
    m = cv2.resize(mask.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, MASK_OUTLINE_COLOR, 1, cv2.LINE_AA)
    _put_text(out, label, (6, max(14, size // 16)), max(0.35, size / 700.0))
    return out


def overlay_png(image_rgb: np.ndarray, mask: np.ndarray, body_before_maps, body_after_maps,
                path: str | os.PathLike) -> Path:
    """Before | after: the body's front normals blended over the image, side by side.

    The person mask's outline is drawn in :data:`MASK_OUTLINE_COLOR` on both panels, so a
    good refinement shows the body filling the outline. Written atomically as PNG.

    Args:
        image_rgb: (H, W, 3) uint8 image (resized to the maps' size).
        mask: (H, W) bool person mask (any size).
        body_before_maps, body_after_maps: (S, S, 3) float front normal maps (zeros off the
            body; :attr:`RefineResult.normal_before` / ``normal_after``) or uint8 encoded
            normal maps.
        path: the PNG to write.
    """
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image_rgb must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    mask = np.asarray(mask, dtype=bool)
    panels = [_blend_panel(image, mask, body_before_maps, "before"),
              _blend_panel(image, mask, body_after_maps, "after")]
    if panels[0].shape != panels[1].shape:
        raise ValueError("before and after maps must have the same size")
    write_image(path, tile_grid(panels, columns=2))
    return Path(path)


def render_snapshots(snapshots: Sequence[np.ndarray], faces, camera: OrthoCamera, *,
                     size: int = 256, image_rgb: np.ndarray | None = None,
                     labels: Sequence[str] | None = None) -> list[np.ndarray]:
    """Frames for :func:`loop_gif`: each snapshot's front normal map (ray-cast), over the
    image if given (blended with :data:`OVERLAY_ALPHA`), else over black.

    Args:
        snapshots: (V, 3) body-frame vertices (:attr:`RefineResult.snapshots`).
        faces: (F, 3) int triangles.
        camera: the loop's camera.
        size: frame side, pixels.
        image_rgb: optional (H, W, 3) uint8 background.
        labels: optional text per frame (e.g. ``f"it {i}"``).

    Returns:
        (size, size, 3) uint8 RGB frames.
    """
    cam = dataclasses.replace(camera, image_size=int(size))
    f = np.asarray(faces.cpu() if isinstance(faces, torch.Tensor) else faces)
    if image_rgb is None:
        base = np.zeros((size, size, 3), np.float32)
    else:
        base = cv2.resize(np.asarray(image_rgb), (size, size),
                          interpolation=cv2.INTER_AREA).astype(np.float32)
    frames = []
    for k, v in enumerate(snapshots):
        maps = RayCaster(np.asarray(v, dtype=np.float64), f, size=size).render("front", cam)
        blend = OVERLAY_ALPHA * maps.normal_rgb() + (1.0 - OVERLAY_ALPHA) * base
        out = np.where(maps.mask[..., None], blend if image_rgb is not None
                       else maps.normal_rgb().astype(np.float32), base)
        out = np.ascontiguousarray(np.clip(np.rint(out), 0, 255).astype(np.uint8))
        if labels is not None:
            _put_text(out, str(labels[k]), (6, max(14, size // 16)), max(0.35, size / 700.0))
        frames.append(out)
    return frames


def loop_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, *, fps: float = 8.0,
             loop: int = 0) -> Path:
    """Write (H, W, 3) uint8 RGB frames as an animated GIF, atomically.

    Args:
        frames: the frames, all the same size (e.g. :func:`render_snapshots`).
        path: the ``.gif`` to write.
        fps: frames per second.
        loop: how often the animation repeats (0: for ever).
    """
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("loop_gif: no frames")
    shapes = {f.shape for f in frames}
    if len(shapes) != 1 or frames[0].ndim != 3 or frames[0].shape[2] != 3:
        raise ValueError(f"frames must all be (H, W, 3), got {sorted(shapes)}")
    with atomic_path(path, suffix=".gif") as tmp:
        iio.imwrite(tmp, np.stack(frames).astype(np.uint8), extension=".gif",
                    duration=1000.0 / fps, loop=loop)
    return Path(path)
