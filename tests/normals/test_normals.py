"""The normal networks: architecture, losses, training batches, training and loading."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from icon.normals.data import PATTERN_KINDS, Augment, Batches, Samples, paint_pattern
from icon.normals.losses import (
    angular_error_deg,
    detail_loss,
    gradient_energy_ratio,
    gradient_error,
    masked_l1,
)
from icon.normals.model import NormalNet, NormalPair, unit_normals
from icon.normals.train import copy_body


def _inputs(b=2, size=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(b, 3, size, size, generator=g)
    mask = torch.zeros(b, 1, size, size)
    mask[..., size // 4: 3 * size // 4, size // 3: 2 * size // 3] = 1
    body = F.normalize(torch.randn(b, 3, size, size, generator=g), dim=1) * mask
    return rgb, mask, body


def test_network_outputs_unit_normals_inside_the_mask_only():
    rgb, mask, body = _inputs()
    net = NormalNet()
    n = net(rgb, mask, body)
    assert n.shape == (2, 3, 64, 64)
    norm = n.norm(dim=1, keepdim=True)
    assert torch.allclose(norm[mask > 0], torch.ones(1), atol=1e-4)
    assert (n * (1 - mask)).abs().max() == 0
    with pytest.raises(ValueError, match="multiples of 32"):
        net(rgb[..., :48], mask[..., :48], body[..., :48])
    with pytest.raises(ValueError, match="body"):
        net(rgb, mask)


def test_the_ablation_ignores_the_body():
    rgb, mask, body = _inputs()
    net = NormalNet(use_body=False)
    assert torch.equal(net(rgb, mask, body), net(rgb, mask, -body))
    with_body = NormalNet(use_body=True)
    assert not torch.equal(with_body(rgb, mask, body), with_body(rgb, mask, -body))


def test_pixels_off_the_mask_do_not_change_the_prediction_inside():
    rgb, mask, body = _inputs()
    net = NormalPair()
    other = rgb.clone()
    other[mask.expand_as(rgb) == 0] = 0.5  # another background
    for a, b in zip(net(rgb, mask, body, body), net(other, mask, body, body), strict=True):
        assert torch.allclose(a, b, atol=1e-6)


def test_mirror_average_is_exactly_mirror_equivariant():
    """The average of a prediction and its mirrored twin commutes with mirroring the input
    (image, mask, body maps), though the network itself does not."""
    from icon.normals.predict import mirror_maps, predict_normals_torch

    torch.manual_seed(0)
    rgb, mask, body = _inputs()
    net = NormalPair().eval()
    back = -body
    m_in = (mirror_maps(rgb), mirror_maps(mask), mirror_maps(body, True),
            mirror_maps(back, True))
    plain = predict_normals_torch(net, rgb, mask, body, back)
    plain_m = predict_normals_torch(net, *m_in)
    assert (plain_m[0] - mirror_maps(plain[0], True)).abs().max() > 1e-3  # not equivariant
    avg = predict_normals_torch(net, rgb, mask, body, back, mirror=True)
    avg_m = predict_normals_torch(net, *m_in, mirror=True)
    for a, b in zip(avg, avg_m, strict=True):
        assert torch.allclose(mirror_maps(a, True), b, atol=1e-5)
        norm = a.norm(dim=1, keepdim=True)
        assert torch.allclose(norm[mask > 0], torch.ones(1), atol=1e-4)
        assert (a * (1 - mask)).abs().max() == 0
    x = torch.randn(1, 3, 4, 5)
    assert torch.equal(mirror_maps(mirror_maps(x, True), True), x)
    assert torch.equal(mirror_maps(x, True)[0, 0, :, 0], -x[0, 0, :, -1])


def test_angular_error_of_a_known_rotation():
    _, mask, body = _inputs(b=1)
    n = F.normalize(torch.randn(1, 3, 64, 64), dim=1)
    n[:, 0] = 0  # perpendicular to the rotation axis: every normal turns by exactly 30 deg
    n = F.normalize(n, dim=1)
    a = math.radians(30)
    rot = torch.tensor([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    turned = torch.einsum("ij,bjhw->bihw", rot, n)
    err = angular_error_deg(turned, n, mask)
    assert err.shape == (1,) and abs(float(err) - 30.0) < 0.01  # mask-restricted mean


def test_detail_loss_sees_blur_and_is_zero_for_the_truth():
    _, mask, _ = _inputs(b=1)
    x = torch.linspace(0, 12 * math.pi, 64)
    sharp = F.normalize(torch.stack([torch.sin(x)[None].expand(64, 64), torch.zeros(64, 64),
                                     torch.ones(64, 64)])[None], dim=1)
    blurred = F.normalize(F.avg_pool2d(sharp, 5, stride=1, padding=2, count_include_pad=False),
                          dim=1)
    assert float(detail_loss(sharp, sharp, mask)) == 0.0
    assert float(detail_loss(blurred, sharp, mask)) > 0.01
    assert gradient_energy_ratio(blurred, sharp, mask) < 0.8
    assert abs(gradient_energy_ratio(sharp, sharp, mask) - 1.0) < 1e-6
    assert gradient_error(sharp, sharp, mask) == 0.0
    # the silhouette is not an edge the loss compares: values off the mask do not count
    off = sharp.clone()
    off[mask.expand_as(off) == 0] = 0
    assert float(detail_loss(off, sharp, mask)) == 0.0
    assert float(masked_l1(off, sharp, mask)) == 0.0


def test_copy_body_fills_uncovered_person_pixels_with_the_facing_normal():
    body = torch.zeros(1, 3, 4, 4)
    body[0, :, 0, 0] = torch.tensor([1.0, 0.0, 0.0])
    front, back = copy_body(body, "front"), copy_body(body, "back")
    assert torch.equal(front[0, :, 0, 0], torch.tensor([1.0, 0.0, 0.0]))
    assert torch.equal(front[0, :, 2, 2], torch.tensor([0.0, 0.0, 1.0]))
    assert torch.equal(back[0, :, 2, 2], torch.tensor([0.0, 0.0, -1.0]))


def _samples(n=3, size=64) -> Samples:
    from icon.render.camera import encode_normals

    rng = np.random.default_rng(0)
    mask = np.zeros((n, size, size), bool)
    mask[:, 8:56, 20:44] = True
    normals = np.zeros((n, size, size, 3))
    normals[..., 0] = 0.6  # pointing to the image right
    normals[..., 2] = 0.8
    enc = np.stack([encode_normals(normals[i], mask[i]) for i in range(n)])
    maps = {k: enc.copy() for k in ("normal_front", "normal_back", "body_normal_front",
                                    "body_normal_back", "pert_normal_front", "pert_normal_back")}
    rgb = rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8)
    return Samples(rgb=rgb, mask=mask, maps=maps, meta=[{}] * n)


def test_batches_crops_masks_and_flips():
    samples = _samples()
    batch = next(Batches(samples, batch_size=16, crop=32, seed=1))
    assert batch.rgb.shape == (16, 3, 32, 32) and batch.mask.shape == (16, 1, 32, 32)
    assert (batch.mask.flatten(1).sum(1) > 0).all()  # every crop sees the person
    assert (batch.mask <= batch.mask_in).all()  # no loss where the input hides the person
    assert batch.rgb.min() >= 0 and batch.rgb.max() <= 1
    inside = batch.mask[:, 0] > 0
    nx = batch.target_front[:, 0][inside]
    # flipped crops have the x component negated, the others not; nothing else changes
    assert torch.allclose(nx.abs(), torch.full_like(nx, 0.6), atol=0.01)
    assert (nx < 0).any() and (nx > 0).any()
    norm = batch.target_front.norm(dim=1)[inside]
    assert torch.allclose(norm, torch.ones_like(norm), atol=1e-3)


def test_batches_without_augmentation_reproduce_the_data():
    samples = _samples()
    off = Augment(colour=0, blur=0, noise=0, jpeg=0, mask_morph=0, occlusion=0,
                  out_of_frame=0, flip=0)
    a = next(Batches(samples, batch_size=4, crop=64, augment=off, seed=3))
    b = next(Batches(samples, batch_size=4, crop=64, augment=off, seed=3))
    assert torch.equal(a.rgb, b.rgb)
    assert torch.equal(a.mask, a.mask_in)
    ref = torch.from_numpy(samples.rgb.astype(np.float32) / 255).permute(0, 3, 1, 2)
    assert any(torch.allclose(a.rgb[0], r) for r in ref)


@pytest.mark.parametrize("kind", PATTERN_KINDS)
def test_painted_patterns_change_the_albedo_not_the_shading(kind):
    """The same pattern over two shadings of one cloth: the ratio to the unpainted image is
    the same (the pattern multiplies the albedo), it is 1 off the person, and not 1
    everywhere on it."""
    size = 96
    mask = np.zeros((size, size), bool)
    mask[8:88, 20:76] = True
    albedo = np.array([0.5, 0.4, 0.3], np.float32)
    ramp = np.linspace(0.3, 0.9, size, dtype=np.float32)
    ratios = []
    for shading in (ramp[None, :], ramp[:, None]):
        rgb = np.broadcast_to(shading[..., None] * albedo, (size, size, 3)).copy()
        out = paint_pattern(rgb, mask, np.random.default_rng(7), kind=kind)
        assert out.shape == rgb.shape and out.dtype == np.float32
        np.testing.assert_array_equal(out[~mask], rgb[~mask])
        ratios.append(out / rgb)
    unclipped = (ratios[0] * 0.9 * albedo < 1.0).all(-1) & (ratios[1] * 0.9 * albedo < 1.0).all(-1)
    np.testing.assert_allclose(ratios[0][unclipped], ratios[1][unclipped], rtol=1e-5)
    assert (np.abs(ratios[0][mask] - 1) > 0.05).any()


def test_patterns_are_other_hues_or_shades_of_the_same_colour():
    """Half the patterns scale the three channels alike (black-and-white prints), half
    apart (another hue)."""
    rgb = np.full((32, 32, 3), 0.4, np.float32)
    mask = np.ones((32, 32), bool)
    grey = 0
    for seed in range(40):
        out = paint_pattern(rgb, mask, np.random.default_rng(seed), kind="blocks")
        ratio = out[(np.abs(out - rgb) > 1e-3).any(-1)] / 0.4
        if len(ratio) == 0:
            continue
        grey += bool(np.allclose(ratio, ratio[:, :1], atol=1e-4))
    assert 10 <= grey <= 30, grey


def test_pattern_augmentation_changes_the_image_only():
    samples = _samples()
    off = dict(colour=0, blur=0, noise=0, jpeg=0, mask_morph=0, occlusion=0, out_of_frame=0,
               flip=0)
    # one crop: the pattern's draws come after the crop's, so later crops would differ
    plain = next(Batches(samples, batch_size=1, crop=64, augment=Augment(**off), seed=3))
    painted = next(Batches(samples, batch_size=1, crop=64, seed=3,
                           augment=Augment(**off, pattern=1.0)))
    for name in ("mask", "mask_in", "body_front", "target_front", "target_back"):
        assert torch.equal(getattr(plain, name), getattr(painted, name))
    changed = (plain.rgb != painted.rgb).any(1)
    assert changed.any() and not changed[plain.mask_in[:, 0] == 0].any()
    with pytest.raises(ValueError, match="unknown pattern kind"):
        paint_pattern(np.zeros((8, 8, 3), np.float32), np.ones((8, 8), bool),
                      np.random.default_rng(0), kind="tartan")


def test_plain_crops_are_the_painted_ones_without_the_pattern():
    """Batches(plain=True): the same stream as without (every array equal), and each
    painted crop's plain twin went through the same augmentations: with the pattern off
    it is exactly the crop, and with every augmentation on it differs from the painted
    crop only where the pattern is (the occluder, noise and JPEG are shared)."""
    samples = _samples()
    kw = dict(batch_size=6, crop=64, seed=4, augment=Augment(pattern=0.5, jpeg=0.0,
                                                             occlusion=1.0))
    with_plain = [next(b) for b in [Batches(samples, plain=True, **kw)] for _ in range(3)]
    without = [next(b) for b in [Batches(samples, **kw)] for _ in range(3)]
    for a, b in zip(with_plain, without, strict=True):
        for name in ("rgb", "mask_in", "mask", "body_front", "target_front", "target_back"):
            assert torch.equal(getattr(a, name), getattr(b, name))
        assert b.rgb_plain is None and b.painted is None
        assert a.painted.shape == (6, 1) and a.rgb_plain.shape == a.rgb.shape
        unpainted = a.painted[:, 0] == 0
        assert torch.equal(a.rgb_plain[unpainted], a.rgb[unpainted])
    painted = torch.cat([a.painted[:, 0] for a in with_plain]) > 0
    assert 3 <= int(painted.sum()) <= 15
    # no pattern, every other augmentation: the plain twin is the crop itself
    nopattern = dict(kw, augment=Augment(pattern=1e-9, occlusion=1.0))
    batch = next(Batches(samples, plain=True, **nopattern))
    assert torch.equal(batch.rgb_plain, batch.rgb)
    # painted, the shared occluder (same place, same colours) and the same noise draws
    off = dict(colour=0, blur=0, jpeg=0, mask_morph=0, out_of_frame=0, flip=0)
    batch = next(Batches(samples, plain=True, batch_size=4, crop=64, seed=5,
                         augment=Augment(**off, noise=1.0, occlusion=1.0, pattern=1.0)))
    outside = batch.mask_in[:, 0] == 0  # the occluder and the background are not painted
    assert torch.allclose(batch.rgb_plain.permute(0, 2, 3, 1)[outside],
                          batch.rgb.permute(0, 2, 3, 1)[outside])
    assert (batch.rgb_plain != batch.rgb).any()


def test_leak_loss_is_zero_for_a_network_that_ignores_the_pattern():
    """The leak term compares the painted crop's prediction with the plain one's: zero for
    a network blind to the image, positive for one that reads it; refused without
    painted crops."""
    from icon.normals.model import NormalPair
    from icon.normals.train import TrainSettings, _pair_loss

    samples = _samples()
    batch = next(Batches(samples, plain=True, batch_size=4, crop=64, seed=5,
                         augment=Augment(pattern=1.0)))
    torch.manual_seed(0)
    net = NormalPair(use_body=True, widths=(8, 8, 8, 8, 8))
    _, parts = _pair_loss(net, batch, 0.0, leak_weight=1.0)
    assert parts["front_leak"] > 0 and parts["back_leak"] > 0
    blind = dataclasses.replace(batch, rgb=torch.zeros_like(batch.rgb),
                                rgb_plain=torch.zeros_like(batch.rgb))
    _, parts = _pair_loss(net, blind, 0.0, leak_weight=1.0)
    assert parts["front_leak"] == 0.0
    with torch.no_grad():
        with_leak, _ = _pair_loss(net, batch, 0.0, leak_weight=1.0)
        without, parts = _pair_loss(net, batch, 0.0)
    assert "front_leak" not in parts and with_leak.item() > without.item()
    with pytest.raises(ValueError, match="pattern_prob"):
        TrainSettings(leak_weight=1.0)


def _tiny_shard(body, tmp_path, seed: int):
    """One subject, 4 views at 64^2: a shard to load samples from."""
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=64, views=4, resolution=64, occ_near=100, occ_uniform=100)
    return generate_shard(tmp_path / "s.zip", split="train", shard=0, subjects_per_shard=1,
                          seed=seed, settings=tiny, body=body)


def test_filled_bodies_come_from_their_own_stream(body, tmp_path):
    """fill_prob 0 gives the earlier maps exactly; > 0 fattens some perturbed bodies only."""
    from icon.normals.data import load_samples
    from icon.render.camera import decode_normals

    shard = _tiny_shard(body, tmp_path, seed=2)
    plain = load_samples([shard], perturb_seed=5, body=body)
    again = load_samples([shard], perturb_seed=5, body=body, fill_prob=0.0)
    filled = load_samples([shard], perturb_seed=5, body=body, fill_prob=1.0)
    for key in ("pert_normal_front", "pert_normal_back"):
        np.testing.assert_array_equal(plain.maps[key], again.maps[key])
    np.testing.assert_array_equal(plain.maps["normal_front"], filled.maps["normal_front"])
    # a fattened body covers at least the pixels the thinner one does
    _, thin = decode_normals(plain.maps["pert_normal_front"])
    _, fat = decode_normals(filled.maps["pert_normal_front"])
    assert (fat | ~thin).all() and fat.sum() > thin.sum()


def test_reshaped_bodies_are_another_build_in_the_same_pose(body, tmp_path):
    """reshape_prob 0 gives the earlier maps exactly; 1 redraws the build of every perturbed
    body (gender, muscle, weight), whose maps differ, while the pose perturbation stays the
    same draw (the body covers most of the same pixels)."""
    from icon.normals.data import load_samples
    from icon.render.camera import decode_normals

    shard = _tiny_shard(body, tmp_path, seed=3)
    plain = load_samples([shard], perturb_seed=5, body=body)
    again = load_samples([shard], perturb_seed=5, body=body, reshape_prob=0.0)
    other = load_samples([shard], perturb_seed=5, body=body, reshape_prob=1.0)
    for key in ("pert_normal_front", "pert_normal_back"):
        np.testing.assert_array_equal(plain.maps[key], again.maps[key])
    np.testing.assert_array_equal(plain.maps["body_normal_front"], other.maps["body_normal_front"])
    for a, b in zip(plain.maps["pert_normal_front"], other.maps["pert_normal_front"],
                    strict=True):
        (na, ma), (nb, mb) = decode_normals(a), decode_normals(b)
        assert (ma != mb).any() or np.abs(na - nb)[ma].max() > 0.05  # another body
        assert (ma & mb).sum() > 0.5 * max(ma.sum(), mb.sum())  # in the same pose and place


def test_training_resumes_exports_and_loads(body, tmp_path):
    from icon.normals.predict import load_normals, predict_normals
    from icon.normals.train import TrainSettings, train_normals
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=100, occ_uniform=100)
    train = generate_shard(tmp_path / "train.zip", split="train", shard=0,
                           subjects_per_shard=1, seed=2, settings=tiny, body=body)
    val = generate_shard(tmp_path / "val.zip", split="val", shard=0, subjects_per_shard=1,
                         seed=2, settings=tiny, body=body)
    out = tmp_path / "run"
    s = TrainSettings(steps=4, batch_size=2, crop=64, val_every=2, val_samples=2,
                      l1_control_steps=2, precision="fp32")
    last = train_normals([train], [val], out, s)
    assert last["step"] == 4
    for key in ("val_prior_front_deg", "val_prior_back_deg", "val_noprior_front_deg",
                "val_l1_front_deg", "val_baseline_front_deg"):
        assert np.isfinite(last[key])
    for name in ("normals.pt", "normals_noprior.pt", "normals_l1.pt", "checkpoint.pt",
                 "loss.png", "val_grid.png", "history.json"):
        assert (out / name).is_file(), name
    resumed = train_normals([train], [val], out, TrainSettings(**{**s.as_dict(), "steps": 6}))
    assert resumed["step"] == 6
    with pytest.raises(ValueError, match="other settings"):
        train_normals([train], [val], out, TrainSettings(**{**s.as_dict(), "lr": 0.5}))

    net = load_normals(out / "normals.pt")
    assert net.use_body and not net.training
    assert not load_normals(out / "normals_noprior.pt").use_body
    rgb = np.zeros((64, 64, 3), np.uint8)
    mask = np.zeros((64, 64), bool)
    mask[10:50, 20:40] = True
    body_n = np.zeros((64, 64, 3), np.float32)
    body_n[mask] = (0, 0, 1)
    front, back = predict_normals(net, rgb, mask, body_n, -body_n)
    assert front.shape == (64, 64, 3) and np.allclose(np.linalg.norm(front[mask], axis=1), 1,
                                                      atol=1e-4)
    assert np.abs(back[~mask]).max() == 0
    with pytest.raises(ValueError, match="normal-network pair"):
        load_normals(out / "normals_l1.pt")
    with pytest.raises(FileNotFoundError, match="train_normals"):
        load_normals(tmp_path / "missing.pt")

    # fine-tuning: a run that starts from these exports starts from their weights
    from icon.normals.train import init_weights

    start = NormalPair(use_body=True)
    init_weights(start, out / "normals.pt")
    for a, b in zip(start.state_dict().values(), net.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="cannot start"):
        init_weights(NormalPair(use_body=False), out / "normals.pt")
    with pytest.raises(ValueError, match="cannot start"):
        init_weights(NormalNet(use_body=True), out / "normals.pt")
    with pytest.raises(FileNotFoundError, match="init_from"):
        init_weights(start, tmp_path / "missing.pt")
    # an image-only pair started from the pair with the body input (noprior_from_prior)
    # is that pair shown a body map of zeros
    image_only = NormalPair(use_body=False)
    init_weights(image_only, out / "normals.pt", drop_body=True)
    with pytest.raises(ValueError, match="cannot start"):  # it has no body input to drop
        init_weights(NormalPair(use_body=False), out / "normals_noprior.pt", drop_body=True)
    g = torch.Generator().manual_seed(1)
    rgb = torch.rand(1, 3, 64, 64, generator=g)
    mask = (torch.rand(1, 1, 64, 64, generator=g) > 0.3).float()
    zeros = torch.zeros(1, 3, 64, 64)
    with torch.no_grad():
        for a, b in zip(image_only(rgb, mask), start.eval()(rgb, mask, zeros, zeros),
                        strict=True):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
        shown_a_body = start(rgb, mask, zeros + 0.5, zeros)[0]
        assert (shown_a_body - image_only(rgb, mask)[0]).abs().max() > 1e-3
    tuned = train_normals([train], [val], tmp_path / "tuned",
                          TrainSettings(**{**s.as_dict(), "steps": 2, "init_from": str(out),
                                           "l1_control_steps": 0}))
    assert tuned["step"] == 2
    # the image-only pair alone (prior: false), fine-tuned from the same exports
    alone = train_normals([train], [val], tmp_path / "alone",
                          TrainSettings(**{**s.as_dict(), "steps": 2, "init_from": str(out),
                                           "l1_control_steps": 0, "prior": False}))
    assert np.isfinite(alone["val_noprior_front_deg"]) and "val_prior_front_deg" not in alone
    assert sorted(p.name for p in (tmp_path / "alone").glob("normals*.pt")) == \
        ["normals_noprior.pt"]
    # the same from the pair with the body input
    dropped = train_normals([train], [val], tmp_path / "dropped",
                            TrainSettings(**{**s.as_dict(), "steps": 2, "init_from": str(out),
                                             "l1_control_steps": 0, "prior": False,
                                             "noprior_from_prior": True}))
    assert np.isfinite(dropped["val_noprior_front_deg"])
    with pytest.raises(ValueError, match="nothing to train"):
        train_normals([train], [val], tmp_path / "none",
                      TrainSettings(**{**s.as_dict(), "prior": False, "noprior": False}))


def test_unit_normals_is_f_normalize_with_finite_gradients_at_zero():
    """The sum-of-squares normalisation gives F.normalize's values and gradients, along
    the channels or any other dimension, and a zero vector gets 0, with a finite
    gradient."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 3, 16, 24, generator=g, dtype=torch.float64)
    x[0, :, 3, 5] = 0.0  # a background pixel
    for dim in (1, -1):
        a = x.clone().requires_grad_(True)
        b = x.clone().requires_grad_(True)
        w = torch.randn(x.shape, generator=g, dtype=torch.float64)
        ours, theirs = unit_normals(a, dim=dim), F.normalize(b, dim=dim, eps=1e-6)
        torch.testing.assert_close(ours, theirs, atol=1e-12, rtol=0)
        (ours * w).sum().backward()
        (theirs * w).sum().backward()
        assert torch.isfinite(a.grad).all()
        torch.testing.assert_close(a.grad, b.grad, atol=1e-9, rtol=1e-9)
    assert (unit_normals(x)[0, :, 3, 5] == 0).all()
