"""The bundled demo input, made by the project itself: no downloaded media.

A short video of a dressed anny body (a striped tee, loose trousers, shoes and hair from
:mod:`icon.synth.garments`), lit with Lambertian shading and soft shadows, turning on the
spot and raising and lowering its arms, in front of a plain backdrop. The clothed mesh is
built once in the rest pose; each of its vertices takes the skinning weights of its
closest body point, so the clothes follow the body in every frame. Rendered with the
ray-cast renderer from a fixed camera, as a person filmed on a tripod.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import cv2
import numpy as np
import torch

from icon.body import lbs, load_body_model
from icon.geometry.surface import extract_surface
from icon.io import atomic_path
from icon.render.camera import OrthoCamera
from icon.render.raycast import RayCaster, interpolate, shade
from icon.synth.garments import ClothedBody, Garment, Hair, Pattern

log = logging.getLogger(__name__)

#: RGB in [0, 1]
SKIN = (0.80, 0.60, 0.48)
HAIR = (0.16, 0.10, 0.07)
TOP = (0.20, 0.38, 0.62)
TOP_STRIPE = (0.85, 0.85, 0.82)
TROUSERS = (0.30, 0.27, 0.22)
SHOES = (0.08, 0.08, 0.08)
#: grid resolution of the demo's clothed mesh
DEMO_RESOLUTION = 256
BACKDROP_TOP, BACKDROP_BOTTOM = (0.78, 0.78, 0.76), (0.52, 0.50, 0.47)

#: the light, camera frame (towards the light): above, left of the camera
LIGHT_DIR = (-0.35, 0.55, 0.75)


def demo_outfit():
    """The demo's clothes and hair (fixed, so the demo looks the same everywhere)."""
    def pattern(kind, c1, c2=(0.0, 0.0, 0.0), period=0.04):
        return Pattern(kind, np.asarray(c1), np.asarray(c2), period, np.array([0.0, 0.0, 1.0]),
                       seed=1)

    common = {"flare_m": 0.0, "seed": 3}
    garments = [
        Garment("trousers_loose", thickness_m=0.012, loose_m=0.025, wrinkle_m=0.003, sleeve=0.0,
                hem=0.97, rise=0.25, pattern=pattern("noise", TROUSERS, period=0.03), rank=0,
                **common),
        Garment("tee", thickness_m=0.006, loose_m=0.015, wrinkle_m=0.003, sleeve=0.35, hem=0.02,
                rise=0.3, pattern=pattern("stripes", TOP, TOP_STRIPE), rank=1, **common),
        Garment("shoes", thickness_m=0.01, loose_m=0.0, wrinkle_m=0.0005, sleeve=0.0, hem=0.0,
                rise=0.3, pattern=pattern("solid", SHOES), rank=2, **common),
    ]
    hair = Hair("medium", length_m=0.0, thickness_m=0.016, rgb=np.asarray(HAIR), seed=5)
    return garments, hair


def dressed_rest_mesh(body, resolution: int = DEMO_RESOLUTION):
    """The demo person's clothed mesh in the rest pose and per-vertex skinning weights.

    Returns:
        vertices (Vc, 3), faces (Fc, 3), colours (Vc, 3) float in [0, 1], and skinning
        weights (Vc, J_all): each clothed vertex takes the weights of its closest body point.
    """
    with torch.no_grad():
        rest = body(body.default_params(1))
    v, j = rest.vertices[0].numpy(), rest.joints[0].numpy()
    garments, hair = demo_outfit()
    clothed = ClothedBody(body, v, v, j, j, np.eye(3), garments, hair, SKIN)
    lo, hi = clothed.bounds()
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    surface = extract_surface(clothed.field, centre - half, centre + half, resolution=resolution,
                              coarse_resolution=resolution // 8, level=0.0, inside="below")
    colors = clothed.colors(surface.vertices)
    closest = clothed.query.closest(surface.vertices, sign=False)
    weights = closest.interpolate(body.skinning_weights.numpy()).astype(np.float32)
    return surface.vertices, surface.faces, colors, weights


def _backdrop(size: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, size)[:, None, None]
    grad = (1 - t) * np.asarray(BACKDROP_TOP) + t * np.asarray(BACKDROP_BOTTOM)
    return np.broadcast_to(grad, (size, size, 3)).astype(np.float32)


def demo_motion(body, n_frames: int):
    """Parameters of the demo motion: one turn from -50 to +50 degrees and back, arms
    raised to near horizontal and lowered twice, elbows bending a little."""
    params = body.default_params(n_frames)
    phase = torch.linspace(0.0, 1.0, n_frames, dtype=params.shape.dtype)
    yaw = math.radians(50.0) * torch.sin(2 * math.pi * phase)
    raise_arm = 0.5 * (1 - torch.cos(4 * math.pi * phase))  # 0 -> 1 -> 0, twice
    j = body.joint_names.index
    params.global_orient[:, 2] = yaw
    params.body_pose[:, j("upperarm01.L"), 1] = -1.1 * raise_arm
    params.body_pose[:, j("upperarm01.R"), 1] = 1.1 * raise_arm
    params.body_pose[:, j("lowerarm01.L"), 0] = -0.3 * raise_arm
    params.body_pose[:, j("lowerarm01.R"), 0] = -0.3 * raise_arm
    return params


def render_demo_frames(n_frames: int = 24, size: int = 512, seed: int = 0,
                       resolution: int = DEMO_RESOLUTION) -> list[np.ndarray]:
    """Render the demo motion; returns ``n_frames`` (size, size, 3) uint8 RGB images."""
    if n_frames < 1 or size < 64:
        raise ValueError(f"need n_frames >= 1 and size >= 64, got {n_frames}, {size}")
    body = load_body_model("anny")
    verts, faces, colors, weights = dressed_rest_mesh(body, resolution)
    params = demo_motion(body, n_frames)
    with torch.no_grad():
        out = body(params)
        posed = lbs(torch.from_numpy(verts)[None].expand(n_frames, -1, -1).to(out.vertices),
                    torch.from_numpy(weights).to(out.vertices), out.joint_transforms).numpy()
    rng = np.random.default_rng(seed)
    colors = np.clip(colors * (1.0 + 0.02 * rng.standard_normal((len(colors), 1))), 0, 1)
    # fixed camera: fitted to the rest pose with room for raised arms
    camera = OrthoCamera.fit(verts, image_size=size, margin=0.12)
    backdrop = np.rint(_backdrop(size) * 255).astype(np.uint8)
    frames = []
    for i in range(n_frames):
        caster = RayCaster(posed[i], faces, size=size)
        maps = caster.render("front", camera)
        shadow = caster.shadow(maps, LIGHT_DIR, camera, samples=4, spread=0.08)
        rgb = shade(maps, interpolate(maps, faces, colors), LIGHT_DIR, ambient=0.45,
                    shadow=shadow)
        frames.append(np.where(maps.mask[..., None], rgb, backdrop).astype(np.uint8))
    return frames


def make_demo_video(path: str | Path, *, n_frames: int = 24, size: int = 512,
                    fps: float = 12.0, seed: int = 0, resolution: int = DEMO_RESOLUTION) -> Path:
    """Write the demo video (MP4, ``size`` x ``size``, ``fps``) atomically and return its path.

    ``resolution`` is the grid of the clothed mesh (128 is enough for small test videos).
    """
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"{path}: the demo video is written as .mp4")
    frames = render_demo_frames(n_frames=n_frames, size=size, seed=seed, resolution=resolution)
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
        if not writer.isOpened():
            raise OSError(f"{path}: OpenCV cannot open an MP4 writer")
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        writer.release()
    log.info("wrote %s (%d frames, %d px, %.1f fps)", path, n_frames, size, fps)
    return path
