"""The landmark lifter: features, mirroring, learning a known depth error, checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from icon.hps import lifter as lf
from icon.hps import lifter_train as lt
from icon.hps.fit import FitSettings, Observation, fit_frames


def _fake_landmarks(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Random plausible landmark sets: 2D = the truth seen from the front (pixels), and a
    'MediaPipe' world whose depth is the truth's halved plus noise (a systematic error)."""
    rng = np.random.default_rng(seed)
    truth = rng.normal(scale=0.3, size=(n, lf.NUM, 3))
    truth -= lf.hip_mid(truth)[:, None]
    size = 256
    px = np.stack([truth[..., 0], truth[..., 1]], -1) * 200 + size / 2
    world = truth.copy()
    world[..., 2] = 0.5 * truth[..., 2] + rng.normal(scale=0.01, size=truth[..., 2].shape)
    return {"keypoints_px": px, "visibility": rng.uniform(0.5, 1, (n, lf.NUM)),
            "world": world, "truth": truth, "size": np.full(n, size)}


def test_features_are_scale_and_translation_free_in_2d():
    d = _fake_landmarks(3)
    a = lf.features(d["keypoints_px"], d["visibility"], d["world"], 256)
    b = lf.features(d["keypoints_px"] * 1.7 + 40.0, d["visibility"], d["world"] + 0.3, 256)
    assert a.shape == (3, lf.NUM * lf.PER_LANDMARK) and a.dtype == np.float32
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_mirror_truth_swaps_sides_and_is_an_involution():
    p = np.random.default_rng(1).normal(size=(2, lf.NUM, 3))
    m = lt.mirror_truth(p)
    left, right = lf.INDEX["left_wrist"], lf.INDEX["right_wrist"]
    np.testing.assert_allclose(m[:, left], p[:, right] * [-1, 1, 1])
    np.testing.assert_allclose(lt.mirror_truth(m), p)


def test_untrained_lifter_returns_the_centred_world_landmarks():
    d = _fake_landmarks(4)
    out = lf.lift(lf.LandmarkLifter(width=32, blocks=1).eval(), d["keypoints_px"],
                  d["visibility"], d["world"], 256)
    np.testing.assert_allclose(out, d["world"] - lf.hip_mid(d["world"])[:, None], atol=1e-6)


@pytest.mark.slow
def test_training_learns_a_systematic_depth_error(tmp_path):
    train, val = _fake_landmarks(2048, seed=0), _fake_landmarks(256, seed=1)
    settings = lt.TrainSettings(steps=600, batch_size=128, width=128, blocks=1, dropout=0.0,
                                eval_every=300, lr=2e-3)
    net, history = lt.train_lifter(train, val, settings)
    before, after = history["mediapipe"], lt.evaluate(net, val)
    assert after["depth_mm"] < 0.5 * before["depth_mm"], (before, after)
    assert after["mpjpe_mm"] < before["mpjpe_mm"]
    path = tmp_path / "lifter.pt"
    lt.save_lifter(net, path, history)
    again = lf.load_lifter(path)
    x = torch.from_numpy(lf.features(val["keypoints_px"], val["visibility"], val["world"], 256))
    with torch.no_grad():
        torch.testing.assert_close(again(x), net(x))


def test_load_lifter_names_a_bad_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no lifter checkpoint"):
        lf.load_lifter(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"weights": {}}, bad)
    with pytest.raises(ValueError, match="not a lifter checkpoint"):
        lf.load_lifter(bad)


def test_packaged_lifter_loads_and_keeps_observations_it_cannot_lift():
    net = lf.lifter_of("packaged")
    assert net is lf.lifter_of(str(lf.PACKAGED))  # loaded once
    assert lf.lifter_of(None) is None
    d = _fake_landmarks(1)
    with_world = Observation(d["keypoints_px"][0], d["visibility"][0], d["world"][0],
                             np.ones((256, 256), bool), 256)
    without = dataclasses.replace(with_world, world=None)
    (lifted, kept), sources = lf.lift_observations(net, [with_world, without])
    assert kept.world is None and sources[1] == lf.NONE
    assert lifted.world.shape == (lf.NUM, 3) and np.isfinite(lifted.world).all()
    if sources[0] == lf.LIFTED:
        assert not np.allclose(lifted.world, with_world.world)  # a trained net corrects
    np.testing.assert_array_equal(with_world.world, d["world"][0])  # the input unchanged


def test_3d_landmarks_that_contradict_the_image_are_not_used():
    d = _fake_landmarks(1, seed=3)
    agreeing = Observation(d["keypoints_px"][0], np.ones(lf.NUM), d["world"][0],
                           np.ones((256, 256), bool), 256)
    assert lf.image_agreement(agreeing.keypoints_px, agreeing.visibility,
                              agreeing.world) > 0.99
    upside_down = dataclasses.replace(
        agreeing, keypoints_px=agreeing.keypoints_px * [1.0, -1.0] + [0.0, 256.0])
    assert lf.image_agreement(upside_down.keypoints_px, upside_down.visibility,
                              upside_down.world) < lf.MIN_AGREEMENT
    out, sources = lf.lift_observations(None, [agreeing, upside_down])
    assert sources == [lf.MEDIAPIPE, lf.NONE]
    assert out[0].world is agreeing.world and out[1].world is None


def test_fit_uses_the_configured_lifter(body, monkeypatch):
    seen = []

    def spy(net, observations):
        seen.append(net)
        return observations, [lf.MEDIAPIPE] * len(observations)

    monkeypatch.setattr("icon.hps.fit.lift_observations", spy)
    d = _fake_landmarks(1)
    obs = Observation(d["keypoints_px"][0], np.ones(lf.NUM), d["world"][0],
                      np.ones((64, 64), bool), 64)
    for setting in ("packaged", None):
        (res,) = fit_frames(body, [obs], video=False,
                            settings=FitSettings(iterations=2, silhouette_size=32,
                                                 lifter=setting))
        assert res.losses["landmarks_3d"] == lf.MEDIAPIPE
    assert isinstance(seen[0], lf.LandmarkLifter) and seen[1] is None


def test_split_by_family_parts_samples_by_their_subjects_pose_family():
    from icon.synth.poses import split_family

    data = {"subject": np.arange(40), "size": np.full(40, 256)}
    rest, held = lt.split_by_family(data, "train", ["lunge"])
    assert len(rest["subject"]) + len(held["subject"]) == 40 and len(held["subject"]) > 0
    assert all(split_family("train", int(i)) == "lunge" for i in held["subject"])
    assert all(split_family("train", int(i)) != "lunge" for i in rest["subject"])
    with pytest.raises(ValueError, match="do not occur in split 'train'"):
        lt.split_by_family(data, "train", ["kick"])  # a test-nfp family
