"""Posing a trained avatar, and pictures of it: sequences (GIF / MP4) and turntables (PNG).

For a pose ``theta`` (:func:`pose_avatar`): the pose-conditioned canonical SDF
``f(., theta)`` is meshed on a canonical grid (:func:`~icon.geometry.surface.extract_surface`,
coarse-to-fine, a cube around the canonical box), then every vertex is skinned forward
with the learned forward weights ``w_fwd`` and the bone transforms canonical -> posed of
``theta`` (:mod:`icon.avatar.canonical`). The faces keep their orientation.

Pictures are ray-cast (:mod:`icon.render.raycast`) with a grey albedo under a fixed
light, one orthographic camera for a whole sequence (framed on all of its meshes, so the
person does not jump).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from icon.avatar.canonical import (
    CanonicalSkinning,
    WeightGrid,
    forward_lbs,
    pose_vector,
)
from icon.avatar.shape import CanonicalShape
from icon.body.model import BodyModel, BodyParams
from icon.geometry.surface import coarse_resolution_for, extract_surface
from icon.geometry.texture import uv_to_obj
from icon.io import atomic_path, write_image
from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import RayCaster, albedo_from_vertex_colors, sample_texture, shade
from icon.segment import CROP_MARGIN_NDC
from icon.training import save_checkpoint

#: default marching-cubes grid of a posed avatar
DEFAULT_RESOLUTION = 160
#: grey albedo and light (camera frame) of the pictures
ALBEDO = (0.72, 0.72, 0.74)
LIGHT = (0.3, 0.5, 1.0)


class Avatar(nn.Module):
    """A trained avatar: skinning fields, canonical shape, and what posing needs.

    Buffers: ``body_shape`` (1, S) the subject's shape coefficients; ``body_weights``
    (V, J_all) the body's skinning weights (the weight grid is rebuilt from them);
    ``canonical_inverse`` (J_all, 4, 4) the inverse of the canonical body's skinning
    transforms; ``canonical_pose`` (J, 3) axis-angle of the canonical pose; ``lo``, ``hi``
    (3,) the canonical box, metres. ``settings``: the :class:`AvatarSettings` it was
    built with (a dict); ``meta``: facts about its training.
    """

    def __init__(self, skinning: CanonicalSkinning, shape: CanonicalShape,
                 body_shape: torch.Tensor, body_weights: torch.Tensor,
                 canonical_inverse: torch.Tensor, canonical_pose: torch.Tensor,
                 lo: torch.Tensor, hi: torch.Tensor, settings: dict):
        super().__init__()
        self.skinning = skinning
        self.shape = shape
        self.register_buffer("body_shape", body_shape)
        self.register_buffer("body_weights", body_weights)
        self.register_buffer("canonical_inverse", canonical_inverse)
        self.register_buffer("canonical_pose", canonical_pose)
        self.register_buffer("lo", lo)
        self.register_buffer("hi", hi)
        self.settings = dict(settings)
        self.meta: dict = {}

    @property
    def device(self) -> torch.device:
        return self.lo.device

    def transforms(self, body: BodyModel, params: BodyParams) -> torch.Tensor:
        """(B, J_all, 4, 4) canonical -> posed transforms of ``params`` (the avatar's shape
        replaces ``params.shape``)."""
        p = dataclasses.replace(params.to(dtype=body.dtype, device=body.device),
                                shape=self.body_shape.to(body.device, body.dtype)
                                .expand(params.batch_size, -1))
        with torch.no_grad():
            out = body(p)
        return (out.joint_transforms.float().to(self.device)
                @ self.canonical_inverse.to(self.device))

    def pose_codes(self, params: BodyParams) -> torch.Tensor:
        """(B, J, 9) pose codes of ``params`` (:func:`~icon.avatar.canonical.pose_vector`)."""
        return pose_vector(params.body_pose.float().to(self.device), self.canonical_pose)


def save_avatar(avatar: Avatar, path: str | Path) -> None:
    """Write an avatar (its constructor arguments and state), atomically."""
    config = {"settings": avatar.settings, "meta": avatar.meta,
              "num_joints": int(avatar.canonical_pose.shape[0])}
    save_checkpoint(path, {"config": config, "state": {k: v.cpu() for k, v in
                                                        avatar.state_dict().items()}})


def load_avatar(path: str | Path, device: str | None = None) -> Avatar:
    """Read an avatar written by :func:`save_avatar` (CPU unless ``device``)."""
    payload = torch.load(path, map_location="cpu", weights_only=False)
    cfg, state = payload["config"], payload["state"]
    s = cfg["settings"]
    grid = WeightGrid.from_body(state["shape.body_vertices"].numpy(),
                                state["shape.body_faces"].numpy(), state["body_weights"].numpy(),
                                state["lo"].numpy(), state["hi"].numpy(), s["weight_grid_voxel_m"])
    skinning = CanonicalSkinning(grid, cfg["num_joints"], s["skin_width"], s["skin_depth"],
                                 s["skin_frequencies"])
    shape = CanonicalShape(state["shape.body_vertices"], state["shape.body_faces"], grid,
                           state["shape.regions"], s["sdf_width"], s["sdf_depth"],
                           s["sdf_frequencies"], s["pose_dim"])
    avatar = Avatar(skinning, shape, state["body_shape"], state["body_weights"],
                    state["canonical_inverse"], state["canonical_pose"], state["lo"],
                    state["hi"], s)
    avatar.load_state_dict(state)
    avatar.meta = dict(cfg.get("meta", {}))
    return avatar.to(device or "cpu").eval()


@dataclasses.dataclass
class PosedMesh:
    """A posed avatar mesh.

    Attributes:
        vertices: (V, 3) float32 posed, body frame, metres.
        faces: (F, 3) int64.
        canonical_vertices: (V, 3) float32 the same vertices in canonical space.
        queries: SDF evaluations the extraction took.
    """

    vertices: np.ndarray
    faces: np.ndarray
    canonical_vertices: np.ndarray
    queries: int


class BodyDistanceCache:
    """The canonical body's signed distance (``d_body`` of
    :class:`~icon.avatar.shape.CanonicalShape`) at the points of one extraction grid,
    each computed once: every pose of an avatar meshes the same canonical cube at the same
    resolution, and ``d_body`` does not depend on the pose, while the closest-point query
    behind it is about a third of a posed mesh's cost. The values are the same numbers
    as the shape's own, so a mesh made with the cache is the mesh made without it.

    Args:
        avatar: the avatar whose canonical cube and body are meshed.
        resolution: the extraction grid (cells per axis); :func:`canonical_mesh` checks
            that it is called with the same.
    """

    def __init__(self, avatar: Avatar, resolution: int):
        self.avatar, self.resolution = avatar, int(resolution)
        self.lo, hi = _canonical_cube(avatar)
        self.step = (hi - self.lo) / self.resolution
        n = self.resolution + 1
        self.values = np.full(n**3, np.nan, dtype=np.float32)  # NaN: not computed yet
        self.computed = 0

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N,) float32 signed distances of (N, 3) float32 grid points."""
        n = self.resolution + 1
        idx = np.rint((np.asarray(points, np.float64) - self.lo) / self.step).astype(np.int64)
        flat = (idx[:, 0] * n + idx[:, 1]) * n + idx[:, 2]
        missing = np.isnan(self.values[flat])
        if missing.any():
            d, _ = self.avatar.shape.body_sdf(points[missing])
            self.values[flat[missing]] = d
            self.computed += int(missing.sum())
        return self.values[flat]


def _canonical_cube(avatar: Avatar) -> tuple[np.ndarray, np.ndarray]:
    """(3,), (3,) corners of the cube the canonical surface is meshed in."""
    lo, hi = avatar.lo.cpu().numpy(), avatar.hi.cpu().numpy()
    centre, half = (lo + hi) / 2.0, (hi - lo).max() / 2.0
    return centre - half, centre + half


def canonical_mesh(avatar: Avatar, pose: torch.Tensor | None = None,
                   resolution: int = DEFAULT_RESOLUTION, batch_size: int = 65536,
                   body_distance: BodyDistanceCache | None = None
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Mesh the canonical SDF for pose codes ``pose`` (1, J, 9) (default: the canonical
    pose, zero codes). Returns (V, 3) vertices, (F, 3) faces (canonical space) and the
    number of queries. ``body_distance``: a :class:`BodyDistanceCache` shared by the
    meshes of several poses (the same mesh, the body's distances computed once)."""
    if pose is None:
        pose = torch.zeros(1, avatar.canonical_pose.shape[0], 9, device=avatar.device)
    if body_distance is not None and (body_distance.avatar is not avatar
                                      or body_distance.resolution != resolution):
        raise ValueError(f"body_distance was made for another avatar or resolution "
                         f"({body_distance.resolution}, not {resolution})")
    lo, hi = _canonical_cube(avatar)

    def field(points: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(points, dtype=torch.float32, device=avatar.device)[None]
        with torch.no_grad():
            if body_distance is None:
                return avatar.shape(x, pose)[0].cpu().numpy()
            return body_distance(points) + avatar.shape.offset(x, pose)[0].cpu().numpy()

    surface = extract_surface(field, lo, hi, resolution=resolution,
                              level=0.0, inside="below",
                              coarse_resolution=coarse_resolution_for(resolution),
                              batch_size=batch_size)
    return surface.vertices.astype(np.float32), surface.faces.astype(np.int64), surface.queries


def skin_vertices(avatar: Avatar, canonical_vertices: np.ndarray, transforms: torch.Tensor,
                  refined: bool = True, chunk: int = 65536) -> np.ndarray:
    """Forward-skin (V, 3) canonical vertices with ``w_fwd`` and (1, J_all, 4, 4)
    transforms -> (V, 3) float32 posed vertices."""
    out = []
    x_all = torch.as_tensor(canonical_vertices, dtype=torch.float32, device=avatar.device)
    with torch.no_grad():
        for start in range(0, len(x_all), chunk):
            x = x_all[None, start:start + chunk]
            w, _ = avatar.skinning.forward_weights(x, refined)
            out.append(forward_lbs(x, w, transforms)[0].cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, 3), np.float32)


def pose_avatar(avatar: Avatar, body: BodyModel, params: BodyParams,
                resolution: int = DEFAULT_RESOLUTION, refined: bool = True,
                body_distance: BodyDistanceCache | None = None) -> PosedMesh:
    """The avatar in the pose of ``params`` (B = 1): see the module docstring.

    Args:
        refined: use the learned forward weights (False: the body's, for comparison).
        body_distance: shared by the poses of a sequence (:func:`canonical_mesh`).
    """
    if params.batch_size != 1:
        raise ValueError(f"pose_avatar takes one pose (B = 1), got B = {params.batch_size}")
    verts_c, faces, queries = canonical_mesh(avatar, avatar.pose_codes(params), resolution,
                                             body_distance=body_distance)
    verts = skin_vertices(avatar, verts_c, avatar.transforms(body, params), refined)
    return PosedMesh(vertices=verts, faces=faces, canonical_vertices=verts_c, queries=queries)


# ---------------------------------------------------------------- pictures
def _camera_for(vertex_sets, yaw: float, size: int):
    """One camera for several meshes and any yaw: centred on their joint box, with a scale
    that does not depend on the yaw (the box's height or its horizontal diagonal, whichever
    is larger, fills the frame, with the synthetic views' margin)."""
    pts = np.concatenate([np.asarray(v, dtype=np.float64) for v in vertex_sets])
    lo, hi = pts.min(0), pts.max(0)
    return OrthoCamera.fit(pts, rotation=yaw_view(yaw), image_size=size, margin=CROP_MARGIN_NDC,
                           center=(lo + hi) / 2.0,
                           extent=float(max(hi[2] - lo[2], np.hypot(*(hi - lo)[:2]))))


def render_mesh(vertices: np.ndarray, faces: np.ndarray, camera,
                colours: np.ndarray | None = None,
                texture: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(H, W, 3) uint8 shaded image of a mesh (white background): grey, or with (V, 3)
    uint8 sRGB vertex ``colours``, or with a ``texture``: ((F, 3, 2) uv of each face's
    corners, glTF convention (:mod:`icon.geometry.texture`), (T, T, 3) uint8 sRGB image)."""
    maps = RayCaster(vertices, faces, size=camera.image_size).render("front", camera)
    if texture is None:
        albedo = albedo_from_vertex_colors(maps, faces, colours, ALBEDO)
    else:
        albedo = sample_texture(maps, uv_to_obj(texture[0]), texture[1])
    return shade(maps, albedo, LIGHT, ambient=0.3, background=(1.0, 1.0, 1.0))


def render_sequence(meshes, path: str | Path, size: int = 256, fps: float = 8.0,
                    yaw: float = 0.0) -> Path:
    """Render meshes as a video: ``.gif`` (imageio) or ``.mp4`` (OpenCV, mp4v), chosen by
    the extension. ``meshes``: ``(vertices, faces)`` or ``(vertices, faces, colours)``
    tuples (colours (V, 3) uint8 sRGB; grey without). One camera frames every mesh."""
    meshes = [(np.asarray(m[0]), np.asarray(m[1]), m[2] if len(m) > 2 else None)
              for m in meshes]
    if not meshes:
        raise ValueError("no meshes to render")
    camera = _camera_for([m[0] for m in meshes], yaw, size)
    frames = [render_mesh(v, f, camera, c) for v, f, c in meshes]
    path = Path(path)
    suffix = path.suffix.lower()
    with atomic_path(path) as tmp:
        if suffix == ".gif":
            imageio.mimsave(tmp, frames, format="GIF", duration=1.0 / fps, loop=0)
        elif suffix == ".mp4":
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                                     (size, size))
            if not writer.isOpened():
                raise RuntimeError("OpenCV cannot write MP4 here; use a .gif path")
            for frame in frames:
                writer.write(np.ascontiguousarray(frame[..., ::-1]))
            writer.release()
        else:
            raise ValueError(f"unknown video format {suffix!r}: use .gif or .mp4")
    return path


def turntable_png(vertices: np.ndarray, faces: np.ndarray, path: str | Path, views: int = 8,
                  size: int = 256, colours: np.ndarray | None = None,
                  texture: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """A row of ``views`` renders of one mesh, the camera orbiting it (yaw 0 = the front);
    grey, or with (V, 3) uint8 vertex ``colours``, or a ``texture`` (see
    :func:`render_mesh`)."""
    yaws = [2.0 * math.pi * k / views for k in range(views)]
    tiles = [render_mesh(vertices, faces, _camera_for([vertices], yaw, size), colours, texture)
             for yaw in yaws]
    write_image(path, np.concatenate(tiles, axis=1))
    return Path(path)


def transfer_colours(canonical_vertices: np.ndarray, source_vertices: np.ndarray,
                     source_colours: np.ndarray) -> np.ndarray:
    """(V, 3) colours of canonical points: those of the nearest source vertex (a posed
    mesh's :attr:`PosedMesh.canonical_vertices` against the coloured canonical mesh)."""
    _, nearest = cKDTree(np.asarray(source_vertices)).query(np.asarray(canonical_vertices), k=1)
    return np.asarray(source_colours)[nearest]


def animate(avatar: Avatar, body: BodyModel, poses: BodyParams, out_dir: str | Path,
            resolution: int = DEFAULT_RESOLUTION, fps: float = 8.0, size: int = 256,
            colours: tuple[np.ndarray, np.ndarray] | None = None,
            name: str = "sequence.gif") -> list[PosedMesh]:
    """Pose the avatar in each of ``poses`` (B = T), write the video ``name`` (``.gif`` or
    ``.mp4``) and ``turntable.png`` (the first pose) under ``out_dir``, and return the
    meshes. ``colours``: (canonical vertices (N, 3), their (N, 3) uint8 colours) to paint
    the posed meshes with (:func:`transfer_colours`); grey without."""
    out_dir = Path(out_dir)
    meshes, painted = [], []
    body_distance = BodyDistanceCache(avatar, resolution)
    for t in range(poses.batch_size):
        p = BodyParams(*(x[t:t + 1] for x in dataclasses.astuple(poses)))
        mesh = pose_avatar(avatar, body, p, resolution, body_distance=body_distance)
        meshes.append(mesh)
        c = None if colours is None else transfer_colours(mesh.canonical_vertices, *colours)
        painted.append((mesh.vertices, mesh.faces, c))
    render_sequence(painted, out_dir / name, size, fps)
    turntable_png(*painted[0][:2], out_dir / "turntable.png", size=size, colours=painted[0][2])
    return meshes
