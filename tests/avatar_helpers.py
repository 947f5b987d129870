"""Small avatar folders and filmed subjects on disk, as the workflow's stages leave them, for
the tests of `icon animate` (the stage and the command line)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from icon.io import write_json

#: the filmed subject's body shape (the avatar's is example_params')
FILMED_SHAPE = (0.2, 0.6, 0.5, 0.8, 0.3, 0.5)
#: seconds between the filmed subject's frames
FRAME_STEP_S = 0.2


def write_tiny_avatar(body, folder: Path, resolution: int = 40) -> Path:
    """An untrained avatar without pose conditioning (pose_dim 0: every pose meshes the same
    canonical surface), with forward weights unlike the body's, saved as the avatar stage
    does: ``avatar.pt`` and a coloured ``canonical.ply``."""
    from icon.avatar.animate import canonical_mesh, save_avatar
    from icon.avatar.train import AvatarSettings, build_avatar
    from icon.body.anny_body import example_params
    from icon.post.export import write_ply

    torch.manual_seed(0)
    settings = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2,
                              sdf_frequencies=2, pose_dim=0, weight_grid_voxel_m=0.05)
    avatar = build_avatar(body, example_params(body).shape, settings)
    with torch.no_grad():
        avatar.skinning.fwd.net[-1].weight.normal_(std=0.5)
    folder.mkdir(parents=True, exist_ok=True)
    save_avatar(avatar, folder / "avatar.pt")
    v, f, _ = canonical_mesh(avatar, resolution=resolution)
    colours = np.where(v[:, 2:3] > 0, [[200, 40, 30]], [[30, 40, 200]]).astype(np.uint8)
    write_ply(folder / "canonical.ply", v, f, colours)
    return folder


def write_filmed_subject(body, folder: Path, frames: int = 4, step_px: int = 12) -> Path:
    """A video subject's results folder after its fit and refine stages: ``frames`` fitted
    frames of a built-in motion, front cameras, crops sliding ``step_px`` source pixels a
    frame to the right, timestamps every :data:`FRAME_STEP_S` seconds."""
    from icon.avatar.motion import builtin_motion
    from icon.body.model import BodyParams
    from icon.render.camera import OrthoCamera

    motion = builtin_motion(body, torch.tensor(FILMED_SHAPE), keys=2,
                            frames_per_key=(frames + 1) // 2)
    ids = [f"{t:06d}" for t in range(frames)]
    (folder / "fit").mkdir(parents=True, exist_ok=True)
    segment, stamps = [], []
    for t, frame in enumerate(ids):
        params = BodyParams(*(x[t:t + 1] for x in dataclasses.astuple(motion)))
        with torch.no_grad():
            v = body(params).vertices[0].double().numpy()
        camera = OrthoCamera.fit(v, image_size=512, margin=0.1)
        record = {key: value[0].tolist() for key, value in params.as_numpy().items()}
        record.update(camera_rotation=camera.rotation.tolist(), camera_scale=camera.scale,
                      camera_translation=camera.translation.tolist(), image_size=512)
        write_json(folder / "refine" / frame / "refined_body.json", record)
        np.savez(folder / "fit" / f"{frame}.npz", **{k: np.asarray(v) for k, v in record.items()})
        segment.append({"frame": frame, "kept": True,
                        "crop": {"x0": 40 + step_px * t, "y0": 0, "side": 640}})
        stamps.append({"frame": frame, "timestamp": FRAME_STEP_S * t})
    write_json(folder / "fit" / "index.json", {"fitted": ids, "n_fitted": frames})
    write_json(folder / "segment" / "index.json", {"size": 512, "frames": segment})
    write_json(folder / "frames" / "frames.json", {"kind": "video", "frames": stamps})
    return folder
