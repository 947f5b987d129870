"""Fitting the body to frames: pose and shape from landmarks and the person mask.

The paper regresses its body with PyMAF (licence-gated body model, downloaded weights).
We fit instead, in the spirit of SMPLify: MediaPipe's 33 landmarks (2D with visibility,
and its 3D "world" landmarks) and the person mask constrain anny's shape, pose and a
weak-perspective camera, by gradient descent on

    w_keypoints * robust 2D reprojection of the body's MediaPipe-33 keypoints (weighted by
                  visibility and by how well each landmark corresponds to a body point)
  + w_bones     * (1 - cos) between the body's bone directions and the 3D landmarks' ones
  + w_silhouette* |S_body - S_mask| / area(S_mask) (about 1 - IoU), body-outside-mask
                  counted fully, mask-not-covered at ``silhouette_inside_weight`` (the
                  mask is the CLOTHED person's: clothes widen it beyond the body)
  + w_pose_prior* |body_pose|^2 (towards anny's rest pose) + joint limits (projection
                  onto the range-of-motion box after each step)
  + w_shape_prior*|shape - mean|^2 (+ projection onto the phenotype box; the fit starts
                  from ``mean``: the body's default shape, or ``shape_prior_mean``)
  + w_smooth    * robust (Charbonnier) acceleration of the 3D keypoints over time (video)

The "3D landmarks" are MediaPipe's world landmarks, or, with ``FitSettings.lifter`` set,
those corrected by the landmark lifter (:mod:`icon.hps.lifter`, trained on the project's
synthetic people). 3D landmarks that contradict the 2D ones in the image plane are not
used (:func:`icon.hps.lifter.lift_observations`: the lifted fall back to MediaPipe's, those
to none, when the fit takes the orientation from the 2D landmarks);
``FitResult.losses["landmarks_3d"]`` says which each frame got. A frame whose landmarks
have two contradicting readings (MediaPipe on the image and on its mirror image, one of
them upside down or turned about; :func:`icon.hps.landmarks.detect_landmarks`) is fitted
with each alone first, and the reading whose body covers the person mask better is kept
(``losses["landmarks_2d"]``: which; ``losses["readings"]``: each one's ``1 - IoU``).

Initialisation from the 3D landmarks: the global orientation comes from the torso frame
(hips and shoulders) of MediaPipe's world landmarks, the camera scale and offset from the
2D landmarks' extent, and a first phase fits the limbs to the 3D bone directions alone
before the image terms join. The silhouette term, the costliest, is used in the last
phase only; the steps before it need the body's keypoints alone, which
:meth:`~icon.body.model.BodyModel.posed_keypoints` gives without posing the mesh (the same
function, to float rounding). For a video, every frame is fitted in one batch with ONE
shared shape.

Frames (see :mod:`icon.render.camera`): the body lives in its body frame with zero
translation; the camera (FRONT_VIEW rotation, fitted scale and 2D offset) maps it to the
NDC frame of the square crop. MediaPipe's world frame is hip-centred metres with x to the
image right, y down and z away from the camera; :data:`MP_WORLD_TO_CAMERA` maps it to our
camera frame (x right, y up, z towards the viewer).

Determinism: :func:`fit_frames` runs under :func:`icon.determinism.deterministic`, so the
same observations and settings give the same bits run after run at a fixed torch thread
count (without it, the silhouette term's gradient scatter used float atomics with two or
more threads). Across thread counts the fit is not bit-identical: the body model's
forward pass of a batch (B = 5) already differs in its last bits between 1 and 2
threads (presumably its matrix products, which split their work by thread). Measured,
1 against 2 threads (torch 2.13, x86-64 CPU, default settings, no lifter, exact
observations of the test bodies):
one frame, fitted vertices within 0.21 cm (mean 0.05 cm); a 5-frame video, within 1.5 cm
(mean 0.21 cm), the shared shape and Adam carrying a difference in the last bits to a
slightly different optimum.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from icon.body import BodyParams
from icon.body.keypoints import MEDIAPIPE33
from icon.determinism import deterministic
from icon.hps.lifter import lift_observations, lifter_of
from icon.image import mask_iou, resize_mask
from icon.render.camera import FRONT_VIEW, OrthoCamera
from icon.render.diff import DiffRenderer

#: MediaPipe world (x right, y down, z away) -> camera frame (x right, y up, z to viewer)
MP_WORLD_TO_CAMERA = np.diag([1.0, -1.0, -1.0])

_I = {name: i for i, name in enumerate(MEDIAPIPE33)}
#: bones compared as 3D directions (pairs of MediaPipe landmarks)
BONES: tuple[tuple[str, str], ...] = tuple(
    (f"{s}_{a}", f"{s}_{b}") for s in ("left", "right")
    for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"),
                 ("ankle", "foot_index"), ("shoulder", "hip"))
) + (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), ("left_ear", "right_ear"))

#: how much each landmark's 2D position is trusted as the body point of the same name
#: (MediaPipe's hips sit higher and wider than the joint; face and hand points are small)
LANDMARK_TRUST = np.ones(33)
for _name in MEDIAPIPE33:
    if _name.endswith("hip"):
        LANDMARK_TRUST[_I[_name]] = 0.5
    elif any(k in _name for k in ("eye", "mouth", "ear", "pinky", "index", "thumb")):
        LANDMARK_TRUST[_I[_name]] = 0.3
    elif _name == "nose":
        LANDMARK_TRUST[_I[_name]] = 0.5

#: robust 2D residual scale, as a fraction of the image side
KEYPOINT_SIGMA = 0.04
#: Charbonnier epsilon of the temporal term (metres)
SMOOTH_EPS_M = 0.01
#: a fit whose median 2D keypoint error exceeds this fraction of the image side diverged
DIVERGED_FRACTION = 0.08


@dataclasses.dataclass
class Observation:
    """One frame, everything in CROP pixels of a ``size`` x ``size`` crop.

    Attributes:
        keypoints_px: (33, 2) MediaPipe 2D landmarks, pixels (u right, v down).
        visibility: (33,) in [0, 1].
        world: (33, 3) MediaPipe world landmarks (metres, hip-centred, x right, y down,
            z away from the camera) or None.
        mask: (size, size) bool person mask.
        size: crop side, pixels.
        source: the landmarks' reading (:attr:`icon.hps.landmarks.Landmarks.source`).
        alternative: a contradicting second reading of the same frame (same mask and
            size, no alternative of its own), or None: :func:`fit_frames` fits both and
            keeps the one whose body covers the mask better.
    """

    keypoints_px: np.ndarray
    visibility: np.ndarray
    world: np.ndarray | None
    mask: np.ndarray
    size: int
    source: str = "direct"
    alternative: Observation | None = None


@dataclasses.dataclass
class FitSettings:
    """Optimisation settings (the workflow's ``hps`` config section)."""

    #: 150 steps: 30 on the 3D bones alone, 45 more with the 2D landmarks, 75 with the
    #: silhouette too. 120 (15 / 30 / 75) matched it on the VALIDATION split (``python -m
    #: icon.bench hps --splits val``: PA-MPJPE 63.86 against 64.28 mm, mask IoU 0.768
    #: against 0.769) for 0.3 s less an image, and was the default for a day; the test
    #: split of unseen pose families then showed what val cannot (it has none of them):
    #: the high kick of test-nfp subject 0 fitted 24 mm worse in both its views (PA-MPJPE
    #: 83.8 -> 87.9 mm over the split, every other frame within 2 mm), so the longer
    #: landmark phases stay.
    iterations: int = 150
    silhouette_size: int = 256
    w_keypoints: float = 1.0
    w_bones: float = 32.0
    w_silhouette: float = 1.0
    #: weight of mask pixels the body does not cover (clothes, or a body too thin),
    #: relative to body pixels outside the mask (a body too fat, or misplaced). Not in
    #: the workflow's config (a new key there would rerun every cached fit): on the val
    #: split 0.5 changes the joint and vertex errors by < 1 mm; benches set it with
    #: ``--fit silhouette_inside_weight=...``
    silhouette_inside_weight: float = 1.0
    w_pose_prior: float = 0.005
    w_shape_prior: float = 0.01
    #: the fit's initial shape and its shape prior's centre (the body's shape
    #: coefficients): None, the body model's ``default_shape`` (anny: 0.5 each, whose age
    #: is a teenager's); "population", its ``population_shape`` (anny: the synthetic
    #: people's mean, :data:`icon.body.anny_body.POPULATION_SHAPE`, an adult); or the
    #: values. "population" fits the bodies better (``python -m icon.bench hps``, PA-MPJPE /
    #: PA-V2V / shape V2V in mm: val 57.8 / 89.5 / 14.1 -> 56.4 / 86.2 / 13.7, test-fp
    #: 52.6 / 73.6 / 13.5 -> 51.4 / 71.2 / 12.5, test-nfp 85.0 / 103.9 / 22.9 -> 85.3 /
    #: 104.1 / 21.2) but not the clothed meshes made from them (12 val frames, our fit +
    #: the loop + the implicit function, Chamfer after ICP: 3.64 -> 3.71 cm on the 11
    #: frames other than a chaotic bad fit; the real scan's chain 2.22 -> 2.36 cm, worse on
    #: 7 of its 8 views): the normal networks were trained on the bodies this fit gives
    #: at the default (rule ``fitted_bodies``), so the change waits for their retraining.
    #: Not in the workflow's config; benches set it with ``--fit``.
    shape_prior_mean: str | tuple[float, ...] | None = None
    w_smooth: float = 0.1
    lr: float = 0.03
    #: fractions of the iterations: 3D-bones-only phase, then silhouette phase start
    bones_phase: float = 0.2
    silhouette_phase: float = 0.5
    #: the landmark lifter whose keypoints replace MediaPipe's world landmarks in the
    #: bones term and the initial orientation (:mod:`icon.hps.lifter`): None (MediaPipe's
    #: world landmarks as they are), "packaged" or a checkpoint path
    lifter: str | None = None
    #: the silhouette term renders the body's :meth:`~icon.body.model.BodyModel.
    #: coarse_mesh` (anny: 7,000 of its 27,420 triangles, on its own vertices, posed
    #: with the keypoints by :meth:`~icon.body.model.BodyModel.posed_points`) instead of
    #: the whole mesh. Not in the workflow's config (as ``silhouette_inside_weight``).
    coarse_silhouette: bool = True


@dataclasses.dataclass
class FitResult:
    """The fitted body and camera of one frame."""

    params: object  # BodyParams, B = 1
    camera: OrthoCamera
    losses: dict[str, float]
    ok: bool
    reason: str | None


def _rotvec_from_matrix(r: np.ndarray) -> np.ndarray:
    import roma  # lazy: roma takes 1.2 s to import (torch._dynamo); only this needs it

    return roma.rotmat_to_rotvec(torch.as_tensor(r, dtype=torch.float64)).numpy()


def initial_orientation(obs: Observation) -> np.ndarray:
    """(3,) global_orient (axis-angle) from the torso frame of the landmarks.

    Uses the world landmarks when present; otherwise the 2D shoulders and hips, assuming
    an upright person (facing the camera if the subject's left shoulder is on the right).
    """
    if obs.world is not None:
        w = np.asarray(obs.world, dtype=np.float64) @ MP_WORLD_TO_CAMERA.T
    else:  # 2D only: lift with zero depth
        uv = np.asarray(obs.keypoints_px, dtype=np.float64)
        w = np.stack([uv[:, 0], -uv[:, 1], np.zeros(len(uv))], 1)
    left = w[_I["left_hip"]] - w[_I["right_hip"]] + w[_I["left_shoulder"]] - w[_I["right_shoulder"]]
    up = (w[_I["left_shoulder"]] + w[_I["right_shoulder"]] - w[_I["left_hip"]] - w[_I["right_hip"]])
    x = left / max(np.linalg.norm(left), 1e-9)
    z = up - (up @ x) * x
    if np.linalg.norm(z) < 1e-9:
        z = np.array([0.0, 1.0, 0.0])
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    r_obs = np.stack([x, y, z], axis=1)  # body axes in camera coordinates
    return _rotvec_from_matrix(FRONT_VIEW.T @ r_obs)


def _shape_prior_mean(body, s: FitSettings) -> torch.Tensor:
    """(S,) the fit's initial shape and its prior's centre (see :class:`FitSettings`)."""
    if s.shape_prior_mean is None:
        return body.default_shape.detach().clone()
    if isinstance(s.shape_prior_mean, str):
        if s.shape_prior_mean != "population" or not hasattr(body, "population_shape"):
            raise ValueError(f"shape_prior_mean {s.shape_prior_mean!r}: the names known are "
                             f"'population' (for a body model with a population_shape), "
                             f"else give {body.num_shape} values or null")
        return body.population_shape.detach().clone()
    mean = torch.as_tensor(s.shape_prior_mean, dtype=body.dtype, device=body.default_shape.device)
    if mean.shape != (body.num_shape,):
        raise ValueError(f"shape_prior_mean must have {body.num_shape} values (the body's "
                         f"{', '.join(body.shape_names)}), got {tuple(mean.shape)}")
    lo, hi = body.shape_lower, body.shape_upper
    if bool(((mean < lo) | (mean > hi)).any()):
        raise ValueError(f"shape_prior_mean {mean.tolist()} is outside the body's shape "
                         f"bounds [{lo.tolist()}, {hi.tolist()}]")
    return mean


def _project(points: torch.Tensor, log_scale: torch.Tensor, offset: torch.Tensor,
             rotation: torch.Tensor) -> torch.Tensor:
    """Body frame (B, N, 3) -> NDC (B, N, 3) with per-frame scale and 2D offset."""
    ndc = torch.exp(log_scale)[:, None, None] * (points @ rotation.T)
    return ndc + torch.cat([offset, torch.zeros_like(offset[:, :1])], 1)[:, None, :]


def _to_px(ndc_xy: torch.Tensor, size: int) -> torch.Tensor:
    return torch.stack([(ndc_xy[..., 0] + 1) * size / 2, (1 - ndc_xy[..., 1]) * size / 2], -1)


#: landmark indices of the two ends of every bone
_BONE_A = torch.tensor([_I[p] for p, _ in BONES])
_BONE_B = torch.tensor([_I[q] for _, q in BONES])


def _weighted_mean(values: torch.Tensor, weights: torch.Tensor, per_frame: bool
                   ) -> torch.Tensor:
    """The mean of (B, K) ``values`` weighted by (B, K) ``weights``: one mean over all the
    frames' weights (a video, whose frames share one body shape), or, ``per_frame``, each
    frame's own weighted mean averaged over the frames (frames fitted independently: then
    a frame's fit does not depend on the frames it is batched with, Adam being invariant
    to the gradient's scale)."""
    if per_frame:
        return ((values * weights).sum(1) / weights.sum(1).clamp(min=1e-6)).mean()
    return (values * weights).sum() / weights.sum().clamp(min=1e-6)


def _bone_loss(kp_cam: torch.Tensor, world_cam: torch.Tensor, vis: torch.Tensor,
               has_world: torch.Tensor, per_frame: bool) -> torch.Tensor:
    a, b = _BONE_A, _BONE_B
    d_body = torch.nn.functional.normalize(kp_cam[:, b] - kp_cam[:, a], dim=-1)
    d_obs = torch.nn.functional.normalize(world_cam[:, b] - world_cam[:, a], dim=-1)
    w = torch.minimum(vis[:, a], vis[:, b]) * has_world[:, None]
    return _weighted_mean(1.0 - (d_body * d_obs).sum(-1), w, per_frame)


@deterministic()
def fit_frames(body, observations: list[Observation], *, video: bool,
               settings: FitSettings | None = None) -> list[FitResult]:
    """Fit the body to every observation (one batch); see the module docstring.

    Args:
        body: a :class:`~icon.body.BodyModel`.
        observations: the frames (all with the same crop size).
        video: one shared shape and temporal smoothness (frames in time order).
        settings: optimisation settings.

    Returns:
        One :class:`FitResult` per observation, in order.
    """
    s = settings or FitSettings()
    if not observations:
        return []
    sizes = {o.size for o in observations}
    if len(sizes) != 1:
        raise ValueError(f"observations must share one crop size, got {sorted(sizes)}")
    observations, readings = _choose_readings(body, observations, s)
    results = _fit(body, observations, video=video, settings=s)
    for i, r in enumerate(results):
        r.losses["landmarks_2d"] = observations[i].source
        if i in readings:
            r.losses["readings"] = readings[i]
    return results


def _choose_readings(body, observations: list[Observation], s: FitSettings
                     ) -> tuple[list[Observation], dict[int, dict[str, float | None]]]:
    """Each frame's one reading of the landmarks.

    Where a frame has two that contradict each other (:attr:`Observation.alternative`),
    each is fitted alone (image mode, the same settings) and the one whose fitted body
    covers the person mask better (lower ``1 - IoU`` of the body's silhouette, rendered
    whole, against the mask) is kept: the mask is the one evidence the two readings
    share, and a body fitted upside down or turned about does not fill it. A reading
    whose fit diverges loses.

    Returns:
        The observations without alternatives, and per such frame (by index) each
        reading's ``1 - IoU`` (None: diverged).
    """
    out = [dataclasses.replace(o, alternative=None) for o in observations]
    two = [i for i, o in enumerate(observations) if o.alternative is not None]
    if not two:
        return out, {}
    trials = [out[i] for i in two] + [observations[i].alternative for i in two]
    fits = _fit(body, trials, video=False, settings=s)
    scores: dict[int, dict[str, float | None]] = {}
    for j, i in enumerate(two):
        pair = [(trials[j], fits[j]), (trials[len(two) + j], fits[len(two) + j])]
        errors = [_mask_error(body, fit, o) if fit.ok else math.inf for o, fit in pair]
        scores[i] = {o.source: None if math.isinf(e) else round(e, 4)
                     for (o, _), e in zip(pair, errors, strict=True)}
        out[i] = pair[int(np.argmin(errors))][0]
    return out, scores


def _mask_error(body, fit: FitResult, o: Observation) -> float:
    """1 - IoU of the fitted body's silhouette (whole mesh, crop resolution) and the mask."""
    from icon.render.raycast import RayCaster  # lazy: needed for two-reading frames only

    with torch.no_grad():
        vertices = body(fit.params).vertices[0].numpy()
    sil = RayCaster(vertices, body.faces.numpy(), size=o.size).render("front", fit.camera).mask
    return 1.0 - mask_iou(sil, o.mask)


def _fit(body, observations: list[Observation], *, video: bool, settings: FitSettings
         ) -> list[FitResult]:
    """:func:`fit_frames` for observations of one reading each."""
    s = settings
    size = observations[0].size
    observations, sources = lift_observations(lifter_of(s.lifter), observations)
    n = len(observations)
    dt = body.dtype
    kp_obs = torch.tensor(np.stack([o.keypoints_px for o in observations]), dtype=dt)
    vis = torch.tensor(np.stack([o.visibility for o in observations]), dtype=dt).clamp(0, 1)
    trust = torch.tensor(LANDMARK_TRUST, dtype=dt)
    has_world = torch.tensor([o.world is not None for o in observations], dtype=dt)
    world = np.stack([(o.world if o.world is not None else np.zeros((33, 3))) @ MP_WORLD_TO_CAMERA.T
                      for o in observations])
    world_cam = torch.tensor(world, dtype=dt)
    rotation = torch.tensor(FRONT_VIEW, dtype=dt)
    masks = torch.tensor(np.stack([resize_mask(o.mask, s.silhouette_size) for o in observations]),
                         dtype=dt)

    # ---- initial values -------------------------------------------------------------
    params = body.default_params(1 if video else n)
    prior_mean = _shape_prior_mean(body, s)
    shape = prior_mean.expand_as(params.shape).clone().requires_grad_(True)
    orient = torch.tensor(np.stack([initial_orientation(o) for o in observations]), dtype=dt)
    orient.requires_grad_(True)
    pose = torch.zeros(n, body.num_joints, 3, dtype=dt, requires_grad=True)
    with torch.no_grad():
        p0 = BodyParams(shape=shape.expand(n, -1), global_orient=orient, body_pose=pose,
                        transl=torch.zeros(n, 3, dtype=dt))
        kp0 = body.keypoints(body(p0), "mediapipe33")
        log_scale, offset = _initial_camera(kp0, kp_obs, vis * trust, rotation, size)
    log_scale.requires_grad_(True)
    offset.requires_grad_(True)

    lower, upper = body.bounds()
    sl = body.param_slices()
    pose_lo = lower[sl["body_pose"]].reshape(body.num_joints, 3)
    pose_hi = upper[sl["body_pose"]].reshape(body.num_joints, 3)
    opt = torch.optim.Adam([shape, orient, pose, log_scale, offset], lr=s.lr, fused=True)
    if s.coarse_silhouette:
        sil_index, sil_faces = body.coarse_mesh()
    else:
        sil_index, sil_faces = None, body.faces
    renderer = DiffRenderer(sil_faces, size=s.silhouette_size)
    iters = max(int(s.iterations), 1)
    bones_end = int(iters * s.bones_phase)
    sil_start = int(iters * s.silhouette_phase)
    losses: dict[str, torch.Tensor] = {}
    for it in range(iters):
        opt.zero_grad()
        p = BodyParams(shape=shape.expand(n, -1), global_orient=orient, body_pose=pose,
                       transl=torch.zeros(n, 3, dtype=dt))
        silhouette = it >= sil_start and s.w_silhouette > 0
        if silhouette and sil_index is not None:  # the coarse mesh's vertices alone
            kp, sil_vertices = body.posed_points(p, "mediapipe33", sil_index)
        elif silhouette:  # the whole mesh
            out = body(p)
            kp, sil_vertices = body.keypoints(out, "mediapipe33"), out.vertices
        else:  # the keypoints alone: the same function, about half the cost
            kp = body.posed_keypoints(p, "mediapipe33")
        kp_cam = kp @ rotation.T
        losses = {"bones": s.w_bones * _bone_loss(kp_cam, world_cam, vis, has_world,
                                                  per_frame=not video),
                  "pose_prior": s.w_pose_prior * pose.square().sum() / n,
                  # per body shape (one for a video, one per frame otherwise), so that a
                  # frame fitted alone or among others has the same prior
                  "shape_prior": s.w_shape_prior * (shape - prior_mean).square().sum()
                  / shape.shape[0]}
        if it >= bones_end:
            px = _to_px(_project(kp, log_scale, offset, rotation)[..., :2], size)
            r2 = ((px - kp_obs) / size).square().sum(-1)
            rho = r2 / (r2 + KEYPOINT_SIGMA**2)
            w = vis * trust
            losses["keypoints"] = s.w_keypoints * _weighted_mean(rho, w, per_frame=not video)
        if video and n >= 3 and s.w_smooth > 0:
            acc = kp_cam[2:] - 2 * kp_cam[1:-1] + kp_cam[:-2]
            charb = torch.sqrt(acc.square().sum(-1) + SMOOTH_EPS_M**2) - SMOOTH_EPS_M
            losses["smooth"] = s.w_smooth * charb.mean()
        if silhouette:
            ndc = _project(sil_vertices, log_scale, offset, rotation)
            sil = torch.stack([renderer.silhouette(ndc[i]) for i in range(n)])
            # normalised by the mask's area: about 1 - IoU, whatever the image size
            area = masks.sum((1, 2)).clamp(min=1.0)
            outside = (sil * (1 - masks)).sum((1, 2)) / area
            uncovered = ((1 - sil) * masks).sum((1, 2)) / area
            losses["silhouette"] = s.w_silhouette * (
                outside + s.silhouette_inside_weight * uncovered).mean()
        total = sum(losses.values())
        total.backward()
        if it < bones_end:  # camera is meaningless before the image terms join
            log_scale.grad, offset.grad = None, None
        opt.step()
        with torch.no_grad():  # projection onto the bounds
            shape.clamp_(0.0, 1.0)
            pose.copy_(torch.maximum(torch.minimum(pose, pose_hi), pose_lo))

    return _results(body, observations, shape, orient, pose, log_scale, offset, rotation,
                    {k: float(v.detach()) for k, v in losses.items()}, size, video, sources)


def _initial_camera(kp_body: torch.Tensor, kp_obs: torch.Tensor, w: torch.Tensor,
                    rotation: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame log-scale and NDC offset matching the body's keypoints to the landmarks'
    weighted centroid and spread (a weighted 2D similarity without rotation)."""
    xy_body = (kp_body @ rotation.T)[..., :2]
    obs_ndc = torch.stack([kp_obs[..., 0] * 2 / size - 1, 1 - kp_obs[..., 1] * 2 / size], -1)
    wn = w / w.sum(1, keepdim=True).clamp(min=1e-6)
    cb = (wn[..., None] * xy_body).sum(1)
    co = (wn[..., None] * obs_ndc).sum(1)
    sb = ((wn * (xy_body - cb[:, None]).square().sum(-1)).sum(1)).sqrt()
    so = ((wn * (obs_ndc - co[:, None]).square().sum(-1)).sum(1)).sqrt()
    scale = (so / sb.clamp(min=1e-6)).clamp(min=1e-3)
    return torch.log(scale), co - scale[:, None] * cb


def _results(body, observations, shape, orient, pose, log_scale, offset, rotation, losses,
             size, video, sources) -> list[FitResult]:
    n = len(observations)
    results = []
    with torch.no_grad():
        p = BodyParams(shape=shape.expand(n, -1).detach(), global_orient=orient.detach(),
                       body_pose=pose.detach(), transl=torch.zeros(n, 3, dtype=body.dtype))
        kp = body.keypoints(body(p), "mediapipe33")
        px = _to_px(_project(kp, log_scale, offset, rotation)[..., :2], size).numpy()
    for i, o in enumerate(observations):
        err = np.linalg.norm(px[i] - o.keypoints_px, axis=1)
        visible = o.visibility > 0.5
        median = float(np.median(err[visible])) if visible.any() else float("nan")
        finite = all(math.isfinite(v) for v in losses.values()) and math.isfinite(median)
        ok = finite and median <= DIVERGED_FRACTION * size
        reason = None if ok else (
            "diverged: non-finite loss" if not finite else
            f"diverged: median keypoint error {median:.1f} px > {DIVERGED_FRACTION * size:.0f} px")
        scale = float(torch.exp(log_scale[i].detach()))
        camera = OrthoCamera(rotation=FRONT_VIEW.copy(), scale=scale,
                             translation=np.array([*offset[i].detach().numpy(), 0.0]),
                             image_size=size)
        one = slice(i, i + 1)
        params_i = BodyParams(shape=p.shape[one].clone(), global_orient=p.global_orient[one],
                              body_pose=p.body_pose[one], transl=p.transl[one])
        results.append(FitResult(params=params_i, camera=camera,
                                 losses=dict(losses, keypoint_median_px=median, video=video,
                                             landmarks_3d=sources[i]),
                                 ok=ok, reason=reason))
    return results
