"""Fitting the body to a clothed 3D scan: the body under the clothes, in the scan's frame.

The analogue of the paper's "ground-truth body" for a real scan that comes without one
(:mod:`icon.bench.real`): anny's shape, pose and translation are moved, by Adam with the
projection onto :meth:`BodyModel.bounds` after each step (as :mod:`icon.hps.fit`), to
minimise

    w_outside    * mean relu(d_i)^2 over body vertices i, d_i = (v_i - c_i) . n_i the
                   signed distance of the vertex to the tangent plane of its closest scan
                   point c_i (n_i the outward normal of that scan triangle): > 0 is outside
                   the clothes. Strong, so that the body stays inside.
  + w_coverage   * mean rho(|s_j - v_nn(j)|) over points s_j sampled on the scan, v_nn(j)
                   the body vertex nearest to s_j, rho the Geman-McClure function of scale
                   COVERAGE_SIGMA_M: every part of the clothes wants some body near it
                   (without it a small body would satisfy the first term), robustly, so
                   that loose clothes (a jacket's hem, wide trousers) pull less.
  + w_keypoints  * robust distance of the body's MediaPipe-33 keypoints to given 3D
                   keypoints (e.g. :func:`triangulate` of the landmarks of several views
                   with known cameras), weighted per keypoint: the skeleton's guide
  + w_pose_prior * |body_pose|^2 + w_shape_prior * |shape - default|^2 (as the image fit)

Closest points (open3d) and nearest body vertices (a k-d tree) are found anew every
iteration and held fixed inside it, so every term is differentiable in the body. The
first ``keypoint_phase`` of the iterations use the keypoints and priors alone (the body
is first put where the skeleton says, then the surface terms join).

The scan needs consistently outward triangles (its normals decide inside from outside)
but not to be watertight; everything is in the body frame (metres, Z up, the body faces
-Y, the subject's left is +X).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial import cKDTree

from icon.body.model import BodyModel, BodyParams
from icon.geometry.check import check_mesh
from icon.geometry.query import MeshQuery
from icon.metrics.surface import sample_surface
from icon.render.camera import OrthoCamera

#: Geman-McClure scale of the coverage term (metres): about a suit's thickness
COVERAGE_SIGMA_M = 0.03
#: robust scale of the keypoint term (metres)
KEYPOINT_SIGMA_M = 0.05


@dataclasses.dataclass
class ScanFitSettings:
    """Optimisation settings of :func:`fit_body_to_scan` (see the module docstring)."""

    iterations: int = 150
    lr: float = 0.01
    #: chosen on a synthetic clothed subject (test-fp 0, loose trousers; pose and shape
    #: perturbed at the paper's scale, 12.0 cm per vertex; keypoints with 2 cm noise;
    #: 100 iterations): mean vertex error 2.14 / 1.78 / 1.10 / 1.31 / 1.32 cm for
    #: 1e3 / 5e3 / 2e4 / 5e4 / 1e5, with 6.1 / 1.6 / 0.4 / 0.2 / 0.3 % of the body's
    #: vertices more than 1 cm outside the clothes (the true body: 0.4 %)
    w_outside: float = 20000.0
    w_coverage: float = 1.0
    w_keypoints: float = 1.0
    w_pose_prior: float = 0.001
    w_shape_prior: float = 0.001
    keypoint_phase: float = 0.25
    #: points sampled on the scan for the coverage term (seeded)
    scan_samples: int = 5000
    seed: int = 0


@dataclasses.dataclass
class ScanFitResult:
    """The fitted body.

    Attributes:
        params: :class:`BodyParams` (B = 1), body frame of the scan.
        vertices: (V, 3) float64 posed body, metres.
        outside_fraction: fraction of body vertices outside the scan (d_i > 1 mm).
        losses: the last iteration's loss terms.
    """

    params: BodyParams
    vertices: np.ndarray
    outside_fraction: float
    losses: dict[str, float]


def triangulate(cameras: list[OrthoCamera], points_px: np.ndarray, weights: np.ndarray,
                iterations: int = 5, sigma_px: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """3D points from their pixels in several views with known orthographic cameras.

    Each view gives two linear equations per point (:meth:`OrthoCamera.to_pixels` is
    affine); they are solved in weighted least squares, then reweighted a few times
    (Geman-McClure of the pixel residual, scale ``sigma_px``) so that a view that got a
    point wrong (a swapped left and right) counts less.

    Args:
        cameras: N cameras, body frame -> NDC of each view's image.
        points_px: (N, K, 2) pixels (u right, v down) of K points in each view.
        weights: (N, K) confidence >= 0 (e.g. MediaPipe's visibility; 0: not seen).

    Returns:
        ((K, 3) float64 points, body frame, metres; (K,) float64 weight sums, 0 where
        fewer than two views constrain the point).
    """
    px = np.asarray(points_px, dtype=np.float64)
    w0 = np.clip(np.asarray(weights, dtype=np.float64), 0.0, None)
    n, k = w0.shape
    if px.shape != (n, k, 2) or len(cameras) != n:
        raise ValueError(f"{len(cameras)} cameras, points {px.shape}, weights {w0.shape}")
    rows_a, rows_b = [], []  # (N, 2, 3), (N, 2): pixel = A @ p + b
    for cam in cameras:
        half = cam.image_size / 2.0
        r, s, t = np.asarray(cam.rotation), cam.scale, np.asarray(cam.translation)
        rows_a.append(np.stack([s * half * r[0], -s * half * r[1]]))
        rows_b.append(np.array([(t[0] + 1.0) * half, (1.0 - t[1]) * half]))
    a, b = np.stack(rows_a), np.stack(rows_b)
    points = np.zeros((k, 3))
    w = w0.copy()
    for _ in range(iterations + 1):
        for j in range(k):
            sw = np.sqrt(w[:, j])[:, None, None]
            lhs = (sw * a).reshape(-1, 3)
            rhs = (sw[..., 0] * (px[:, j] - b)).reshape(-1)
            if np.count_nonzero(w[:, j]) >= 2:
                points[j] = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        residual = np.linalg.norm(np.einsum("nij,kj->nki", a, points) + b[:, None] - px, axis=2)
        w = w0 * (sigma_px**2 / (sigma_px**2 + residual**2)) ** 2  # (N, K)
    support = np.where((w0 > 0).sum(0) >= 2, w0.sum(0), 0.0)
    return points, support


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _geman_mcclure(r2: torch.Tensor, sigma: float) -> torch.Tensor:
    return r2 / (r2 + sigma**2)


def fit_body_to_scan(body: BodyModel, scan_vertices: np.ndarray, scan_faces: np.ndarray,
                     init: BodyParams, *, keypoints: np.ndarray | None = None,
                     keypoint_weights: np.ndarray | None = None,
                     settings: ScanFitSettings | None = None) -> ScanFitResult:
    """Fit the body inside a clothed scan (see the module docstring).

    Args:
        body: the body model.
        scan_vertices: (W, 3) float, body frame, metres; scan_faces: (F, 3) int,
            counter-clockwise seen from outside.
        init: starting parameters (B = 1), in the scan's frame (e.g. an image fit carried
            there through its camera).
        keypoints: (33, 3) target MediaPipe-33 keypoints, metres, or None.
        keypoint_weights: (33,) their weights (default 1; 0 ignores one).
        settings: optimisation settings.

    Returns:
        The :class:`ScanFitResult`.
    """
    s = settings or ScanFitSettings()
    sv, sf = check_mesh(scan_vertices, scan_faces, name="scan", allow_empty=False)
    if init.batch_size != 1:
        raise ValueError(f"fit_body_to_scan fits one body, got a batch of {init.batch_size}")
    dt = body.dtype
    query = MeshQuery(sv, sf)
    normals = _face_normals(sv, sf)
    samples = sample_surface(sv, sf, s.scan_samples, np.random.default_rng(s.seed))
    t_samples = torch.as_tensor(samples, dtype=dt)
    if keypoints is not None:
        kp_target = torch.as_tensor(np.asarray(keypoints, dtype=np.float64), dtype=dt)
        kp_w = torch.as_tensor(np.ones(len(kp_target)) if keypoint_weights is None
                               else np.asarray(keypoint_weights, dtype=np.float64), dtype=dt)
        if kp_target.shape != (33, 3) or kp_w.shape != (33,):
            raise ValueError(f"keypoints must be (33, 3) with (33,) weights, got "
                             f"{tuple(kp_target.shape)}, {tuple(kp_w.shape)}")

    p = init.detach().clone()
    fields = {name: getattr(p, name).clone().requires_grad_(True)
              for name in ("shape", "global_orient", "body_pose", "transl")}
    opt = torch.optim.Adam(list(fields.values()), lr=s.lr)
    iters = max(int(s.iterations), 1)
    surface_start = int(iters * s.keypoint_phase) if keypoints is not None else 0
    losses: dict[str, torch.Tensor] = {}
    for it in range(iters):
        opt.zero_grad()
        params = BodyParams(**fields)
        out = body(params)
        verts = out.vertices[0]
        losses = {"pose_prior": s.w_pose_prior * fields["body_pose"].square().sum(),
                  "shape_prior": s.w_shape_prior *
                  (fields["shape"] - body.default_shape).square().sum()}
        if keypoints is not None:
            kp = body.keypoints(out, "mediapipe33")[0]
            r2 = (kp - kp_target).square().sum(-1)
            losses["keypoints"] = s.w_keypoints * (
                _geman_mcclure(r2, KEYPOINT_SIGMA_M) * kp_w).sum() / kp_w.sum().clamp(min=1e-6)
        if it >= surface_start:
            v_np = verts.detach().double().numpy()
            hit = query.closest(v_np, sign=False)
            c = torch.as_tensor(hit.points, dtype=dt)
            n = torch.as_tensor(normals[hit.face], dtype=dt)
            d = ((verts - c) * n).sum(-1)
            losses["outside"] = s.w_outside * torch.relu(d).square().mean()
            nearest = cKDTree(v_np).query(samples)[1]
            r2 = (t_samples - verts[torch.as_tensor(nearest)]).square().sum(-1)
            losses["coverage"] = s.w_coverage * _geman_mcclure(r2, COVERAGE_SIGMA_M).mean()
        total = sum(losses.values())
        total.backward()
        opt.step()
        with torch.no_grad():
            clamped = body.clamp(BodyParams(**{k: v.detach() for k, v in fields.items()}))
            for name, value in fields.items():
                value.copy_(getattr(clamped, name))

    final = BodyParams(**{k: v.detach().clone() for k, v in fields.items()})
    with torch.no_grad():
        vertices = body(final).vertices[0].double().numpy()
    hit = query.closest(vertices, sign=False)
    d = ((vertices - hit.points) * normals[hit.face]).sum(-1)
    return ScanFitResult(params=final, vertices=vertices,
                         outside_fraction=float((d > 1e-3).mean()),
                         losses={k: float(v.detach()) for k, v in losses.items()})
