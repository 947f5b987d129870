"""Canonicalisation: posed clothed points -> the canonical (Da-pose) space, by inverse skinning.

Frames and transforms
---------------------
The canonical space is the body frame of the subject in its canonical pose
(:meth:`BodyModel.canonical_params`: anny's "Da-pose", arms half raised and legs apart,
pelvis at the origin, no global rotation). For a frame with parameters ``theta`` every
bone ``j`` of the body (all ``J_all`` = 104 of anny's, not only the posable ones: anny's
non-posable bones do not move exactly with their posable parents) has the rigid transform

    A_j(theta) = T_j(theta) @ T_j(canonical)^-1        (4, 4), canonical -> posed,

with ``T_j`` the body's own skinning transforms (rest -> posed). Linear blend skinning
with per-point weights ``w`` (rows sum to 1) is ``x_p = (sum_j w_j A_j) x_c``
(:func:`forward_lbs`) and its inverse ``x_c = (sum_j w_j A_j)^-1 x_p`` (:func:`inverse_lbs`);
with the same weights they are exact inverses. On the naked body, skinning the canonical
body with its own weights reproduces the posed body to 0.2 mm on average (under 1 cm at
worst: anny's LBS blends rest -> posed, ours canonical -> posed).

Skinning weights
----------------
A clothed point has no weights of its own. They start from the body's:

- *posed side* (inverse weights): the body's weights at the closest point of the posed
  body surface, barycentrically interpolated (:func:`body_weights_at`);
- *canonical side* (forward weights): the same at the closest point of the canonical
  body, precomputed on a voxel grid (:class:`WeightGrid`, trilinear, differentiable).

and are refined by two small MLPs (:class:`SkinningField`) that predict *residual logits*
``delta``: ``w = softmax(log(w_body + eps) + delta)``; ``delta`` is zero at start, so the
refined weights start as the body's. ``w_fwd(x_c)`` lives in canonical space;
``w_inv(x_p, theta)`` takes the posed point in the frame of the posed root
(``A_root^-1 x_p``, so global rotation and translation do not matter) and the pose.
Following SCANimate (Saito et al., CVPR 2021), they are trained together with a cycle:
canonicalise with ``w_inv``, skin back with ``w_fwd`` at the canonical point, and ask
for the posed point again (:func:`cycle_losses`), plus a prior that keeps both close to
the body's weights. Only ``w_fwd`` is needed after training (to animate); ``w_inv`` is
what canonicalises the training scans.

Shapes: ``B`` frames, ``N`` points each, ``J`` bones. Points are float32 metres.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
from torch import nn

from icon.avatar.export import body_joint_parents
from icon.body.model import BodyModel, BodyOutput, BodyParams
from icon.geometry.query import MeshQuery

#: added to the body's weights before the log of the residual parameterisation
WEIGHT_EPS = 1e-4
#: default voxel size of the canonical weight grid, metres
WEIGHT_GRID_VOXEL_M = 0.025
#: margin of the canonical box around the canonical body, metres
CANONICAL_MARGIN_M = 0.12


# ---------------------------------------------------------------- transforms and LBS
def blend_transforms(weights: torch.Tensor, transforms: torch.Tensor) -> torch.Tensor:
    """Per-point blended transforms.

    Args:
        weights: (B, N, J) skinning weights (rows sum to 1).
        transforms: (B, J, 4, 4) rigid transforms.

    Returns:
        (B, N, 3, 4): ``sum_j w_nj transforms_j[:3]``.
    """
    return torch.einsum("bnj,bjrc->bnrc", weights, transforms[:, :, :3, :])


def forward_lbs(points: torch.Tensor, weights: torch.Tensor,
                transforms: torch.Tensor) -> torch.Tensor:
    """Skin canonical points: (B, N, 3) x_c, (B, N, J) weights, (B, J, 4, 4) A -> (B, N, 3) x_p."""
    m = blend_transforms(weights, transforms)
    return (m[..., :3] @ points[..., None]).squeeze(-1) + m[..., 3]


def inverse_lbs(points: torch.Tensor, weights: torch.Tensor,
                transforms: torch.Tensor) -> torch.Tensor:
    """Unskin posed points: (B, N, 3) x_p -> (B, N, 3) ``(sum_j w_j A_j)^-1 x_p``."""
    m = blend_transforms(weights, transforms)
    return torch.linalg.solve(m[..., :3], (points - m[..., 3])[..., None]).squeeze(-1)


def unskin_normals(normals: torch.Tensor, weights: torch.Tensor,
                   transforms: torch.Tensor) -> torch.Tensor:
    """Posed unit normals -> canonical unit normals of the same surface: ``M^T n``, normalised,
    with ``M`` the linear part of the blended transform (tangents map by ``M``)."""
    m = blend_transforms(weights, transforms)[..., :3]
    n = (m.transpose(-1, -2) @ normals[..., None]).squeeze(-1)
    return nn.functional.normalize(n, dim=-1, eps=1e-12)


def skin_normals(normals: torch.Tensor, weights: torch.Tensor,
                 transforms: torch.Tensor) -> torch.Tensor:
    """Canonical unit normals -> posed: ``M^-T n``, normalised."""
    m = blend_transforms(weights, transforms)[..., :3]
    n = torch.linalg.solve(m.transpose(-1, -2), normals[..., None]).squeeze(-1)
    return nn.functional.normalize(n, dim=-1, eps=1e-12)


def canonical_params_for(body: BodyModel, shape: torch.Tensor) -> BodyParams:
    """The canonical pose for body shapes ``shape`` (B, S)."""
    params = body.canonical_params(shape.shape[0])
    params.shape = shape.to(dtype=body.dtype, device=body.device)
    return params


def canonical_body(body: BodyModel, shape: torch.Tensor) -> BodyOutput:
    """The body of shape ``shape`` (1, S) in the canonical pose."""
    with torch.no_grad():
        return body(canonical_params_for(body, shape))


def canonical_to_posed(body: BodyModel, params: BodyParams,
                       canonical: BodyOutput | None = None) -> tuple[torch.Tensor, BodyOutput]:
    """Per-bone transforms canonical -> posed, and the posed body.

    Args:
        params: B frames of one subject (the canonical body uses ``params.shape[:1]``).
        canonical: the canonical body of that shape (computed if not given).

    Returns:
        (B, J_all, 4, 4) transforms ``A_j`` (see the module docstring) and the body output.
    """
    canonical = canonical if canonical is not None else canonical_body(body, params.shape[:1])
    with torch.no_grad():
        out = body(params)
    inv = torch.linalg.inv(canonical.joint_transforms[0])
    return out.joint_transforms @ inv, out


def root_local(points: torch.Tensor, transforms: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) posed points in the frame of the posed root: ``A_root^-1 x_p`` (bone 0)."""
    a = transforms[:, 0]  # (B, 4, 4)
    r, t = a[:, :3, :3], a[:, :3, 3]
    return (points - t[:, None]) @ r  # r^T (x - t), row vectors


# ---------------------------------------------------------------- body weights
def body_weights_at(points: np.ndarray, body_vertices: np.ndarray, faces: np.ndarray,
                    weights: np.ndarray, query=None) -> np.ndarray:
    """The body's skinning weights at the closest point of a body surface.

    Args:
        points: (N, 3) float, the body's frame.
        body_vertices: (V, 3) the body surface (posed or canonical).
        faces: (F, 3) int.
        weights: (V, J) the body's per-vertex weights.
        query: optional prebuilt :class:`~icon.geometry.query.MeshQuery` of the body.

    Returns:
        (N, J) float32 barycentric interpolation at the closest points (rows sum to 1).
    """
    query = query if query is not None else MeshQuery(body_vertices, faces)
    cp = query.closest(np.asarray(points, dtype=np.float32), sign=False)
    w = cp.interpolate(np.asarray(weights, dtype=np.float32)).astype(np.float32)
    return w / np.maximum(w.sum(1, keepdims=True), 1e-12)


def carry_to_shape(body: BodyModel, vertices: np.ndarray, params: BodyParams,
                   shape: torch.Tensor) -> np.ndarray:
    """Carry a clothed mesh built around one body onto the same pose with another shape.

    Each vertex moves as the body surface under it does: by the difference between the
    body posed with ``shape`` and with its own ``params.shape`` (same pose, translation and
    topology), barycentrically interpolated at the vertex's closest point on its own
    body. A mesh equal to its own body becomes the other body exactly; clothes keep their
    offsets from the body.

    Why: a video's avatar is trained on every frame with one shared shape (the frames'
    mean), while each frame's mesh was reconstructed around that frame's own refined
    shape. The two posed bodies differ by 2-10 mm per vertex on a real video
    (``mmhuman3d_single_person_demo``, including a shift of up to 2.4 px at 512^2), so
    without this the frames disagree in canonical space by as much.

    Args:
        vertices: (V, 3) float, the mesh posed as ``params`` (body frame, metres).
        params: the mesh's body, B = 1.
        shape: (1, S) the other shape.

    Returns:
        (V, 3) float32 vertices.
    """
    if params.batch_size != 1:
        raise ValueError(f"one body (B = 1), got B = {params.batch_size}")
    vertices = np.asarray(vertices, dtype=np.float32)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got {vertices.shape}")
    shape = torch.as_tensor(shape, dtype=params.shape.dtype).reshape(1, -1)
    if torch.equal(shape, params.shape):
        return vertices.copy()
    with torch.no_grad():
        own = body(params).vertices[0].cpu().numpy().astype(np.float32)
        other = body(dataclasses.replace(params, shape=shape)).vertices[0].cpu().numpy()
    cp = MeshQuery(own, body.faces.cpu().numpy()).closest(vertices, sign=False)
    return (vertices + cp.interpolate(other.astype(np.float32) - own)).astype(np.float32)


def repose_with_body_weights(body: BodyModel, vertices: np.ndarray, source: BodyParams,
                             targets: BodyParams) -> np.ndarray:
    """Re-pose a clothed mesh by the body's linear blend skinning alone (no learned shape
    or weights): the reference an avatar has to beat.

    Each vertex takes the body's weights at the closest point of the posed ``source``
    body (:func:`body_weights_at`), is unskinned to canonical space with the source's
    transforms (:func:`inverse_lbs`) and skinned with each target's (:func:`forward_lbs`),
    the same weights both ways (so a target equal to the source gives the mesh back).

    Args:
        vertices: (V, 3) float, the mesh posed as ``source``, body frame, metres.
        source: the mesh's body, B = 1.
        targets: T poses (B = T); their ``shape`` is replaced by the source's (the mesh
            has the source's body shape).

    Returns:
        (T, V, 3) float32 re-posed vertices, body frame, metres.
    """
    if source.batch_size != 1:
        raise ValueError(f"one source body (B = 1), got B = {source.batch_size}")
    vertices = np.asarray(vertices, dtype=np.float32)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got {vertices.shape}")
    canon = canonical_body(body, source.shape)
    a_src, out_src = canonical_to_posed(body, source, canon)
    w = body_weights_at(vertices, out_src.vertices[0].cpu().numpy(), body.faces.cpu().numpy(),
                        body.skinning_weights.cpu().numpy())
    w = torch.from_numpy(w)[None]
    x_c = inverse_lbs(torch.from_numpy(vertices)[None], w, a_src.float().cpu())
    params = dataclasses.replace(targets, shape=source.shape.expand(targets.batch_size, -1))
    a_tgt, _ = canonical_to_posed(body, params, canon)
    a_tgt = a_tgt.float().cpu()
    with torch.no_grad():
        return np.stack([forward_lbs(x_c, w, a_tgt[k:k + 1])[0].numpy()
                         for k in range(targets.batch_size)])


#: (8, 3) x, y, z index offsets of a voxel cell's corners
_CELL_CORNERS = tuple((dx, dy, dz) for dz in (0, 1) for dy in (0, 1) for dx in (0, 1))


class VoxelField(nn.Module):
    """A vector field sampled on a regular canonical grid, trilinearly interpolated
    (differentiable, twice, in the points).

    Buffers: ``grid`` (1, C, nz, ny, nx) float32; ``lo``, ``hi`` (3,) the box of the grid
    points (the first and last voxel centres), canonical frame, metres. Outside the box
    the border values are used (the points are clamped into it, so the gradient there is
    zero). With ``persistent=False`` the grid is left out of the state dict (for grids
    that are recomputed rather than stored).

    The interpolation is eight gathers from a channels-last copy of the grid (made on
    first use, again whenever the grid is replaced or changed in place), weighted by the
    corners' trilinear weights, all plain autograd: the same values as ``grid_sample``
    (``align_corners=True``, border padding) to float rounding, at about a fifth of its
    cost with its double backward for 19 channels and a seventh forward for 104 (measured
    on the CPU, 8192 points), whose CPU kernel walks the channels one by one.
    """

    def __init__(self, grid: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor,
                 persistent: bool = True):
        super().__init__()
        self.register_buffer("grid", grid, persistent=persistent)
        self.register_buffer("lo", lo)
        self.register_buffer("hi", hi)
        self._table: tuple[tuple, torch.Tensor] | None = None

    @property
    def channels(self) -> int:
        return self.grid.shape[1]

    def _channels_last(self) -> torch.Tensor:
        """(nz * ny * nx, C) the grid's values, one row per grid point (cached)."""
        key = (self.grid.data_ptr(), self.grid._version, self.grid.device, self.grid.shape)
        if self._table is None or self._table[0] != key:
            table = self.grid[0].permute(1, 2, 3, 0).reshape(-1, self.channels).contiguous()
            self._table = (key, table)
        return self._table[1]

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) canonical points -> (..., C) values."""
        lead = points.shape[:-1]
        table = self._channels_last()
        nz, ny, nx = self.grid.shape[2:]
        size = torch.tensor([nx, ny, nz], device=points.device)
        top = (size - 1).to(table.dtype)
        p = points.reshape(-1, 3).to(table.dtype)
        f = torch.minimum(((p - self.lo) / (self.hi - self.lo) * top).clamp(min=0.0), top)
        i0 = torch.minimum(f.detach().floor().long(), (size - 2).clamp(min=0))
        t = f - i0
        out = torch.zeros(len(p), self.channels, dtype=table.dtype, device=table.device)
        for dx, dy, dz in _CELL_CORNERS:
            ix = (i0[:, 0] + dx).clamp(max=nx - 1)
            iy = (i0[:, 1] + dy).clamp(max=ny - 1)
            iz = (i0[:, 2] + dz).clamp(max=nz - 1)
            w = ((t[:, 0] if dx else 1 - t[:, 0]) * (t[:, 1] if dy else 1 - t[:, 1])
                 * (t[:, 2] if dz else 1 - t[:, 2]))
            out = out + w[:, None] * table[(iz * ny + iy) * nx + ix]
        return out.reshape(*lead, self.channels)


class WeightGrid(VoxelField):
    """The body's closest-point skinning weights on a canonical voxel grid (trilinear,
    clamped to be non-negative and renormalised to sum to 1). Built by :meth:`from_body`,
    which is deterministic, so the grid (55 MB for anny at 2.5 cm) is not stored in state
    dicts: it is rebuilt from the body (see :func:`icon.avatar.animate.load_avatar`)."""

    @classmethod
    def from_body(cls, vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray,
                  lo: np.ndarray, hi: np.ndarray,
                  voxel_m: float = WEIGHT_GRID_VOXEL_M) -> WeightGrid:
        """Sample :func:`body_weights_at` on a grid covering [lo, hi] with ``voxel_m`` spacing."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        n = np.maximum(np.ceil((hi - lo) / voxel_m).astype(int) + 1, 2)
        hi = lo + (n - 1) * voxel_m
        axes = [lo[k] + voxel_m * np.arange(n[k]) for k in range(3)]
        zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        pts = np.stack([xx, yy, zz], -1).reshape(-1, 3)
        w = body_weights_at(pts, vertices, faces, weights)  # (nz*ny*nx, J)
        grid = torch.from_numpy(w.T.reshape(1, -1, n[2], n[1], n[0]).copy())
        return cls(grid, torch.as_tensor(lo, dtype=torch.float32),
                   torch.as_tensor(hi, dtype=torch.float32), persistent=False)

    @property
    def num_bones(self) -> int:
        return self.channels

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) canonical points -> (..., J) weights (non-negative, rows sum to 1)."""
        w = super().forward(points).clamp_min(0.0)
        return w / w.sum(-1, keepdim=True).clamp_min(1e-12)

    def region_field(self, regions: torch.Tensor) -> VoxelField:
        """The masks of :func:`region_masks` on the same grid, (J,) channels (cheaper to
        interpolate than the J_all weights)."""
        g = self.grid / self.grid.sum(1, keepdim=True).clamp_min(1e-12)
        masks = torch.einsum("jb,ibzyx->ijzyx", regions.to(g), g).clamp(0.0, 1.0)
        return VoxelField(masks.contiguous(), self.lo.clone(), self.hi.clone(), persistent=False)


# ---------------------------------------------------------------- pose features
def bone_groups(body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """Which posable joint moves each bone, and the posable parent of each posable joint.

    Groups are 0 = the root (global motion) and 1 + k for posable joint k
    (``body.joint_names[k]``).

    Returns:
        group: (J_all,) int64, the group of each bone (its nearest posable ancestor,
            itself included; the root group if none).
        parent_group: (J,) int64, the group of each posable joint's parent joint.
    """
    names = body.all_joint_names
    parents = body_joint_parents(body)
    posable = {n: k for k, n in enumerate(body.joint_names)}

    def group_of(i: int) -> int:
        while i >= 0:
            if names[i] in posable:
                return 1 + posable[names[i]]
            i = parents[i]
        return 0

    group = np.array([group_of(i) for i in range(len(names))], dtype=np.int64)
    parent_group = np.array([group_of(parents[names.index(n)]) for n in body.joint_names],
                            dtype=np.int64)
    return group, parent_group


def joint_regions(body: BodyModel) -> torch.Tensor:
    """(J, J_all) float32 0/1: the bones whose skinning region a posable joint's rotation
    deforms, the bones it moves and those of its parent segment (a knee bends the shin and
    the end of the thigh). See :func:`local_pose_features`."""
    group, parent_group = bone_groups(body)
    regions = np.zeros((body.num_joints, len(group)), dtype=np.float32)
    for k in range(body.num_joints):
        regions[k] = (group == 1 + k) | (group == parent_group[k])
    return torch.from_numpy(regions)


def pose_vector(body_pose: torch.Tensor, canonical_pose: torch.Tensor) -> torch.Tensor:
    """(B, J, 9) per-joint pose code: ``R(theta_j) - R(canonical_j)``, flattened (zero in the
    canonical pose, smooth everywhere, unlike the axis-angle itself)."""
    import roma  # lazy: roma takes 1.2 s to import (torch._dynamo); anny loads it with a model

    r = roma.rotvec_to_rotmat(body_pose)
    r0 = roma.rotvec_to_rotmat(canonical_pose.to(body_pose)).expand_as(r)
    return (r - r0).flatten(-2)


def region_masks(bone_weights: torch.Tensor, regions: torch.Tensor) -> torch.Tensor:
    """(..., J_all) skinning weights -> (..., J) masks ``m_j = min(1, sum of the weights of
    the bones in joint j's region)`` (regions from :func:`joint_regions`)."""
    return (bone_weights @ regions.T).clamp(0.0, 1.0)


def local_pose_features(masks: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """SCANimate-style local pose conditioning: each joint's pose code masked to its region.

    Args:
        masks: (B, N, J) region masks of the points (:func:`region_masks`).
        pose: (B, J, C) per-joint codes (:func:`pose_vector`).

    Returns:
        (B, N, J * C): ``m_j(x) * pose_j``.
    """
    return (masks[..., None] * pose[:, None]).flatten(-2)


# ---------------------------------------------------------------- networks
class FourierFeatures(nn.Module):
    """``[x, sin(2^k pi x / s), cos(2^k pi x / s)]`` for k < ``frequencies`` (s = ``scale_m``)."""

    def __init__(self, frequencies: int, scale_m: float = 1.0):
        super().__init__()
        self.register_buffer("freqs", (2.0 ** torch.arange(frequencies)) * math.pi / scale_m)

    @property
    def out_dim(self) -> int:
        return 3 + 6 * len(self.freqs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = (x[..., None] * self.freqs).flatten(-2)
        return torch.cat([x, torch.sin(a), torch.cos(a)], dim=-1)


def mlp(in_dim: int, width: int, depth: int, out_dim: int, activation: nn.Module) -> nn.Sequential:
    """``depth`` hidden layers of ``width``; the output layer starts at zero."""
    layers: list[nn.Module] = []
    d = in_dim
    for _ in range(depth):
        layers += [nn.Linear(d, width), activation]
        d = width
    last = nn.Linear(d, out_dim)
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)
    return nn.Sequential(*layers, last)


class SkinningField(nn.Module):
    """Skinning weights as the body's prior refined by residual logits:
    ``w(x) = softmax(log(prior + eps) + delta(x, cond))``.

    Args:
        num_bones: J.
        cond_dim: size of a per-frame condition (0: none).
        width, depth: the MLP.
        frequencies: Fourier features of the point (metres).
    """

    def __init__(self, num_bones: int, cond_dim: int = 0, width: int = 128, depth: int = 3,
                 frequencies: int = 4):
        super().__init__()
        self.encode = FourierFeatures(frequencies)
        self.cond_dim = cond_dim
        self.net = mlp(self.encode.out_dim + cond_dim, width, depth, num_bones, nn.Softplus(10.0))

    def forward(self, points: torch.Tensor, prior: torch.Tensor,
                cond: torch.Tensor | None = None) -> torch.Tensor:
        """(B, N, 3) points, (B, N, J) prior weights, (B, C) condition -> (B, N, J) weights."""
        h = self.encode(points)
        if self.cond_dim:
            h = torch.cat([h, cond[:, None].expand(-1, points.shape[1], -1)], dim=-1)
        logits = torch.log(prior.clamp_min(0.0) + WEIGHT_EPS) + self.net(h)
        return torch.softmax(logits, dim=-1)


class CanonicalSkinning(nn.Module):
    """The forward and inverse skinning fields of one subject, and the canonical weight grid.

    Args:
        grid: the canonical body's weight grid (the forward prior).
        num_joints: posable joints J (the inverse field's pose condition is (J, 9)).
        width, depth, frequencies: of both MLPs.
    """

    def __init__(self, grid: WeightGrid, num_joints: int, width: int = 128, depth: int = 3,
                 frequencies: int = 4):
        super().__init__()
        self.grid = grid
        j_all = grid.num_bones
        self.fwd = SkinningField(j_all, 0, width, depth, frequencies)
        self.inv = SkinningField(j_all, 9 * num_joints, width, depth, frequencies)

    def forward_weights(self, canonical_points: torch.Tensor,
                        refined: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, N, 3) canonical points -> (weights, body prior), both (B, N, J_all)."""
        prior = self.grid(canonical_points)
        return (self.fwd(canonical_points, prior) if refined else prior), prior

    def inverse_weights(self, posed_points: torch.Tensor, prior: torch.Tensor,
                        transforms: torch.Tensor, pose: torch.Tensor,
                        refined: bool = True) -> torch.Tensor:
        """(B, N, 3) posed points, their (B, N, J_all) posed-body prior, (B, J_all, 4, 4)
        transforms, (B, J, 9) pose codes -> (B, N, J_all) inverse weights."""
        if not refined:
            return prior
        local = root_local(posed_points, transforms)
        return self.inv(local, prior, pose.flatten(1))

    def canonicalise(self, posed_points: torch.Tensor, prior: torch.Tensor,
                     transforms: torch.Tensor, pose: torch.Tensor,
                     refined: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """Inverse-skin posed points: returns (B, N, 3) canonical points and their weights."""
        w = self.inverse_weights(posed_points, prior, transforms, pose, refined)
        return inverse_lbs(posed_points, w, transforms), w


@dataclasses.dataclass
class CycleLosses:
    """Scalars of :func:`cycle_losses` (tensors, for the optimiser)."""

    cycle: torch.Tensor  # mean squared cycle residual, m^2
    prior_inv: torch.Tensor  # mean sum_j (w_inv - prior_p)^2
    prior_fwd: torch.Tensor  # mean sum_j (w_fwd - prior_c)^2
    residual_m: torch.Tensor  # mean cycle residual, metres (for the log)


def cycle_losses(skinning: CanonicalSkinning, posed_points: torch.Tensor,
                 posed_prior: torch.Tensor, transforms: torch.Tensor,
                 pose: torch.Tensor) -> CycleLosses:
    """SCANimate's cycle: ``x_c = inverse_lbs(x_p; w_inv)``, then
    ``forward_lbs(x_c; w_fwd(x_c)) ~ x_p``, and the priors that keep both fields near the
    body's weights. Shapes as :meth:`CanonicalSkinning.canonicalise`."""
    x_c, w_inv = skinning.canonicalise(posed_points, posed_prior, transforms, pose)
    w_fwd, prior_c = skinning.forward_weights(x_c)
    back = forward_lbs(x_c, w_fwd, transforms)
    err = (back - posed_points).square().sum(-1)
    return CycleLosses(cycle=err.mean(),
                       prior_inv=(w_inv - posed_prior).square().sum(-1).mean(),
                       prior_fwd=(w_fwd - prior_c.detach()).square().sum(-1).mean(),
                       residual_m=err.detach().sqrt().mean())
