"""The global-encoder baseline (PIFu*-like): shapes, pixel alignment, gradients, learning."""

from __future__ import annotations

import numpy as np
import torch

from icon.implicit.global_model import (
    FEATURE_CHANNELS,
    INPUT_SIZE,
    GlobalImplicit,
    GlobalTrainSettings,
    encoder_input,
    load_global,
    sample_pixel_features,
    train_global,
)
from icon.implicit.model import WIDTHS
from icon.render.camera import OrthoCamera, pixel_to_ndc


def test_shapes_and_the_mlp_is_the_implicit_functions():
    torch.manual_seed(0)
    model = GlobalImplicit()
    image = torch.rand(2, 4, INPUT_SIZE, INPUT_SIZE)
    fmap = model.encoder(image)
    assert fmap.shape == (2, FEATURE_CHANNELS, INPUT_SIZE // 2, INPUT_SIZE // 2)
    occ = model(image, torch.rand(2, 100, 3) * 2 - 1)
    assert occ.shape == (2, 100) and (occ >= 0).all() and (occ <= 1).all()
    assert model.mlp.widths == WIDTHS and model.mlp.in_dim == FEATURE_CHANNELS + 1


def test_a_feature_at_a_known_pixel_is_read_by_a_point_projecting_there():
    fmap = torch.zeros(1, 3, 128, 128)
    r, c = 37, 90
    fmap[0, :, r, c] = torch.tensor([1.0, 2.0, 3.0])
    # a body-frame point that a 512^2 camera projects to the centre of feature pixel (c, r)
    camera = OrthoCamera(scale=0.9, translation=np.array([0.05, -0.1, 0.0]), image_size=512)
    uv = np.array([[4 * c + 2.0, 4 * r + 2.0]])  # 4 image pixels per feature pixel
    ndc = np.concatenate([pixel_to_ndc(uv, 512), [[0.3]]], axis=1)
    point = camera.from_ndc(ndc)
    back = torch.from_numpy(camera.to_ndc(point)).float()[None]
    got = sample_pixel_features(fmap, back)[0, 0]
    assert torch.allclose(got, torch.tensor([1.0, 2.0, 3.0]), atol=1e-5)
    # one feature pixel to the right reads nothing; half a pixel reads half
    side = sample_pixel_features(fmap, back + torch.tensor([[[2 / 128, 0, 0]]]))[0, 0]
    half = sample_pixel_features(fmap, back + torch.tensor([[[1 / 128, 0, 0]]]))[0, 0]
    assert torch.allclose(side, torch.zeros(3), atol=1e-6)
    assert torch.allclose(half, torch.tensor([0.5, 1.0, 1.5]), atol=1e-5)


def test_sampling_gradients():
    torch.manual_seed(0)
    fmap = torch.rand(1, 2, 6, 6, dtype=torch.float64, requires_grad=True)
    ndc = (torch.rand(1, 5, 3, dtype=torch.float64) * 1.6 - 0.8).requires_grad_()
    assert torch.autograd.gradcheck(sample_pixel_features, (fmap, ndc))


def test_encoder_input_masks_and_resizes():
    rgb = np.full((512, 512, 3), 200, np.uint8)
    mask = np.zeros((512, 512), bool)
    mask[:, :256] = True
    x = encoder_input(rgb, mask)
    assert x.shape == (4, INPUT_SIZE, INPUT_SIZE) and x.dtype == np.uint8
    assert (x[:3, :, :127] == 200).all() and (x[:, :, 129:] == 0).all()
    assert (x[3, :, :127] == 255).all()


def test_it_overfits_one_image():
    torch.manual_seed(0)
    model = GlobalImplicit()
    image = torch.rand(1, 4, INPUT_SIZE, INPUT_SIZE)
    pts = torch.rand(1, 512, 3) * 2 - 1
    labels = (pts.norm(dim=-1) < 0.7).float()  # a ball
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    first = None
    for _ in range(60):
        loss = ((model(image, pts) - labels) ** 2).mean()
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first


def test_training_resumes_and_loads(body, tmp_path):
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=1500, occ_uniform=500)
    shard = generate_shard(tmp_path / "train.zip", split="train", shard=0,
                           subjects_per_shard=1, seed=2, settings=tiny, body=body)
    out = tmp_path / "run"
    settings = GlobalTrainSettings(steps=4, batch_size=256, views_per_batch=2, val_every=2)
    ckpt = train_global([shard], [shard], out, settings)
    history = torch.load(ckpt, weights_only=False)["history"]
    assert [h["step"] for h in history] == [2, 4] and (out / "loss.png").is_file()
    train_global([shard], [shard], out, GlobalTrainSettings(steps=6, batch_size=256,
                                                            views_per_batch=2, val_every=2))
    assert torch.load(ckpt, weights_only=False)["step"] == 6
    model = load_global(ckpt)
    assert not model.training


class _Slab(torch.nn.Module):
    """Stands in for the MLP: inside where the depth feature (last column) is |z| < 0.5."""

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return (f[:, -1].abs() < 0.5).float()


def test_reconstruction_is_in_the_body_frame_and_bounded_by_the_mask():
    from icon.implicit.global_model import reconstruct_global
    from icon.render.camera import yaw_view

    model = GlobalImplicit()
    model.mlp = _Slab()
    uv = np.stack(np.meshgrid(np.arange(512) + 0.5, np.arange(512) + 0.5), -1)
    mask = np.linalg.norm(uv - 256, axis=-1) < 128  # a disk of radius 0.5 NDC
    camera = OrthoCamera(rotation=yaw_view(0.7), scale=1.3,
                         translation=np.array([0.1, 0.2, 0.0]), image_size=512)
    rgb = np.zeros((512, 512, 3), np.uint8)
    result = reconstruct_global(model, rgb, mask, camera, resolution=32)
    ndc = camera.to_ndc(result.vertices.astype(np.float64))  # a cylinder in NDC
    assert np.abs(np.abs(ndc[:, 2]).max() - 0.5) < 0.05
    assert np.linalg.norm(ndc[:, :2], axis=1).max() < 0.5 + 0.05
    assert np.linalg.norm(ndc[:, :2], axis=1).max() > 0.5 - 0.05
