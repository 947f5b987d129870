"""The implicit MLP, its training loop, checkpoints and loading."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.implicit.model import WIDTHS, ImplicitMLP


def test_architecture():
    model = ImplicitMLP()
    assert [layer.in_features for layer in model.layers] == [7, WIDTHS[0] + 7, WIDTHS[1] + 7]
    assert model.out.in_features == WIDTHS[2] + 7
    occ = model(torch.randn(11, 7))
    assert occ.shape == (11,) and (occ >= 0).all() and (occ <= 1).all()


def test_forward_is_the_concatenated_skip_mlp():
    """The skip connections without concatenation: the same function and gradients as
    ``layer(cat([h, x]))`` written out."""
    model = ImplicitMLP(in_dim=9).double()
    x = torch.randn(37, 9, dtype=torch.float64, requires_grad=True)

    def reference(f):
        h = f
        for i, layer in enumerate(model.layers):
            h = model.act(layer(h if i == 0 else torch.cat([h, f], -1)))
        return torch.sigmoid(model.out(torch.cat([h, f], -1))).squeeze(-1)

    torch.testing.assert_close(model(x), reference(x), atol=1e-12, rtol=0)
    w = torch.linspace(-1, 1, 37, dtype=torch.float64)
    (g,) = torch.autograd.grad((model(x) * w).sum(), x)
    (g_ref,) = torch.autograd.grad((reference(x) * w).sum(), x)
    torch.testing.assert_close(g, g_ref, atol=1e-12, rtol=0)


def test_training_resumes_and_loads(body, tmp_path):
    from icon.implicit.train import TrainSettings, load_implicit, train_implicit
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=1500, occ_uniform=500)
    shard = generate_shard(tmp_path / "train.zip", split="train", shard=0,
                           subjects_per_shard=1, seed=2, settings=tiny, body=body)
    val = generate_shard(tmp_path / "val.zip", split="val", shard=0, subjects_per_shard=1,
                         seed=2, settings=tiny, body=body)
    out = tmp_path / "run"
    settings = TrainSettings(steps=150, batch_size=1024, val_every=50)
    ckpt = train_implicit([shard], [val], out, settings)
    history = torch.load(ckpt, weights_only=False)["history"]
    assert [h["step"] for h in history] == [50, 100, 150]
    # one subject, 2 views: its 2,000 own samples and 4,096 domain points per view
    assert torch.load(ckpt, weights_only=False)["train_rows"] == 2 * (2000 + 4096)
    assert history[-1]["val_mse"] < history[0]["val_mse"]  # it learns
    assert history[-1]["val_iou"] > 0.3
    assert (out / "loss.png").is_file()
    # resuming from the last checkpoint continues to the new step count
    train_implicit([shard], [val], out, TrainSettings(steps=200, batch_size=1024, val_every=50))
    assert torch.load(ckpt, weights_only=False)["step"] == 200
    # a checkpoint of other settings is refused, not resumed into a mixture
    with pytest.raises(ValueError, match="other settings"):
        train_implicit([shard], [val], out, TrainSettings(steps=250, batch_size=1024,
                                                          val_every=50, silhouette=False))
    assert torch.load(ckpt, weights_only=False)["step"] == 200
    model = load_implicit(ckpt)
    assert isinstance(model, ImplicitMLP) and not model.training
    bad = torch.load(ckpt, weights_only=False)
    bad["widths"] = [8, 8, 8]
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="does not match"):
        load_implicit(tmp_path / "bad.pt")
    with pytest.raises(FileNotFoundError, match="train one"):
        load_implicit(tmp_path / "missing.pt")
    assert np.isfinite(history[-1]["val_mse"])
    assert model.in_dim == 9 and model.silhouette  # the default: with the silhouette channels
    assert torch.load(ckpt, weights_only=False)["features"][-2:] == ["mask_dist",
                                                                    "body_mask_dist"]
    # ICON's 7-d feature alone: a 7-d function that loads as one
    plain = train_implicit([shard], [val], tmp_path / "plain",
                           TrainSettings(steps=50, batch_size=1024, val_every=50,
                                         silhouette=False))
    model = load_implicit(plain)
    assert model.in_dim == 7 and not model.silhouette
    # fine-tuning: a run started from a function begins where it ended
    tuned = train_implicit([shard], [val], tmp_path / "tuned",
                           TrainSettings(steps=50, batch_size=1024, val_every=50,
                                         init_from=str(ckpt)))
    first = torch.load(tuned, weights_only=False)["history"][0]["val_mse"]
    assert first < history[0]["val_mse"]  # better than a fresh start after as many steps
    with pytest.raises(ValueError, match="cannot start"):
        train_implicit([shard], [val], tmp_path / "mismatch",
                       TrainSettings(steps=50, batch_size=1024, val_every=50, silhouette=False,
                                     init_from=str(ckpt)))
