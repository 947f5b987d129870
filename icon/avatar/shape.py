"""The avatar's shape: a pose-conditioned signed distance field in canonical space (IGR-style).

Field
-----
``f(x, theta) = d_body(x) + g(x, z(x, theta))``, metres, negative inside, with

- ``d_body``: the signed distance to the subject's canonical (Da-pose) body, exact
  (closest points by open3d, :class:`BodySDF`) and fixed, with its gradient (the unit
  direction away from the closest point); clothing, hair and shoes are what ``g`` adds.
  Starting from the body (``g`` = 0 at initialisation, its last layer being zero) plays
  the role of IGR's geometric initialisation, far closer to the answer than a sphere.
- ``g``: an MLP (softplus, beta 100) of Fourier features of ``x`` and of the local pose
  features ``z`` projected to ``pose_dim``.
- ``z(x, theta)`` (:func:`~icon.avatar.canonical.local_pose_features`): for each posable
  joint the code ``R(theta_j) - R(canonical_j)`` (9 numbers) multiplied by the weight of
  ``x``'s skinning region near that joint (the body's canonical weights of the bones that
  joint and its parent segment move). A point on the shin sees the knee and ankle and not
  the elbows, so what is learned from a pose of one limb does not leak to the rest of the
  body: SCANimate's local pose conditioning. Global orientation and translation are not
  inputs (the canonical shape does not depend on where the person stands).

Losses (:func:`igr_losses`, Gropp et al., ICML 2020)
---------------------------------------------------
On canonicalised surface samples ``x_i`` with canonical normals ``n_i`` and weights
``v_i``: ``L_surface = sum v_i |f(x_i)| / sum v_i`` (metres), ``L_normal = sum v_i
|grad f(x_i) - n_i| / sum v_i``; on free points (surface samples displaced by Gaussian
noise, plus uniform points in the canonical box) and the surface samples,
``L_eikonal = mean (|grad f| - 1)^2``. Gradients come from autograd with
``create_graph=True`` (the fixed ``grad d_body`` is added as a constant).

Visibility (:func:`visibility_weights`): ``v_i = 1`` where the frame's camera saw the
point, ``unseen_weight`` (default 0.1) where it did not (interpolated across triangles
whose corners differ). A reconstruction from one image is reliable where the image saw
it and guessed elsewhere; a guess should not be fitted as hard as an observation, but it
is still the only evidence of that side in that frame, so it is not dropped either (0.1:
the other frames' observed samples outweigh it wherever they exist).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn

from icon.avatar.canonical import FourierFeatures, WeightGrid, local_pose_features, mlp
from icon.geometry.query import MeshQuery

#: default weight of points the frame's camera did not see
UNSEEN_WEIGHT = 0.1


def visibility_weights(visible: torch.Tensor | np.ndarray,
                       unseen_weight: float = UNSEEN_WEIGHT) -> torch.Tensor:
    """Loss weights from visibility: ``unseen + (1 - unseen) * visible`` (visible in [0, 1])."""
    v = torch.as_tensor(visible).to(torch.float32)
    return unseen_weight + (1.0 - unseen_weight) * v


class BodySDF:
    """Signed distance to a closed triangle mesh and its gradient (numpy; open3d queries).

    Args:
        vertices: (V, 3) float; faces: (F, 3) int, counter-clockwise = outward.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.vertices = np.asarray(vertices, dtype=np.float32)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.query = MeshQuery(self.vertices, self.faces)
        tri = self.vertices[self.faces].astype(np.float64)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.face_normals = (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
                             ).astype(np.float32)

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) float32 signed distances (negative inside) and (N, 3) float32 unit gradients."""
        pts = np.asarray(points, dtype=np.float32)
        cp = self.query.closest(pts, sign=True)
        d = cp.signed_distance.astype(np.float32)
        diff = pts - cp.points
        sign = np.where(cp.inside, -1.0, 1.0).astype(np.float32)[:, None]
        dist = cp.distance[:, None]
        grad = np.where(dist > 1e-6, sign * diff / np.maximum(dist, 1e-12),
                        self.face_normals[cp.face])
        return d, grad.astype(np.float32)


class CanonicalShape(nn.Module):
    """``f(x, theta) = d_body(x) + g(x, z(x, theta))`` (see the module docstring).

    Args:
        body_vertices: (V, 3) canonical body, metres; body_faces: (F, 3).
        grid: the canonical weight grid (the region masks of the local pose features are
            precomputed from it on the same voxels, buffer ``masks.grid``).
        regions: (J, J_all) from :func:`~icon.avatar.canonical.joint_regions`.
        width, depth, frequencies: of ``g``.
        pose_dim: size the local pose features are projected to (0: no pose conditioning).
    """

    def __init__(self, body_vertices: torch.Tensor, body_faces: torch.Tensor, grid: WeightGrid,
                 regions: torch.Tensor, width: int = 128, depth: int = 4,
                 frequencies: int = 6, pose_dim: int = 32):
        super().__init__()
        self.register_buffer("body_vertices", torch.as_tensor(body_vertices, dtype=torch.float32))
        self.register_buffer("body_faces", torch.as_tensor(body_faces, dtype=torch.int64))
        self.register_buffer("regions", torch.as_tensor(regions, dtype=torch.float32))
        self.masks = grid.region_field(self.regions)
        self.encode = FourierFeatures(frequencies)
        self.pose_dim = pose_dim
        in_dim = self.encode.out_dim
        if pose_dim:
            self.pose_proj = nn.Linear(9 * regions.shape[0], pose_dim)
            in_dim += pose_dim
        self.net = mlp(in_dim, width, depth, 1, nn.Softplus(100.0))
        self._body_sdf: BodySDF | None = None

    @property
    def body_sdf(self) -> BodySDF:
        if self._body_sdf is None:
            self._body_sdf = BodySDF(self.body_vertices.cpu().numpy(),
                                     self.body_faces.cpu().numpy())
        return self._body_sdf

    def base(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., 3) points -> body signed distance (...,) and its gradient (..., 3), constants."""
        d, g = self.body_sdf(points.detach().reshape(-1, 3).cpu().numpy())
        kw = {"dtype": points.dtype, "device": points.device}
        return (torch.as_tensor(d, **kw).reshape(points.shape[:-1]),
                torch.as_tensor(g, **kw).reshape(points.shape))

    def offset(self, points: torch.Tensor, pose: torch.Tensor | None) -> torch.Tensor:
        """``g``: (B, N, 3) canonical points, (B, J, 9) pose codes -> (B, N) metres."""
        h = self.encode(points)
        if self.pose_dim:
            z = local_pose_features(self.masks(points), pose)
            h = torch.cat([h, self.pose_proj(z)], dim=-1)
        return self.net(h).squeeze(-1)

    def forward(self, points: torch.Tensor, pose: torch.Tensor | None) -> torch.Tensor:
        """``f``: (B, N, 3), (B, J, 9) -> (B, N) signed distance, metres (no gradient kept
        through ``d_body``)."""
        d, _ = self.base(points)
        return d + self.offset(points, pose)

    def value_and_gradient(self, points: torch.Tensor, pose: torch.Tensor | None,
                           base: tuple[torch.Tensor, torch.Tensor] | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """``f`` (B, N) and ``grad_x f`` (B, N, 3), differentiable w.r.t. the parameters.

        ``base``: :meth:`base` of these points, (B, N) and (B, N, 3), when the caller has
        it already (fixed samples: the closest-point query is the costly part)."""
        x = points.detach().requires_grad_(True)
        with torch.enable_grad():
            g = self.offset(x, pose)
            (grad_g,) = torch.autograd.grad(g.sum(), x, create_graph=True)
        d, grad_d = self.base(points) if base is None else base
        return d + g, grad_d + grad_g


@dataclasses.dataclass
class IGRLosses:
    """The terms of :func:`igr_losses` (tensors)."""

    surface: torch.Tensor  # weighted mean |f| on the surface, metres
    normal: torch.Tensor  # weighted mean |grad f - n| on the surface
    eikonal: torch.Tensor  # mean (|grad f| - 1)^2 on free and surface points
    free_values: torch.Tensor | None = None  # (B, M) f at the free points


def silhouette_loss(free_values: torch.Tensor, outside: torch.Tensor) -> torch.Tensor:
    """Free space seen in the frames' person masks: the mean of ``relu(-f)`` (metres) over
    the free points that a frame's camera sees outside that frame's mask (``outside``,
    (B, M) bool, :func:`~icon.avatar.train.outside_masks`); 0 when there are none.

    Why: the clothed meshes are fitted where their frames saw them and guessed elsewhere
    (``unseen_weight``), and where no frame sees a side its guesses are the body's shape
    (``d_body``). The mask says where the person is not, in every frame: on a real video the
    avatar, trained without it, covered 2-3 times more pixels outside its training frames'
    masks than it missed inside, where the frames' own meshes are inside them."""
    inside = torch.relu(-free_values) * outside
    return inside.sum() / outside.sum().clamp_min(1)


def igr_losses(field, surface_points: torch.Tensor, surface_normals: torch.Tensor,
               surface_weights: torch.Tensor, free_points: torch.Tensor,
               surface_field=None) -> IGRLosses:
    """IGR's terms for any field.

    Args:
        field: callable ``(B, N, 3) points -> (f (B, N), grad f (B, N, 3))``, e.g.
            ``lambda x: shape.value_and_gradient(x, pose)``.
        surface_points: (B, N, 3) points on the surface; surface_normals: (B, N, 3) unit.
        surface_weights: (B, N) per-point weights (:func:`visibility_weights`).
        free_points: (B, M, 3) points off the surface.
        surface_field: the field for the surface points (default ``field``), e.g. one
            that reuses what it knows of them.
    """
    f_s, g_s = (surface_field or field)(surface_points)
    f_f, g_f = field(free_points)
    w = surface_weights / surface_weights.sum().clamp_min(1e-12)
    grads = torch.cat([g_s, g_f], dim=1).norm(dim=-1)
    return IGRLosses(surface=(w * f_s.abs()).sum(),
                     normal=(w * (g_s - surface_normals).norm(dim=-1)).sum(),
                     eikonal=(grads - 1.0).square().mean(), free_values=f_f)
