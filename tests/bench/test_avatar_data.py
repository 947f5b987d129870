"""The avatar benchmark's data set (icon.bench.avatar_data): a tiny one, and the
reconstructions of avatar frames from their one image, on one tiny frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.bench.avatar_data import (
    AvatarDataSettings,
    SubjectPoser,
    make_avatar_dataset,
    reconstruct_from_image,
    reconstructed_frames,
)
from icon.metrics.surface import surface_metrics
from icon.render.camera import OrthoCamera, yaw_view

#: one frame, meshed at 80, seen at 256^2, reconstructed on a 64 grid (about 1 s)
TINY = AvatarDataSettings(train_poses=1, heldout=(), resolution=80, image_size=256)
RECON_RESOLUTION = 64
#: the reconstruction must be closer to the clothed mesh than the naked ground-truth body
#: is, by this factor. Measured on this frame: reconstruction 1.17 cm, naked body 1.50 cm
#: (ratio 0.78); the same image reconstructed with the camera turned round (looking from
#: behind, the silhouette mirrored) 2.18 cm (ratio 1.45), which the bound rejects.
BOUND_VS_BODY = 0.9


def test_avatar_dataset_tiny(body):
    data = make_avatar_dataset(body, AvatarDataSettings(train_poses=1, heldout=(("test-nfp", 1),),
                                                        resolution=40, image_size=128))
    assert len(data.train) == 1 and len(data.heldout) == 1
    frame = data.heldout[0]
    assert frame.name == "test-nfp/0" and frame.family == "kick"
    assert frame.vertices.shape[1] == 3 and len(frame.faces) > 500
    assert frame.visibility.shape == (len(frame.vertices),)
    assert 0.15 < frame.visibility.mean() < 0.7
    assert np.allclose(frame.params.shape[0].numpy(), data.shape)
    assert data.meta["garments"] == ["shorts", "long_sleeve", "shoes"]


@pytest.fixture(scope="module")
def setting(body):
    from icon.implicit.train import load_implicit
    from icon.normals.predict import load_normals

    data = make_avatar_dataset(body, TINY)
    nets = load_normals(), load_implicit()
    recs = reconstructed_frames(body, data, normals=nets[0], implicit=nets[1],
                                resolution=RECON_RESOLUTION)
    return data, nets, recs


def _naked_chamfer(body, frame) -> tuple[float, np.ndarray]:
    with torch.no_grad():
        v = body(frame.params).vertices[0].numpy()
    return surface_metrics((frame.vertices, frame.faces), (v, body.faces.numpy())).chamfer_cm, v


def test_reconstruction_lies_on_the_frame_mesh(body, setting):
    data, _, (rec,) = setting
    frame = data.train[0]
    assert rec.name == frame.name
    assert len(rec.faces) > 1000 and rec.vertices.dtype == np.float32
    assert rec.faces.min() >= 0 and rec.faces.max() < len(rec.vertices)
    assert np.isfinite(rec.vertices).all()
    # within the frame mesh's box grown by 10 cm (measured: up to 7.6 cm out, flaps of the
    # implicit function beside the hands; the reconstruction box reaches 15 cm off the body)
    lo, hi = frame.vertices.min(0) - 0.1, frame.vertices.max(0) + 0.1
    assert ((rec.vertices >= lo) & (rec.vertices <= hi)).all()
    naked, _ = _naked_chamfer(body, frame)
    chamfer = surface_metrics((frame.vertices, frame.faces), (rec.vertices, rec.faces)).chamfer_cm
    assert chamfer < BOUND_VS_BODY * naked, (chamfer, naked)


def test_visibility_and_image(setting):
    data, _, (rec,) = setting
    assert rec.visibility.shape == (len(rec.vertices),) and rec.visibility.dtype == bool
    assert 0.2 < rec.visibility.mean() < 0.8
    assert rec.rgb.shape == (TINY.image_size, TINY.image_size, 3) and rec.rgb.dtype == np.uint8
    assert rec.mask.shape == (TINY.image_size, TINY.image_size)
    assert 0.05 < rec.mask.mean() < 0.5  # a person framed with a margin, not all or nothing
    assert set(rec.seconds) == {"render", "normals", "reconstruct", "clean", "visibility"}


def test_a_wrong_camera_fails_the_bound(body, setting):
    """Negative control: the same image reconstructed as if seen from behind."""
    data, (normals, implicit), (rec,) = setting
    frame = data.train[0]
    cam = frame.camera
    behind = OrthoCamera(rotation=yaw_view(np.pi) @ cam.rotation, scale=cam.scale,
                         translation=cam.translation, image_size=cam.image_size)
    naked, body_vertices = _naked_chamfer(body, frame)
    v, f = reconstruct_from_image(rec.rgb, rec.mask, body_vertices, body.faces.numpy(), behind,
                                  normals, implicit, resolution=RECON_RESOLUTION)
    if len(f):
        chamfer = surface_metrics((frame.vertices, frame.faces), (v, f)).chamfer_cm
        assert chamfer > BOUND_VS_BODY * naked, (chamfer, naked)


def test_the_render_uses_the_frame_camera(body, setting):
    """The image is of the frame's pose seen by its camera: the mask is the silhouette of
    the frame mesh through the frame camera."""
    from icon.render.raycast import RayCaster

    data, _, (rec,) = setting
    frame = data.train[0]
    mask = RayCaster(frame.vertices, frame.faces, size=TINY.image_size).render(
        "front", frame.camera).mask
    assert np.array_equal(mask, rec.mask)
    poser = SubjectPoser(body, TINY.subject_split, TINY.subject_index, TINY.seed)
    clothed, _ = poser.clothed(frame.params)
    # the frame mesh is the zero set of the pose's garment field (measured median 0.2 mm)
    assert np.median(np.abs(clothed.field(frame.vertices.astype(np.float64)))) < 0.002
