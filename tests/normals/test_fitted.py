"""Fitted bodies as the normal networks' inputs: aligned with the sample, stored, used."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def shard(body, tmp_path_factory):
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=256, views=2, resolution=64, occ_near=100, occ_uniform=100)
    return generate_shard(tmp_path_factory.mktemp("fitted") / "s.zip", split="train", shard=0,
                          subjects_per_shard=1, seed=3, settings=tiny, body=body)


@pytest.fixture(scope="module")
def fitted(body, shard, tmp_path_factory):
    from icon.normals.fitted import fitted_maps, write_fitted

    maps = fitted_maps(shard, hps={"iterations": 60}, body=body)
    return maps, write_fitted(maps, tmp_path_factory.mktemp("fitted_out") / "fitted_0000.npz")


def test_the_fitted_body_lies_on_the_person_in_the_sample_frame(shard, fitted):
    """The fit's camera, carried back from the crop, puts the fitted body on the person."""
    from icon.render.camera import decode_normals
    from icon.synth.shards import Shard

    maps, _ = fitted
    assert maps["ok"].any(), maps["reason"]
    s = Shard(shard)
    for i in np.nonzero(maps["ok"])[0]:
        person = s.sample(int(i))["mask"]
        for side in ("front", "back"):
            n, body_mask = decode_normals(maps[f"normal_{side}"][i])
            iou = (body_mask & person).sum() / (body_mask | person).sum()
            assert iou > 0.6, (i, side, iou)
            assert np.sign(n[body_mask][:, 2].mean()) == (1 if side == "front" else -1)
    for i in np.nonzero(~maps["ok"])[0]:
        assert maps["reason"][i] and not maps["normal_front"][i].any()


def test_fitted_bodies_are_stored_checked_and_used_in_training(body, shard, fitted, tmp_path):
    import torch

    from icon.normals.data import Augment, Batches, decode_maps, load_samples
    from icon.normals.fitted import read_fitted

    maps, path = fitted
    back = read_fitted(path, samples=len(maps["ok"]))
    for key in ("normal_front", "normal_back", "ok"):
        np.testing.assert_array_equal(back[key], maps[key])
    with pytest.raises(ValueError, match="its shard has"):
        read_fitted(path, samples=len(maps["ok"]) + 1)
    with pytest.raises(FileNotFoundError, match="fitted_bodies"):
        read_fitted(tmp_path / "none.npz")
    np.savez(tmp_path / "bad.npz", ok=np.ones(2, bool))
    with pytest.raises(ValueError, match="not a fitted-bodies file"):
        read_fitted(tmp_path / "bad.npz")

    samples = load_samples([shard], body=body, fitted_paths=[path])
    np.testing.assert_array_equal(samples.fitted, maps["ok"])
    ok = maps["ok"]
    np.testing.assert_array_equal(samples.maps["fit_normal_front"][ok], maps["normal_front"][ok])
    np.testing.assert_array_equal(samples.maps["fit_normal_front"][~ok],
                                  samples.maps["pert_normal_front"][~ok])
    with pytest.raises(ValueError, match="fitted bodies"):
        Batches(load_samples([shard], body=body), fitted_prob=0.5)
    # every body input is the fitted one when both probabilities are 1
    off = Augment(colour=0, blur=0, noise=0, jpeg=0, mask_morph=0, occlusion=0,
                  out_of_frame=0, flip=0)
    only = samples.__class__(rgb=samples.rgb[ok], mask=samples.mask[ok],
                             maps={k: v[ok] for k, v in samples.maps.items()},
                             meta=[m for m, g in zip(samples.meta, ok, strict=True) if g],
                             fitted=samples.fitted[ok])
    size = only.rgb.shape[1]
    batch = next(Batches(only, batch_size=2, crop=size, perturb_prob=1.0, fitted_prob=1.0,
                         augment=off, seed=0))
    fits = torch.from_numpy(decode_maps(only.maps["fit_normal_front"]))
    assert all(any(torch.equal(b, f) for f in fits) for b in batch.body_front)
