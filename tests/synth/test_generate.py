"""Synthetic samples: reproducible bytes, conventions, contents, manifests, sheets."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import trimesh

from icon.render.camera import OrthoCamera, decode_normals
from icon.synth.generate import SynthSettings, generate_shard
from icon.synth.shards import Shard, write_split_manifest

TINY = SynthSettings(size=96, views=2, resolution=64, occ_near=2000, occ_uniform=500)


@pytest.fixture(scope="module")
def shard_path(body, tmp_path_factory):
    path = tmp_path_factory.mktemp("synth") / "shard_0000.zip"
    return generate_shard(path, split="train", shard=0, subjects_per_shard=1, seed=5,
                          settings=TINY, body=body)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_same_bytes(body, shard_path, tmp_path):
    again = generate_shard(tmp_path / "again.zip", split="train", shard=0, subjects_per_shard=1,
                           seed=5, settings=TINY, body=body)
    assert _sha(again) == _sha(shard_path)
    other = generate_shard(tmp_path / "other.zip", split="train", shard=0, subjects_per_shard=1,
                           seed=6, settings=TINY, body=body)
    assert _sha(other) != _sha(shard_path)


def test_contents(shard_path):
    shard = Shard(shard_path)
    assert len(shard) == TINY.views
    assert shard.manifest["settings"]["resolution"] == TINY.resolution
    sub = shard.subject(0)
    mesh = trimesh.Trimesh(sub["mesh_vertices"], sub["mesh_faces"], process=False)
    assert mesh.is_watertight and mesh.volume > 0.02  # m^3: a person
    n = TINY.occ_near + TINY.occ_uniform
    assert sub["occ_points"].shape == (n, 3) and sub["occ_inside"].shape == (n,)
    near = sub["occ_inside"][: TINY.occ_near // 2]  # small sigma: about half inside
    assert 0.25 < near.mean() < 0.75
    assert sub["occ_inside"][TINY.occ_near:].mean() < 0.3  # uniform in the box: mostly out
    meta = shard.manifest["subjects"][0]
    assert meta["garments"] and meta["pose_family"]
    for i in range(len(shard)):
        s = shard.sample(i)
        for key in ("rgb", "normal_front", "normal_back", "body_normal_front", "body_normal_back"):
            assert s[key].shape == (TINY.size, TINY.size, 3) and s[key].dtype == np.uint8
        _, m_front = decode_normals(s["normal_front"])
        _, m_back = decode_normals(s["normal_back"])
        np.testing.assert_array_equal(m_front, s["mask"])
        np.testing.assert_array_equal(m_back, s["mask"])
        _, m_body = decode_normals(s["body_normal_front"])
        # the body is inside its clothes (bare skin is meshed within a voxel of the body,
        # which at this test's 64^3 grid can leave the body a pixel outside)
        assert (m_body & ~s["mask"]).mean() < 0.01


def test_person_is_framed_like_the_segmentation_crop(shard_path):
    s = Shard(shard_path).sample(0)
    rows, cols = np.nonzero(s["mask"])
    side = max(rows.max() - rows.min() + 1, cols.max() - cols.min() + 1)
    expected = TINY.size / (1 + 2 * TINY.crop_margin)
    assert abs(side - expected) <= 3
    assert abs((rows.min() + rows.max()) / 2 - TINY.size / 2) <= 2
    assert abs((cols.min() + cols.max()) / 2 - TINY.size / 2) <= 2


def test_normal_map_colours_match_the_mesh(shard_path):
    """Decoded normal-map colours = the mesh's own normals in the sample's camera frame."""
    import torch

    from icon.geometry.mesh import face_normals
    from icon.render.raycast import RayCaster

    shard = Shard(shard_path)
    sub = shard.subject(0)
    s = shard.sample(1)
    camera = OrthoCamera.from_dict(s["meta"]["camera"])
    v, f = sub["mesh_vertices"], sub["mesh_faces"].astype(np.int64)
    fn = face_normals(torch.from_numpy(v.astype(np.float64)), torch.from_numpy(f)).numpy()
    caster = RayCaster(v, f, size=TINY.size)
    for key, side in (("normal_front", "front"), ("normal_back", "back")):
        maps = caster.render(side, camera)
        decoded, mask = decode_normals(s[key])
        expected = camera.rotate_normals(fn[maps.face_id[mask]])
        cos = (decoded[mask] * expected).sum(-1)
        assert np.median(cos) > 0.97, key  # smooth vs flat shading, 8-bit quantisation
    front, _ = decode_normals(s["normal_front"])
    back, _ = decode_normals(s["normal_back"])
    assert (front[s["mask"]][:, 2] > 0).mean() > 0.9 and (back[s["mask"]][:, 2] < 0).mean() > 0.9


def test_split_manifest_and_sheet(shard_path, tmp_path):
    from icon.io import read_image
    from icon.stages.preview import shard_contact_sheet

    manifest = write_split_manifest([shard_path], tmp_path / "manifest.json")
    assert manifest["samples"] == TINY.views and manifest["subjects"] == 1
    assert manifest["shards"][0]["sha256"] == _sha(shard_path)
    sheet = read_image(shard_contact_sheet(shard_path, tmp_path / "sheet.png"))
    assert sheet.shape[0] > 0 and sheet.shape[1] == 6 * 160


def test_corrupt_shard_is_a_clear_error(tmp_path):
    bad = tmp_path / "shard_0001.zip"
    bad.write_bytes(b"nope")
    with pytest.raises(ValueError, match="not a readable dataset shard"):
        Shard(bad)


def test_subject_views_are_the_shard_samples(body, shard_path):
    """subject_views renders what the shard holds for the same subject and streams."""
    from icon.synth.generate import subject_views

    views = subject_views(body, "train", 0, seed=5, settings=TINY)
    assert len(views) == TINY.views
    shard = Shard(shard_path)
    for view, k in zip(views, range(len(shard)), strict=True):
        sample = shard.sample(k)
        assert np.array_equal(view.rgb, sample["rgb"])
        assert view.mask.dtype == bool and np.array_equal(view.mask, sample["mask"])
        assert view.camera.as_dict() == OrthoCamera.from_dict(sample["meta"]["camera"]).as_dict()
    assert views[0].subject.params.shape.shape == (1, body.num_shape)
