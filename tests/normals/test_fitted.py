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
        assert not maps["vertices"][i].any()


def test_the_fitted_body_is_kept_in_the_sample_frame_beside_the_true_body(body, shard, fitted):
    """The stored vertices, seen by the sample's own camera, give the stored maps, and lie
    near the true body (same frame; centroids agree in depth)."""
    import torch

    from icon.body import BodyParams
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster
    from icon.synth.shards import Shard

    maps, _ = fitted
    s = Shard(shard)
    faces = body.faces.numpy()
    for i in np.nonzero(maps["ok"])[0]:
        meta = s.sample(int(i))["meta"]
        camera = OrthoCamera.from_dict(meta["camera"])
        v = maps["vertices"][i]
        front = RayCaster(v, faces, size=camera.image_size).render("front", camera)
        np.testing.assert_allclose(front.normal_rgb().astype(float),
                                   maps["normal_front"][i].astype(float), atol=2)
        params = BodyParams.from_numpy({k: np.asarray(x) for k, x in s.manifest["subjects"][
            meta["subject"]]["body_params"].items()}, dtype=body.dtype)
        with torch.no_grad():
            true = body(params).vertices[0].numpy()
        axis = camera.rotation[2]
        assert abs(axis @ (v.mean(0) - true.mean(0))) < 1e-4
        assert np.median(np.linalg.norm(v - true, axis=1)) < 0.12  # a fit, not a copy


def test_into_sample_frame_undoes_a_change_of_camera() -> None:
    """A body moved by a similarity and seen by the camera that moves with it comes back."""
    from icon.metrics.align import SimilarityTransform
    from icon.normals.fitted import into_sample_frame
    from icon.render.camera import OrthoCamera

    rng = np.random.default_rng(0)
    true = rng.normal(size=(50, 3)) * 0.3
    c, s = np.cos(0.7), np.sin(0.7)
    yaw = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    sample = OrthoCamera(rotation=np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]) @ yaw,
                         scale=1.1, translation=np.array([0.1, -0.2, 0.3]), image_size=64)
    move = SimilarityTransform(1.3, yaw.T, np.array([0.5, -1.0, 2.0]))
    fitted = move.apply(true)
    # the fit's camera sees the moved body where the sample's camera sees the true one
    inv = np.linalg.inv(move.rotation)
    fit = OrthoCamera(rotation=sample.rotation @ inv, scale=sample.scale / move.scale,
                      translation=sample.translation - sample.scale * sample.rotation @ inv
                      @ move.translation / move.scale, image_size=64)
    np.testing.assert_allclose(fit.to_ndc(fitted)[:, :2], sample.to_ndc(true)[:, :2],
                               atol=1e-9)
    back = into_sample_frame(fitted, fit, sample, true)
    np.testing.assert_allclose(back, true, atol=1e-9)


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


def test_the_implicit_function_trains_on_fitted_bodies_with_true_labels(body, shard, fitted):
    """``fitted_fraction`` 1: every fitted view's distance channel is the fitted body's;
    labels, and views whose fit failed, are unchanged; 0 reproduces the ground truth."""
    from icon.geometry.query import MeshQuery
    from icon.implicit.features import SDF_SCALE
    from icon.implicit.train import shard_features
    from icon.synth.shards import Shard

    maps, path = fitted
    kw = {"body": body, "silhouette": True, "seed": 0}
    x_gt, y_gt = shard_features([shard], **kw)
    x0, y0 = shard_features([shard], fitted_paths=[path], fitted_fraction=0.0, **kw)
    np.testing.assert_array_equal(x0, x_gt)
    x_fit, y_fit = shard_features([shard], fitted_paths=[path], fitted_fraction=1.0, **kw)
    np.testing.assert_array_equal(y_fit, y_gt)
    s = Shard(shard)
    points = s.subject(0)["occ_points"]
    n = len(points)
    faces = body.faces.numpy()
    for i, ok in enumerate(maps["ok"]):
        rows = slice(i * n, (i + 1) * n)  # one subject: views in order, no domain points
        if ok:
            sdf = MeshQuery(maps["vertices"][i].astype(np.float64), faces).closest(
                points, sign=True).signed_distance * SDF_SCALE
            np.testing.assert_allclose(x_fit[rows, 0], sdf, atol=1e-5)
            assert not np.allclose(x_fit[rows, 0], x_gt[rows, 0], atol=1e-3)
        else:
            np.testing.assert_array_equal(x_fit[rows], x_gt[rows])
    with pytest.raises(ValueError, match="one fitted-bodies file per shard"):
        shard_features([shard], fitted_fraction=0.5, **kw)
