"""Every kind of GLB the project writes passes the Khronos glTF-Validator: 0 errors, 0
warnings (and, today, no infos or hints either).

The project's own :func:`icon.avatar.export.validate_glb` and decoder share any misreading
of the spec with the writers; the reference validator does not. It is installed by
``make setup`` (``$ICON_CACHE_DIR/node``, when npm exists); without node or the package
these tests skip, saying so.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from mesh_helpers import bar

from icon.glb_check import (
    ValidatorUnavailable,
    format_messages,
    validate_with_khronos,
    validator_missing,
)

MISSING = validator_missing()
needs_validator = pytest.mark.skipif(
    MISSING is not None, reason=f"Khronos glTF-Validator unavailable: {MISSING}")


def assert_clean(path) -> dict:
    """0 errors, 0 warnings, and for these fixed inputs 0 infos and 0 hints too (each kind
    had none once the bufferView targets were set); the messages on failure."""
    report = validate_with_khronos(path)
    issues = report["issues"]
    counts = {k: issues[k] for k in ("numErrors", "numWarnings", "numInfos", "numHints")}
    assert not any(counts.values()), f"{path.name}: {counts}\n{format_messages(report)}"
    return report



# ---- icon.post.export.write_glb: the per-frame meshes ----------------------------------
@needs_validator
@pytest.mark.parametrize("colours, colour_space", [
    (None, "linear"),  # clean/ meshes: no colours
    ("rgb_float", "linear"),  # coloured/ meshes: sRGB floats, stored linear
    ("rgba_u8", "srgb"),  # RGBA uint8, stored unconverted
], ids=["plain", "coloured", "coloured-rgba-srgb"])
def test_mesh_glb_passes_the_khronos_validator(posed_body, tmp_path, colours, colour_space):
    from icon.post.export import write_glb

    v, f = posed_body
    rng = np.random.default_rng(0)
    if colours == "rgb_float":
        colours = rng.random((len(v), 3))
    elif colours == "rgba_u8":
        colours = rng.integers(0, 256, (len(v), 4), dtype=np.uint8)
    path = write_glb(tmp_path / "mesh.glb", v, f, colours, colour_space=colour_space)
    report = assert_clean(path)
    info = report["info"]
    assert (info["drawCallCount"], info["totalVertexCount"], info["totalTriangleCount"]) \
        == (1, len(v), len(f))
    assert info["maxAttributes"] == (1 if colours is None else 2)  # POSITION [, COLOR_0]


@needs_validator
def test_textured_mesh_glb_passes_the_khronos_validator(posed_body, tmp_path):
    """coloured/<frame>/textured.glb (``colour.texture``): the two-chart atlas of
    icon.post.texture, TEXCOORD_0 and a PNG baseColorTexture."""
    from icon.post.export import write_glb
    from icon.post.texture import projective_texture
    from icon.render.camera import OrthoCamera

    v, f = posed_body
    cam = OrthoCamera.fit(v, image_size=128)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (128, 128, 3), dtype=np.uint8)
    colours = rng.integers(0, 256, (len(v), 3), dtype=np.uint8)
    tex = projective_texture(v, f, colours, image, np.ones((128, 128), bool), cam)
    path = write_glb(tmp_path / "textured.glb", v[tex.vertex_map], tex.faces, uv=tex.uv,
                     texture=tex.texture)
    report = assert_clean(path)
    info = report["info"]
    assert (info["drawCallCount"], info["totalVertexCount"], info["totalTriangleCount"]) \
        == (1, len(tex.vertex_map), len(f))
    assert info["maxAttributes"] == 2  # POSITION, TEXCOORD_0 (trimesh adds no normals)


# ---- icon.avatar.export: rigged GLBs ---------------------------------------------------
@needs_validator
def test_rigged_bar_glb_passes_the_khronos_validator(tmp_path):
    """The hand-written writer's options: colours, 8 influences (two JOINTS/WEIGHTS
    sets), non-identity bind rotations."""
    from icon.avatar.export import write_rigged_glb

    v, f, w, names, parents, rest = bar()
    colours = np.linspace(0.0, 1.0, 4 * len(v)).reshape(-1, 4)
    path = write_rigged_glb(tmp_path / "bar.glb", v, f, w, names, parents, rest, colours,
                            influences=8, joint_rest_rotations=np.array([[0, 0, 0.3],
                                                                         [0.1, 0.0, 0.0]]))
    info = assert_clean(path)["info"]
    assert info["hasSkins"] and info["maxInfluences"] == 8


@needs_validator
def test_rigged_body_glb_passes_the_khronos_validator(body, tmp_path):
    from icon.avatar.export import rigged_body_glb

    shape = torch.tensor((0.3, 0.6, 0.5, 0.4, 0.6, 0.5))
    info = assert_clean(rigged_body_glb(body, shape, tmp_path / "anny.glb"))["info"]
    assert info["hasSkins"] and info["maxInfluences"] == 4


@needs_validator
def test_rigged_avatar_glb_passes_the_khronos_validator(body, tmp_path):
    """What the avatar stage writes: a (tiny, untrained) avatar's canonical mesh bound in
    its Da-pose, with vertex colours."""
    from icon.avatar.animate import canonical_mesh
    from icon.avatar.export import rigged_avatar_glb
    from icon.avatar.train import AvatarSettings, build_avatar
    from icon.body.anny_body import example_params

    torch.manual_seed(0)
    tiny = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2,
                          sdf_frequencies=2, pose_dim=4, weight_grid_voxel_m=0.05)
    avatar = build_avatar(body, example_params(body).shape, tiny)
    v, f, _ = canonical_mesh(avatar, resolution=32)
    colours = np.random.default_rng(0).random((len(v), 3))
    report = assert_clean(rigged_avatar_glb(avatar, body, v, f, tmp_path / "avatar.glb",
                                            colours))
    info = report["info"]
    assert info["hasSkins"] and (info["totalVertexCount"], info["totalTriangleCount"]) \
        == (len(v), len(f))


@needs_validator
def test_textured_avatar_glb_passes_the_khronos_validator(body, tmp_path):
    """The avatar stage's textured GLB: the canonical mesh split at its atlas's seams,
    TEXCOORD_0, an embedded PNG as the base colour texture; it reads back."""
    from icon.avatar.animate import canonical_mesh
    from icon.avatar.export import read_rigged_glb, rigged_avatar_glb, validate_glb
    from icon.avatar.train import AvatarSettings, build_avatar
    from icon.body.anny_body import example_params
    from icon.geometry.texture import uv_atlas

    torch.manual_seed(0)
    tiny = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2,
                          sdf_frequencies=2, pose_dim=4, weight_grid_voxel_m=0.05)
    avatar = build_avatar(body, example_params(body).shape, tiny)
    v, f, _ = canonical_mesh(avatar, resolution=32)
    atlas = uv_atlas(v, f, size=64)
    texture = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    path = rigged_avatar_glb(avatar, body, v, f, tmp_path / "textured.glb", atlas=atlas,
                             texture=texture)
    report = assert_clean(path)
    info = report["info"]
    assert (info["totalVertexCount"], info["totalTriangleCount"]) == (len(atlas.uv), len(f))
    assert info["maxAttributes"] == 4  # POSITION, JOINTS_0, WEIGHTS_0, TEXCOORD_0
    validate_glb(path)
    back = read_rigged_glb(path)
    assert np.array_equal(back["texture"], texture) and back["colours"] is None
    assert np.array_equal(back["uvs"], atlas.uv.astype(np.float64))
    assert np.array_equal(back["faces"], atlas.faces)
    # the split vertices are the mesh's, in the glTF frame
    from icon.render.camera import GLTF_FROM_BODY

    assert np.allclose(back["vertices"] @ GLTF_FROM_BODY, v[atlas.vertex_map], atol=1e-6)


@needs_validator
def test_animated_avatar_glb_passes_the_khronos_validator(body, tmp_path):
    """What `icon animate` writes: the avatar's rigged, coloured mesh with a motion as a
    glTF animation (LINEAR rotation channels of the driven joints, the root's translation)."""
    from icon.avatar.animate import canonical_mesh
    from icon.avatar.export import gltf_animation_from_body_params, rigged_avatar_glb
    from icon.avatar.motion import builtin_motion
    from icon.avatar.train import AvatarSettings, build_avatar
    from icon.body.anny_body import example_params

    torch.manual_seed(0)
    tiny = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2,
                          sdf_frequencies=2, pose_dim=4, weight_grid_voxel_m=0.05)
    avatar = build_avatar(body, example_params(body).shape, tiny)
    v, f, _ = canonical_mesh(avatar, resolution=32)
    motion = builtin_motion(body, avatar.body_shape[0], keys=3, frames_per_key=3)
    animation = gltf_animation_from_body_params(body, motion, fps=12.0)
    report = assert_clean(rigged_avatar_glb(avatar, body, v, f, tmp_path / "motion.glb",
                                            np.random.default_rng(0).random((len(v), 3)),
                                            animation=animation))
    info = report["info"]
    assert info["hasSkins"] and info["animationCount"] == 1
    print(f"\nanimated avatar GLB: {format_messages(report) or 'no messages'}; "
          f"{len(animation.rotations)} rotation + {len(animation.translations)} translation "
          f"channels, {animation.frames} keyframes")


# ---- the helper itself ------------------------------------------------------------------
@needs_validator
def test_the_validator_finds_a_broken_file(tmp_path):
    """Not vacuous: a POSITION accessor whose min/max do not match its data is an error."""
    from icon.avatar.export import _glb_bytes, _parse_glb, write_rigged_glb

    path = write_rigged_glb(tmp_path / "bar.glb", *bar())
    header, binary = _parse_glb(path.read_bytes())
    position = header["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    header["accessors"][position]["max"] = [9.0, 9.0, 9.0]
    bad = tmp_path / "bad.glb"
    bad.write_bytes(_glb_bytes(header, binary))
    report = validate_with_khronos(bad)
    assert report["issues"]["numErrors"] > 0
    assert "ACCESSOR_MAX_MISMATCH" in {m["code"] for m in report["issues"]["messages"]}


def test_a_missing_package_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("ICON_CACHE_DIR", str(tmp_path))
    (tmp_path / "x.glb").write_bytes(b"")
    with pytest.raises(ValidatorUnavailable, match="gltf-validator|node"):
        validate_with_khronos(tmp_path / "x.glb")
