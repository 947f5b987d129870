"""The bundled demo input, made by the project itself: no downloaded media.

A short video of an anny body, coloured (skin, hair, a top, shorts, shoes, painted as
vertex colours from the body-part labels), lit with Lambertian shading and soft shadows,
turning on the spot and raising and lowering its arms, in front of a plain backdrop.
Rendered with the ray-cast renderer from a fixed camera, as a person filmed on a tripod.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import torch

from icon.io import atomic_path

log = logging.getLogger(__name__)

#: RGB in [0, 1]
SKIN = (0.80, 0.60, 0.48)
HAIR = (0.16, 0.10, 0.07)
TOP = (0.20, 0.38, 0.62)
SHORTS = (0.22, 0.22, 0.26)
SHOES = (0.08, 0.08, 0.08)
BACKDROP_TOP, BACKDROP_BOTTOM = (0.78, 0.78, 0.76), (0.52, 0.50, 0.47)

#: the light, camera frame (towards the light): above, left of the camera
LIGHT_DIR = (-0.35, 0.55, 0.75)


def demo_vertex_colors(body, rest_vertices: np.ndarray, seed: int = 0) -> np.ndarray:
    """(V, 3) float colours in [0, 1] painting clothes and hair on an anny body.

    Args:
        body: the :class:`~icon.body.BodyModel` (for its part labels).
        rest_vertices: (V, 3) rest-pose vertices, body frame, metres.
    """
    parts = np.asarray(body.part_labels)
    names = body.part_names
    z, y = rest_vertices[:, 2], rest_vertices[:, 1]
    is_part = {name: parts == names.index(name) for name in names}
    colors = np.tile(np.asarray(SKIN), (len(parts), 1))
    head = is_part["head"]
    head_z = z[head]
    crown = head_z.max()
    # hair: top and back of the head
    hair = head & ((z > crown - 0.09) | ((y > 0.02) & (z > crown - 0.2)))
    top = is_part["torso"] & (z > -0.02) | is_part["upper_arm_l"] | is_part["upper_arm_r"]
    shorts = (is_part["torso"] & (z <= -0.02)) | is_part["upper_leg_l"] | is_part["upper_leg_r"]
    shoes = is_part["foot_l"] | is_part["foot_r"]
    colors[top] = TOP
    colors[shorts] = SHORTS
    colors[shoes] = SHOES
    colors[hair] = HAIR
    rng = np.random.default_rng(seed)
    colors *= 1.0 + 0.04 * rng.standard_normal((len(colors), 1))
    return np.clip(colors, 0.0, 1.0)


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


def render_demo_frames(n_frames: int = 24, size: int = 512, seed: int = 0) -> list[np.ndarray]:
    """Render the demo motion; returns ``n_frames`` (size, size, 3) uint8 RGB images."""
    from icon.body import load_body_model
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster, interpolate, shade

    if n_frames < 1 or size < 64:
        raise ValueError(f"need n_frames >= 1 and size >= 64, got {n_frames}, {size}")
    body = load_body_model("anny")
    params = demo_motion(body, n_frames)
    with torch.no_grad():
        out = body(params)
        rest = body(body.default_params(1))
    rest_v = rest.vertices[0].numpy()
    colors = demo_vertex_colors(body, rest_v, seed=seed)
    # fixed camera: fitted to the rest pose with room for raised arms
    camera = OrthoCamera.fit(rest_v, image_size=size, margin=0.12)
    faces = body.faces.numpy()
    backdrop = _backdrop(size)
    frames = []
    for i in range(n_frames):
        verts = out.vertices[i].numpy()
        caster = RayCaster(verts, faces, size=size)
        maps = caster.render("front", camera)
        shadow = caster.shadow(maps, LIGHT_DIR, camera, samples=4, spread=0.08)
        albedo = interpolate(maps, faces, colors)
        rgb = shade(maps, albedo, LIGHT_DIR, ambient=0.45, shadow=shadow)
        image = np.where(maps.mask[..., None], rgb, np.rint(backdrop * 255).astype(np.uint8))
        frames.append(image.astype(np.uint8))
    return frames


def make_demo_video(path: str | Path, *, n_frames: int = 24, size: int = 512,
                    fps: float = 12.0, seed: int = 0) -> Path:
    """Write the demo video (MP4, ``size`` x ``size``, ``fps``) atomically and return its path."""
    import cv2

    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"{path}: the demo video is written as .mp4")
    frames = render_demo_frames(n_frames=n_frames, size=size, seed=seed)
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
        if not writer.isOpened():
            raise OSError(f"{path}: OpenCV cannot open an MP4 writer")
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        writer.release()
    log.info("wrote %s (%d frames, %d px, %.1f fps)", path, n_frames, size, fps)
    return path
