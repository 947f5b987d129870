"""Stage avatar: coloured per-frame meshes + refined bodies -> a rigged, coloured, animated
avatar (icon.stages.avatar), on tiny settings."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from icon.io import read_image, read_json, write_json
from icon.post.export import write_ply
from icon.stages import avatar as stage

TINY = {"resolution": 40, "texture_size": 0, "motion": {"keys": 2, "frames_per_key": 2},
        "train": {"points_per_frame": 256, "skin_steps": 2, "skin_points_per_step": 64,
                  "skin_width": 16, "skin_depth": 1, "shape_steps": 2,
                  "shape_points_per_step": 64, "sdf_width": 16, "sdf_depth": 2, "pose_dim": 4,
                  "weight_grid_voxel_m": 0.08, "log_every": 1, "checkpoint_every": 1}}


@pytest.fixture(scope="module")
def frames(body, tmp_path_factory):
    """Two frames as the colour and refine stages leave them: the naked body in two poses
    (two slightly different refined shapes), red, with a front camera each."""
    from icon.body.anny_body import example_params
    from icon.render.camera import OrthoCamera

    root = tmp_path_factory.mktemp("avatar_in")
    meshes, bodies = [], []
    for k, params in enumerate((body.default_params(1), example_params(body))):
        params.shape = params.shape + 0.02 * k
        with torch.no_grad():
            v = body(params).vertices[0].double().numpy()
        camera = OrthoCamera.fit(v, image_size=512, margin=0.1)
        frame = f"{k:06d}"
        (root / "coloured" / frame).mkdir(parents=True)
        (root / "refine" / frame).mkdir(parents=True)
        colours = np.tile(np.array([[210, 40, 30]], np.uint8), (len(v), 1))
        write_ply(root / "coloured" / frame / "mesh.ply", v, body.faces.numpy(), colours)
        record = {key: value[0].tolist() for key, value in params.as_numpy().items()}
        record.update(camera_rotation=camera.rotation.tolist(), camera_scale=camera.scale,
                      camera_translation=camera.translation.tolist(), image_size=512)
        write_json(root / "refine" / frame / "refined_body.json", record)
        meshes.append(root / "coloured" / frame / "mesh.ply")
        bodies.append(root / "refine" / frame / "refined_body.json")
    return meshes, bodies


@pytest.fixture(scope="module")
def crops(frames):
    """The frames' RGBA crops as the segment stage leaves them: the frames' red, the whole
    crop the person (``segment/{frame}.png`` beside ``coloured/``)."""
    from icon.io import write_image

    paths = []
    for mesh in frames[0]:
        path = mesh.parent.parent.parent / "segment" / f"{mesh.parent.name}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_image(path, np.broadcast_to(np.array([210, 40, 30, 255], np.uint8),
                                          (512, 512, 4)).copy())
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def built(frames, tmp_path_factory):
    out = tmp_path_factory.mktemp("avatar_out")
    record = stage.build_avatar(*frames, out / "avatar", out / "train", TINY)
    return out, record


def test_writes_every_output_and_a_record(built, frames):
    out, record = built
    for name in stage.AVATAR_FILES:
        assert (out / "avatar" / name).is_file(), name
    written = read_json(out / "avatar" / stage.AVATAR_RECORD)
    assert {k: written[k] for k in ("frames", "seconds", "motion")} == \
        {k: record[k] for k in ("frames", "seconds", "motion")}
    assert record["frames"] == ["000000", "000001"]
    assert record["masks"] is False  # no crops given: the meshes alone
    assert record["motion"]["frames"] == 4 and record["motion"]["family"] == "dance"
    # one shape for the avatar: the mean of the frames' refined shapes
    shapes = [np.asarray(read_json(p)["shape"]) for p in frames[1]]
    assert np.allclose(record["shape"], np.mean(shapes, axis=0), atol=1e-6)
    # each front camera saw its front: under half of the vertices (a vertex counts as
    # seen when a pixel ray hits one of its faces; the small faces of hands and face are
    # often missed at 512^2)
    assert all(0.2 < v < 0.6 for v in record["visible_fraction"]), record["visible_fraction"]
    assert (out / "train" / "checkpoint.pt").is_file()


def test_glb_reads_back_coloured_and_poses(built, body):
    from icon.avatar.animate import load_avatar
    from icon.avatar.export import (
        gltf_pose_from_body_params,
        pose_glb_skin,
        read_rigged_glb,
        validate_glb,
    )
    from icon.body.anny_body import example_params

    out, record = built
    path = out / "avatar" / stage.AVATAR_GLB
    validate_glb(path)
    data = read_rigged_glb(path)
    assert len(data["vertices"]) == record["canonical_vertices"]
    assert np.abs(data["colours"][:, :3] * 255 - (210, 40, 30)).max() < 2  # the frames' red
    avatar = load_avatar(out / "avatar" / stage.AVATAR_PT)
    params = example_params(body)
    params.shape = avatar.body_shape.to(body.dtype)
    posed = pose_glb_skin(data, *gltf_pose_from_body_params(body, params))
    with torch.no_grad():
        naked = body(params).vertices[0].numpy()
    from icon.metrics.surface import surface_metrics
    from icon.render.camera import GLTF_FROM_BODY

    m = surface_metrics((naked, body.faces.numpy()), (posed @ GLTF_FROM_BODY, data["faces"]),
                        n=4000)
    assert m.chamfer_cm < 3.0  # the posed file is the posed body (40^3 grid: ~5 cm voxels)
    gif = read_image(out / "avatar" / stage.MOTION_GIF)
    assert gif.ndim == 3


def test_bad_inputs_are_clear_errors(frames, crops, tmp_path):
    meshes, bodies = frames
    assert not TINY.get("texture_size")  # untextured: the crops give the masks alone
    with pytest.raises(stage.AvatarInputError, match="but 1 crops: one crop"):
        stage.build_avatar(meshes, bodies, tmp_path / "a", tmp_path / "t", TINY,
                           crop_paths=crops[:1])
    with pytest.raises(stage.AvatarInputError, match="at least 2"):
        stage.build_avatar(meshes[:1], bodies[:1], tmp_path / "a", tmp_path / "t", TINY)
    with pytest.raises(stage.AvatarInputError, match="one of each per frame"):
        stage.build_avatar(meshes, bodies[:1], tmp_path / "a", tmp_path / "t", TINY)
    plain = tmp_path / "plain.ply"
    import trimesh

    trimesh.Trimesh(np.eye(3), [[0, 1, 2]], process=False).export(plain)
    with pytest.raises(stage.AvatarInputError, match="no vertex colours"):
        stage.build_avatar([plain, meshes[1]], bodies, tmp_path / "a", tmp_path / "t", TINY)
    with pytest.raises(ValueError, match="unknown avatar.train settings"):
        stage.build_avatar(meshes, bodies, tmp_path / "a", tmp_path / "t",
                           {**TINY, "train": {"steps": 3}})
    assert not (tmp_path / "a").exists()  # nothing half-written


def test_changed_settings_retrain_afresh(built, frames, tmp_path):
    """A stale checkpoint (other settings) in the training folder is not an error for the
    stage: it trains anew."""
    out, _ = built
    import shutil

    train = tmp_path / "train"
    shutil.copytree(out / "train", train)
    changed = {**TINY, "train": {**TINY["train"], "shape_steps": 3}}
    record = stage.build_avatar(*frames, tmp_path / "avatar", train, changed)
    assert record["train_settings"]["shape_steps"] == 3


def test_same_inputs_give_the_same_files(built, frames, tmp_path):
    """Run after run, the same bytes (the record, which holds timings, aside)."""
    out, _ = built
    stage.build_avatar(*frames, tmp_path / "avatar", tmp_path / "train", TINY)
    for name in stage.AVATAR_FILES:
        if name != stage.AVATAR_RECORD:
            assert (tmp_path / "avatar" / name).read_bytes() == \
                (out / "avatar" / name).read_bytes(), name


def test_even_subset():
    assert stage.even_subset(5, None) == [0, 1, 2, 3, 4]
    assert stage.even_subset(10, 3) == [0, 4, 9] or stage.even_subset(10, 3) == [0, 5, 9]
    assert stage.even_subset(2, 5) == [0, 1]


def test_a_textured_avatar_writes_its_texture(frames, crops, tmp_path):
    """texture_size > 0: an atlas, a texture baked from the crops (the frames' red) in the
    GLB (no vertex colours there: glTF would multiply them in) and in canonical.obj (+ .mtl,
    .png, with the vertex colours kept); run after run, the same bytes."""
    from icon.avatar.export import read_rigged_glb, validate_glb

    textured = {**TINY, "texture_size": 64}
    record = stage.build_avatar(*frames, tmp_path / "a", tmp_path / "t", textured,
                                crop_paths=crops)
    for name in stage.AVATAR_FILES + stage.TEXTURE_FILES:
        assert (tmp_path / "a" / name).is_file(), name
    assert record["masks"] is True  # the crops' masks went into the training too
    tex = record["texture"]
    assert tex["size"] == 64 and tex["atlas_vertices"] > record["canonical_vertices"]
    assert 0.3 < tex["seen_fraction"] < 1.0 and 0.2 < tex["covered_fraction"] < 1.0
    validate_glb(tmp_path / "a" / stage.AVATAR_GLB)
    data = read_rigged_glb(tmp_path / "a" / stage.AVATAR_GLB)
    assert data["colours"] is None and len(data["uvs"]) == tex["atlas_vertices"]
    assert data["texture"].shape == (64, 64, 3)
    assert np.abs(data["texture"].astype(int) - (210, 40, 30)).max() <= 2
    assert np.array_equal(read_image(tmp_path / "a" / "canonical.png"), data["texture"])
    obj = (tmp_path / "a" / stage.CANONICAL_OBJ).read_text()
    assert "mtllib canonical.mtl" in obj and obj.count("\nvt ") == tex["atlas_vertices"]
    stage.build_avatar(*frames, tmp_path / "b", tmp_path / "t", textured, crop_paths=crops)
    for name in (stage.AVATAR_GLB, *stage.TEXTURE_FILES):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    with pytest.raises(stage.AvatarInputError, match="one crop per frame"):
        stage.build_avatar(*frames, tmp_path / "c", tmp_path / "t", textured)
