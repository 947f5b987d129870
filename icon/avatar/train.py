"""Training an animatable avatar from per-frame clothed meshes of one subject (SCANimate-style).

Input: F posed clothed meshes (body frame, metres) of one person, the body parameters of
each frame, and per-vertex visibility (what the frame's camera saw). Two stages:

1. **Skinning** (:mod:`icon.avatar.canonical`): ``skin_steps`` steps of SCANimate's cycle
   consistency over surface samples of the frames, which refines the forward field
   ``w_fwd(x_c)`` and the inverse field ``w_inv(x_p, theta)`` starting from the body's
   closest-point weights. Every sample is then canonicalised with ``w_inv``; samples whose
   cycle residual exceeds ``max_cycle_m`` or that land farther than ``max_offset_m`` from
   the canonical body (contacts, where inverse skinning has no good answer) are dropped,
   and so are samples that no other frames agree with: a sample is kept only if at least
   ``consensus_fraction`` of the other frames have a canonical sample within
   ``consensus_radius_m`` of it (:func:`consensus_support`). A real surface is there in
   every frame (seen or guessed); a reconstruction's artefacts (fins at the silhouettes,
   flaps beside the hands) are where that one frame put them, and without this filter the
   shape learns the union of all frames' artefacts.
2. **Shape** (:mod:`icon.avatar.shape`): ``shape_steps`` steps of IGR on the canonical
   samples, each with its frame's pose codes and its visibility weight. With the frames'
   person masks (``silhouettes``), the free points of each step are also skinned into
   their frame (the forward field, fixed by then) and projected by its camera; those the
   camera sees outside the frame's mask are pushed out of the shape
   (:func:`~icon.avatar.shape.silhouette_loss`): a mask is an observation in every frame,
   where a mesh's unseen side is a guess.

What is learned: the residual logits of both skinning fields and the clothing offset
``g`` of the SDF. What is not: the canonical body (shape coefficients are given), the
bone transforms (the body's), the base SDF ``d_body``. There are no pose-dependent
corrective deformations besides ``g``'s pose input.

Progress is logged (``logging``, and one JSON line per log step in ``history.jsonl``),
checkpointed atomically every ``checkpoint_every`` steps (``checkpoint.pt``, resumed
automatically when the settings and data match), and drawn in ``loss_curve.png``; the
result is ``avatar.pt`` (:func:`icon.avatar.animate.load_avatar`). Seeded: batches are a
function of ``(seed, stage, step)``, so an interrupted and resumed run ends with the same
parameters as an uninterrupted one, and the training runs under
:func:`icon.determinism.deterministic`, so that the same inputs and settings give the same
``avatar.pt`` bytes at a fixed thread count (it holds no timings). CPU by default, CUDA
when present.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from icon.avatar.animate import Avatar, save_avatar
from icon.avatar.canonical import (
    CANONICAL_MARGIN_M,
    WEIGHT_GRID_VOXEL_M,
    CanonicalSkinning,
    WeightGrid,
    body_weights_at,
    canonical_body,
    canonical_to_posed,
    cycle_losses,
    forward_lbs,
    joint_regions,
    pose_vector,
    unskin_normals,
)
from icon.avatar.shape import (
    UNSEEN_WEIGHT,
    CanonicalShape,
    igr_losses,
    silhouette_loss,
    visibility_weights,
)
from icon.body import load_body_model
from icon.body.model import BodyModel, BodyParams
from icon.determinism import deterministic
from icon.device import pick_device
from icon.geometry.check import check_mesh
from icon.geometry.mesh import vertex_normals_np
from icon.io import write_text
from icon.plots import curve_png
from icon.training import save_checkpoint

log = logging.getLogger(__name__)

CM_PER_M = 100.0
STAGE_SKINNING, STAGE_SHAPE, STAGE_DONE = "skinning", "shape", "done"


@dataclasses.dataclass(frozen=True)
class AvatarSettings:
    """Everything that decides a trained avatar.

    The defaults train in about 7 minutes on one CPU thread (measured: 0.16 s per
    skinning step, 0.37 s per shape step, plus about 30 s of sample preparation for 12-24
    frames; the step cost does not depend on the number of frames), see
    :mod:`icon.bench.avatar`."""

    seed: int = 0
    device: str | None = None  # None: CUDA when present, else the CPU
    # samples
    points_per_frame: int = 12288  # surface samples of each frame (area-uniform)
    # stage 1: skinning
    skin_steps: int = 200
    skin_frames_per_step: int = 4
    skin_points_per_step: int = 1024  # per frame
    skin_lr: float = 1e-3
    skin_width: int = 128
    skin_depth: int = 3
    skin_frequencies: int = 4
    prior_weight: float = 0.1  # on sum_j (w - w_body)^2; the cycle term is in cm^2
    weight_grid_voxel_m: float = WEIGHT_GRID_VOXEL_M
    max_cycle_m: float = 0.02
    max_offset_m: float = 0.15
    # cross-frame consensus: a canonical sample needs a neighbour within consensus_radius_m
    # in at least consensus_fraction of the other frames (0: off; needs >= 3 frames)
    consensus_radius_m: float = 0.02
    consensus_fraction: float = 0.25
    # stage 2: shape
    shape_steps: int = 1000
    shape_frames_per_step: int = 4
    shape_points_per_step: int = 1024  # surface points per frame; as many free points
    shape_lr: float = 1e-3
    sdf_width: int = 128
    sdf_depth: int = 4
    sdf_frequencies: int = 6
    pose_dim: int = 32  # 0: no pose conditioning
    surface_weight: float = 100.0  # on L_surface in metres (i.e. 1 per cm)
    normal_weight: float = 1.0
    eikonal_weight: float = 0.1
    unseen_weight: float = UNSEEN_WEIGHT
    free_sigma_m: tuple[float, float] = (0.01, 0.04)
    free_uniform_fraction: float = 0.125
    # the frames' person masks (when given to train_avatar): free points a frame sees more
    # than silhouette_margin_px outside its mask are pushed out of the shape (metres, as the
    # surface term; 0: off). On the real video mmhuman3d_single_person_demo (python -m
    # icon.bench avatar_real) the held-out IoU goes 0.9024 (off) -> 0.9074 (margin 1 px) ->
    # 0.9089 (margin 0); weight 1000 gives 0.9094 with the normals 0.6 / 2.2 degrees worse
    silhouette_weight: float = 100.0
    silhouette_margin_px: float = 0.0
    # bookkeeping
    log_every: int = 25
    checkpoint_every: int = 200

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------- data
@dataclasses.dataclass
class FrameSamples:
    """Surface samples of the frames, stacked: (F, N, ...) tensors on the training device."""

    points: torch.Tensor  # (F, N, 3) posed, metres
    normals: torch.Tensor  # (F, N, 3) posed unit normals
    visible: torch.Tensor  # (F, N) in [0, 1]
    prior: torch.Tensor  # (F, N, J_all) body weights at the closest posed-body point


def sample_mesh(vertices: np.ndarray, faces: np.ndarray, visibility: np.ndarray, n: int,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-uniform surface samples: (n, 3) points, (n, 3) interpolated vertex normals and
    (n,) interpolated visibility in [0, 1]."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    face = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)
    bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
    corners = f[face]
    points = np.einsum("nk,nkc->nc", bary, v[corners])
    vn = vertex_normals_np(v, f)
    normals = np.einsum("nk,nkc->nc", bary, vn[corners])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    vis = np.einsum("nk,nk->n", bary, np.asarray(visibility, dtype=np.float64)[corners])
    return points.astype(np.float32), normals.astype(np.float32), vis.astype(np.float32)


def _check_inputs(meshes, params, visibility) -> BodyParams:
    if len(meshes) == 0:
        raise ValueError("no frames to train on")
    if isinstance(params, BodyParams):
        params = [BodyParams(*(t[i:i + 1] for t in dataclasses.astuple(params)))
                  for i in range(params.batch_size)]
    if not (len(meshes) == len(params) == len(visibility)):
        raise ValueError(f"{len(meshes)} meshes, {len(params)} params and {len(visibility)} "
                         "visibility arrays: one of each per frame")
    for i, ((v, faces), vis) in enumerate(zip(meshes, visibility, strict=True)):
        check_mesh(v, faces, name=f"frame {i}")
        if np.asarray(vis).shape != (len(v),):
            raise ValueError(f"frame {i}: visibility must be (V,) = ({len(v)},), got "
                             f"{np.asarray(vis).shape}")
    return BodyParams(*(torch.cat([getattr(p, fld.name).detach().cpu().float() for p in params])
                        for fld in dataclasses.fields(BodyParams)))


def _fingerprint(meshes, params: BodyParams, visibility, silhouettes=None) -> str:
    h = hashlib.sha256()
    if silhouettes is not None:  # the masks and cameras decide the avatar too
        for camera, dist in zip(silhouettes.cameras, silhouettes.outside_px, strict=True):
            h.update(np.ascontiguousarray(dist == 0).tobytes())
            h.update(json.dumps(camera.as_dict(), sort_keys=True).encode())
    for (v, f), vis in zip(meshes, visibility, strict=True):
        h.update(np.ascontiguousarray(v, dtype=np.float32).tobytes())
        h.update(np.ascontiguousarray(f, dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(vis, dtype=bool).tobytes())
    for t in dataclasses.astuple(params):
        h.update(t.numpy().astype(np.float32).tobytes())
    return h.hexdigest()[:16]


@dataclasses.dataclass
class Silhouettes:
    """The frames' person masks as the shape stage reads them."""

    cameras: list  # F cameras (``to_pixels``: body frame -> pixels) of the masks
    outside_px: list[np.ndarray]  # F (H, W) float32 distance to the mask, pixels (0 inside)


def silhouettes_from_masks(cameras, masks) -> Silhouettes:
    """:class:`Silhouettes` of F (camera, (H, W) bool person mask) pairs; each mask must be
    its camera's ``image_size`` square."""
    import cv2  # lazy: only the masked training needs it

    out = []
    for k, (camera, mask) in enumerate(zip(cameras, masks, strict=True)):
        mask = np.asarray(mask, dtype=bool)
        size = int(camera.image_size)
        if mask.shape != (size, size):
            raise ValueError(f"frame {k}: mask {mask.shape}, its camera's image is {size}^2")
        if not mask.any():
            raise ValueError(f"frame {k}: the person mask is empty")
        out.append(cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
                   .astype(np.float32))
    return Silhouettes(list(cameras), out)


def outside_masks(silhouettes: Silhouettes, frames: torch.Tensor, posed: torch.Tensor,
                  margin_px: float) -> torch.Tensor:
    """(B, M) bool: posed points (B, M, 3) (body frame) of frames ``frames`` (B,) that their
    frame's camera sees more than ``margin_px`` outside its mask (outside the image counts
    as outside)."""
    out = torch.zeros(posed.shape[:2], dtype=torch.bool)
    pts = posed.detach().cpu().double().numpy()
    for b, k in enumerate(frames.tolist()):
        dist = silhouettes.outside_px[k]
        uv = np.asarray(silhouettes.cameras[k].to_pixels(pts[b]))
        u, v = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        h, w = dist.shape
        inside_image = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = np.full(len(u), np.inf, dtype=np.float32)
        d[inside_image] = dist[v[inside_image], u[inside_image]]
        out[b] = torch.from_numpy(d > margin_px)
    return out.to(posed.device)


def _generator(seed: int, stage: int, step: int) -> torch.Generator:
    g = torch.Generator()
    g.manual_seed(int(np.random.SeedSequence([seed, stage, step]).generate_state(1)[0]))
    return g


def _batch_index(g: torch.Generator, frames: int, per_step: int, points: int, available: int
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    f = torch.randperm(frames, generator=g)[:min(per_step, frames)]
    i = torch.randint(available, (len(f), points), generator=g)
    return f, i


class _Run:
    """State of one training run (what a checkpoint holds, plus the data)."""

    def __init__(self, avatar, settings: AvatarSettings, device: str):
        self.avatar = avatar
        self.settings = settings
        self.device = device
        self.opt_skin = torch.optim.Adam(avatar.skinning.parameters(), lr=settings.skin_lr)
        self.opt_shape = torch.optim.Adam(avatar.shape.parameters(), lr=settings.shape_lr)
        self.stage = STAGE_SKINNING
        self.step = 0  # steps done in the current stage
        self.history: list[dict] = []
        self.seconds = 0.0

    def payload(self, fingerprint: str) -> dict:
        return {"settings": self.settings.as_dict(), "fingerprint": fingerprint,
                "stage": self.stage, "step": self.step, "history": self.history,
                "seconds": self.seconds, "avatar": self.avatar.state_dict(),
                "opt_skin": self.opt_skin.state_dict(), "opt_shape": self.opt_shape.state_dict()}

    def load(self, payload: dict) -> None:
        self.avatar.load_state_dict(payload["avatar"])
        self.opt_skin.load_state_dict(payload["opt_skin"])
        self.opt_shape.load_state_dict(payload["opt_shape"])
        self.stage, self.step = payload["stage"], int(payload["step"])
        self.history, self.seconds = list(payload["history"]), float(payload["seconds"])


def _lr_factor(step: int, total: int) -> float:
    """Cosine decay from 1 to 0.1."""
    return 0.1 + 0.45 * (1.0 + math.cos(math.pi * min(step / max(total, 1), 1.0)))


# ---------------------------------------------------------------- the stages
def _skinning_step(run: _Run, data: FrameSamples, transforms, poses) -> dict:
    s = run.settings
    g = _generator(s.seed, 1, run.step)
    f, i = _batch_index(g, data.points.shape[0], s.skin_frames_per_step,
                        s.skin_points_per_step, data.points.shape[1])
    f, i = f.to(run.device), i.to(run.device)
    pts = data.points[f[:, None], i]
    prior = data.prior[f[:, None], i]
    losses = cycle_losses(run.avatar.skinning, pts, prior, transforms[f], poses[f])
    loss = losses.cycle * CM_PER_M ** 2 + s.prior_weight * (losses.prior_inv + losses.prior_fwd)
    for group in run.opt_skin.param_groups:
        group["lr"] = s.skin_lr * _lr_factor(run.step, s.skin_steps)
    run.opt_skin.zero_grad(set_to_none=True)
    loss.backward()
    run.opt_skin.step()
    return {"loss": loss.item(), "cycle_cm": losses.residual_m.item() * CM_PER_M,
            "prior_inv": losses.prior_inv.item(), "prior_fwd": losses.prior_fwd.item()}


@dataclasses.dataclass
class CanonicalSamples:
    """Canonicalised surface samples (kept ones only), per frame, padded to equal counts by
    repetition: (F, N, ...) tensors."""

    points: torch.Tensor
    normals: torch.Tensor
    weights: torch.Tensor  # (F, N) visibility weights
    kept: list[float]  # fraction of samples kept, per frame
    #: (F, N) and (F, N, 3): the canonical body's signed distance and its gradient at the
    #: points (``CanonicalShape.base``, fixed: computed once here, not at every step)
    base_distance: torch.Tensor
    base_gradient: torch.Tensor


def consensus_support(points: list[np.ndarray], valid: list[np.ndarray],
                      radius_m: float) -> list[np.ndarray]:
    """For each frame's (N_k, 3) canonical points, the fraction of the OTHER frames that
    have a valid point within ``radius_m`` of it: F arrays (N_k,) in [0, 1]. ``valid``:
    F (N_k,) bool masks of the points that count as neighbours."""
    frames = len(points)
    if frames < 2:
        return [np.ones(len(p)) for p in points]
    workers = torch.get_num_threads()  # the job's threads (Snakemake sets OMP_NUM_THREADS)
    trees = [cKDTree(p[v]) if v.any() else None for p, v in zip(points, valid, strict=True)]
    out = []
    for k, p in enumerate(points):
        count = np.zeros(len(p))
        for j, tree in enumerate(trees):
            if j == k or tree is None:
                continue
            dist, _ = tree.query(p, k=1, distance_upper_bound=radius_m, workers=workers)
            count += np.isfinite(dist)
        out.append(count / (frames - 1))
    return out


def canonicalise_samples(avatar, data: FrameSamples, transforms, poses,
                         settings: AvatarSettings, refined: bool = True) -> CanonicalSamples:
    """Canonicalise every sample with the inverse field and drop the unreliable ones
    (cycle residual, distance from the body, cross-frame consensus: see the module)."""
    sk = avatar.skinning
    frames = data.points.shape[0]
    canon, normals, ok, base = [], [], [], []
    with torch.no_grad():
        for k in range(frames):
            x_p = data.points[k:k + 1]
            a = transforms[k:k + 1]
            x_c, w = sk.canonicalise(x_p, data.prior[k:k + 1], a, poses[k:k + 1], refined)
            w_fwd, _ = sk.forward_weights(x_c, refined)
            residual = (forward_lbs(x_c, w_fwd, a) - x_p).norm(dim=-1)[0]
            normals.append(unskin_normals(data.normals[k:k + 1], w, a)[0])
            d, grad_d = avatar.shape.base(x_c[0])
            base.append((d, grad_d))
            canon.append(x_c[0])
            ok.append((residual <= settings.max_cycle_m) & (d.abs() <= settings.max_offset_m))
    if settings.consensus_fraction > 0 and frames >= 3:
        support = consensus_support([c.cpu().numpy() for c in canon],
                                    [o.cpu().numpy() for o in ok], settings.consensus_radius_m)
        ok = [o & torch.as_tensor(s >= settings.consensus_fraction, device=o.device)
              for o, s in zip(ok, support, strict=True)]
    pts, nrm, wts, kept, dist, grad = [], [], [], [], [], []
    for k in range(frames):
        idx = torch.nonzero(ok[k]).squeeze(1)
        if len(idx) == 0:
            raise RuntimeError(f"frame {k}: no sample survived canonicalisation")
        # pad to the full count by repeating kept samples (keeps (F, N) tensors)
        idx = idx[torch.arange(data.points.shape[1], device=idx.device) % len(idx)]
        pts.append(canon[k][idx])
        nrm.append(normals[k][idx])
        wts.append(visibility_weights(data.visible[k, idx], settings.unseen_weight)
                   .to(canon[k].device))
        kept.append(float(ok[k].float().mean()))
        dist.append(base[k][0][idx])
        grad.append(base[k][1][idx])
    return CanonicalSamples(torch.stack(pts), torch.stack(nrm), torch.stack(wts), kept,
                            torch.stack(dist), torch.stack(grad))


def free_points(surface: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor,
                sigmas: tuple[float, float], uniform_fraction: float,
                g: torch.Generator) -> torch.Tensor:
    """(B, N, 3) off-surface points: the surface points displaced by Gaussian noise (half
    with each sigma), the last ``uniform_fraction`` replaced by uniform points in [lo, hi]."""
    b, n, _ = surface.shape
    noise = torch.randn(b, n, 3, generator=g).to(surface)
    sigma = torch.where(torch.arange(n) < n // 2, sigmas[0], sigmas[1]).to(surface)
    pts = surface + noise * sigma[None, :, None]
    m = int(round(n * uniform_fraction))
    if m:
        u = torch.rand(b, m, 3, generator=g).to(surface)
        pts = torch.cat([pts[:, :n - m], lo + u * (hi - lo)], dim=1)
    return pts


def _shape_step(run: _Run, canon: CanonicalSamples, poses, transforms=None,
                silhouettes: Silhouettes | None = None) -> dict:
    s = run.settings
    g = _generator(s.seed, 2, run.step)
    f, i = _batch_index(g, canon.points.shape[0], s.shape_frames_per_step,
                        s.shape_points_per_step, canon.points.shape[1])
    f, i = f.to(run.device), i.to(run.device)
    sel = (f[:, None], i)
    pts, nrm, wts = canon.points[sel], canon.normals[sel], canon.weights[sel]
    free = free_points(pts, run.avatar.lo, run.avatar.hi, s.free_sigma_m,
                       s.free_uniform_fraction, g)
    shape = run.avatar.shape
    pose = poses[f]
    base = (canon.base_distance[sel], canon.base_gradient[sel])
    losses = igr_losses(lambda x: shape.value_and_gradient(x, pose), pts, nrm, wts, free,
                        surface_field=lambda x: shape.value_and_gradient(x, pose, base))
    loss = (s.surface_weight * losses.surface + s.normal_weight * losses.normal
            + s.eikonal_weight * losses.eikonal)
    row = {}
    if silhouettes is not None and s.silhouette_weight > 0:
        with torch.no_grad():  # the skinning is fixed in this stage
            w_fwd, _ = run.avatar.skinning.forward_weights(free)
            posed = forward_lbs(free, w_fwd, transforms[f])
        outside = outside_masks(silhouettes, f, posed, s.silhouette_margin_px)
        sil = silhouette_loss(losses.free_values, outside)
        loss = loss + s.silhouette_weight * sil
        row = {"silhouette_mm": sil.item() * 1000.0,
               "outside_fraction": float(outside.float().mean())}
    for group in run.opt_shape.param_groups:
        group["lr"] = s.shape_lr * _lr_factor(run.step, s.shape_steps)
    run.opt_shape.zero_grad(set_to_none=True)
    loss.backward()
    run.opt_shape.step()
    return {"loss": loss.item(), "surface_mm": losses.surface.item() * 1000.0,
            "normal": losses.normal.item(), "eikonal": losses.eikonal.item(), **row}


# ---------------------------------------------------------------- entry point
def build_avatar(body: BodyModel, shape: torch.Tensor, settings: AvatarSettings):
    """An untrained avatar for a subject of body shape ``shape`` (1, S) (CPU)."""
    canon = canonical_body(body, shape)
    verts = canon.vertices[0].detach().cpu().float()
    faces = body.faces.cpu()
    lo = verts.min(0).values - CANONICAL_MARGIN_M
    hi = verts.max(0).values + CANONICAL_MARGIN_M
    weights = body.skinning_weights.detach().cpu().float()
    grid = WeightGrid.from_body(verts.numpy(), faces.numpy(), weights.numpy(), lo.numpy(),
                                hi.numpy(), settings.weight_grid_voxel_m)
    skinning = CanonicalSkinning(grid, body.num_joints, settings.skin_width, settings.skin_depth,
                                 settings.skin_frequencies)
    shape_net = CanonicalShape(verts, faces, grid, joint_regions(body), settings.sdf_width,
                               settings.sdf_depth, settings.sdf_frequencies, settings.pose_dim)
    return Avatar(skinning, shape_net, shape.detach().cpu().float(), weights,
                  torch.linalg.inv(canon.joint_transforms[0].detach().cpu().float()),
                  body.canonical_pose.detach().cpu().float(), lo, hi, settings.as_dict())


def prepare_samples(body: BodyModel, meshes, params: BodyParams, visibility,
                    settings: AvatarSettings, device: str):
    """Transforms, pose codes and surface samples (with body priors) of every frame."""
    canon = canonical_body(body, params.shape[:1])
    transforms, out = canonical_to_posed(body, params.to(dtype=body.dtype), canon)
    faces = body.faces.cpu().numpy()
    w_body = body.skinning_weights.cpu().float().numpy()
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 77]))
    pts, nrm, vis, prior = [], [], [], []
    for k, ((v, f), visible) in enumerate(zip(meshes, visibility, strict=True)):
        p, n, s = sample_mesh(v, f, visible, settings.points_per_frame, rng)
        pts.append(p)
        nrm.append(n)
        vis.append(s)
        prior.append(body_weights_at(p, out.vertices[k].cpu().numpy(), faces, w_body))
    data = FrameSamples(*(torch.from_numpy(np.stack(a)).to(device) for a in (pts, nrm, vis, prior)))
    poses = pose_vector(params.body_pose.float(), body.canonical_pose.cpu().float()).to(device)
    return data, transforms.float().to(device), poses


@deterministic()
def train_avatar(meshes, params, visibility, out_dir: str | Path,
                 settings: AvatarSettings | None = None, *, body: BodyModel | None = None,
                 stop_after: int | None = None, restart_on_mismatch: bool = False,
                 silhouettes: Silhouettes | None = None):
    """Train an avatar from F frames of one subject.

    Args:
        meshes: F ``(vertices (V, 3), faces (F, 3))`` clothed meshes, body frame, metres.
        params: F :class:`BodyParams` (B = 1 each) or one with B = F; one subject (the
            shape of the first frame is used).
        visibility: F (V,) bool arrays: seen by the frame's camera.
        out_dir: where the checkpoint, log, curve and ``avatar.pt`` go.
        settings: :class:`AvatarSettings`.
        body: the body model (default: anny).
        stop_after: stop (with a checkpoint) after this many steps of this call, as an
            interrupted run would (for tests of resumption).
        restart_on_mismatch: a checkpoint in ``out_dir`` written for other settings or
            data is discarded (logged) and training starts afresh; by default it is an
            error (the workflow restarts, since a changed input makes the old run stale).
        silhouettes: the frames' person masks and their cameras
            (:func:`silhouettes_from_masks`, same order as ``meshes``): the shape stage then
            keeps the avatar out of what the frames saw as background
            (``silhouette_weight``, :func:`~icon.avatar.shape.silhouette_loss`). None: the
            meshes alone.

    Returns:
        The trained :class:`~icon.avatar.animate.Avatar` (None if stopped early).
    """
    settings = settings or AvatarSettings()
    body = body if body is not None else load_body_model("anny")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = pick_device(settings.device)
    params = _check_inputs(meshes, params, visibility)
    if silhouettes is not None and len(silhouettes.outside_px) != len(meshes):
        raise ValueError(f"{len(silhouettes.outside_px)} masks for {len(meshes)} frames")
    fingerprint = _fingerprint(meshes, params, visibility, silhouettes)
    torch.manual_seed(settings.seed)

    t0 = time.perf_counter()
    avatar = build_avatar(body, params.shape[:1], settings).to(device)
    run = _Run(avatar, settings, device)
    ckpt = out_dir / "checkpoint.pt"
    if ckpt.exists():
        payload = torch.load(ckpt, map_location=device, weights_only=False)
        if payload["settings"] != settings.as_dict() or payload["fingerprint"] != fingerprint:
            if not restart_on_mismatch:
                raise ValueError(f"{ckpt} was written for other settings or data; delete it "
                                 "or train into another folder")
            log.info("%s was written for other settings or data: training afresh", ckpt)
            payload = None
        if payload is not None:
            run.load(payload)
            log.info("resumed %s at stage %s step %d", ckpt, run.stage, run.step)
    data, transforms, poses = prepare_samples(body, meshes, params, visibility, settings, device)
    log.info("avatar: %d frames x %d samples prepared in %.1f s on %s", len(meshes),
             settings.points_per_frame, time.perf_counter() - t0, device)

    steps_this_call = 0

    def stopping() -> bool:
        return stop_after is not None and steps_this_call >= stop_after

    def save() -> None:
        save_checkpoint(ckpt, run.payload(fingerprint))
        write_text(out_dir / "history.jsonl", "".join(json.dumps(r) + "\n" for r in run.history))
        log.info("checkpoint at stage %s step %d: %s", run.stage, run.step, ckpt)

    def record(row: dict, offset: int) -> None:
        row = dict(row, stage=run.stage, step=run.step + offset, seconds=round(run.seconds, 1))
        run.history.append(row)
        log.info("avatar %s step %d/%d: %s", run.stage, run.step,
                 settings.skin_steps if run.stage == STAGE_SKINNING else settings.shape_steps,
                 ", ".join(f"{k} {v:.4g}" for k, v in row.items()
                           if isinstance(v, float) and k != "seconds"))

    # stage 1
    while run.stage == STAGE_SKINNING and run.step < settings.skin_steps:
        if stopping():
            save()
            return None
        tic = time.perf_counter()
        row = _skinning_step(run, data, transforms, poses)
        run.step += 1
        steps_this_call += 1
        run.seconds += time.perf_counter() - tic
        if run.step % settings.log_every == 0 or run.step == settings.skin_steps:
            record(row, 0)
        if run.step % settings.checkpoint_every == 0:
            save()
    if run.stage == STAGE_SKINNING:
        run.stage, run.step = STAGE_SHAPE, 0
        save()

    # stage 2
    tic = time.perf_counter()
    canon = canonicalise_samples(avatar, data, transforms, poses, settings)
    del data
    run.seconds += time.perf_counter() - tic
    log.info("canonicalised: %.1f %% of the samples kept (worst frame %.1f %%)",
             100 * float(np.mean(canon.kept)), 100 * min(canon.kept))
    while run.stage == STAGE_SHAPE and run.step < settings.shape_steps:
        if stopping():
            save()
            return None
        tic = time.perf_counter()
        row = _shape_step(run, canon, poses, transforms, silhouettes)
        run.step += 1
        steps_this_call += 1
        run.seconds += time.perf_counter() - tic
        if run.step % settings.log_every == 0 or run.step == settings.shape_steps:
            record(row, settings.skin_steps)
        if run.step % settings.checkpoint_every == 0:
            save()
    if run.stage == STAGE_SHAPE:
        run.stage = STAGE_DONE
        save()

    # no timings in avatar.pt: the same inputs and settings give the same bytes
    avatar.meta = {"kept": canon.kept, "fingerprint": fingerprint}
    save_avatar(avatar, out_dir / "avatar.pt")
    series = {"cycle cm": "cycle_cm", "surface mm": "surface_mm", "normal": "normal",
              "eikonal": "eikonal"}
    if any("silhouette_mm" in r for r in run.history):  # trained with the frames' masks
        series["silhouette mm"] = "silhouette_mm"
    curve_png(run.history, series, out_dir / "loss_curve.png", title="avatar losses")
    write_text(out_dir / "summary.json", json.dumps(
        {"train_seconds": round(run.seconds, 1), "kept": canon.kept,
         "final": run.history[-1] if run.history else None}, indent=1) + "\n")
    return avatar
