"""A trained avatar as a rigged GLB bound in its canonical pose; motions; canonical colours."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from icon.avatar.animate import canonical_mesh, skin_vertices
from icon.avatar.export import (
    body_node_rotations,
    gltf_pose_from_body_params,
    pose_glb_skin,
    read_rigged_glb,
    rigged_avatar_glb,
    validate_glb,
    write_rigged_glb,
)
from icon.avatar.train import AvatarSettings, build_avatar
from icon.body.model import BodyParams
from icon.render.camera import GLTF_FROM_BODY

#: the plane (body frame, metres) that splits the test body into front (y below) and back
CENTRE_Y = -0.03
TINY = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2, sdf_frequencies=2,
                      pose_dim=4, weight_grid_voxel_m=0.05)


@pytest.fixture(scope="module")
def avatar(body):
    """An avatar whose forward weights are NOT the body's (a perturbed residual field), so
    that the file must carry the learned weights to pose right."""
    from icon.body.anny_body import example_params

    torch.manual_seed(0)
    a = build_avatar(body, example_params(body).shape, TINY)
    with torch.no_grad():
        last = a.skinning.fwd.net[-1]
        last.weight.normal_(std=0.5)
    return a


@pytest.fixture(scope="module")
def canonical(avatar):
    v, f, _ = canonical_mesh(avatar, resolution=64)
    return v, f


def _posed_params(body, avatar):
    from icon.body.anny_body import example_params

    return dataclasses.replace(example_params(body), shape=avatar.body_shape.to(body.dtype))


def _glb_error_mm(body, avatar, canonical, data) -> np.ndarray:
    params = _posed_params(body, avatar)
    rotations, translations = gltf_pose_from_body_params(body, params)
    glb = pose_glb_skin(data, rotations, translations)
    ours = skin_vertices(avatar, canonical[0], avatar.transforms(body, params)) @ GLTF_FROM_BODY.T
    assert np.linalg.norm(ours - canonical[0] @ GLTF_FROM_BODY.T, axis=1).max() > 0.3  # moved
    return np.linalg.norm(glb - ours, axis=1) * 1e3


def test_all_influences_pose_exactly_as_the_avatar(body, avatar, canonical, tmp_path):
    """Bound in the canonical pose, the glTF skin is the avatar's own forward skinning."""
    w, _ = avatar.skinning.forward_weights(torch.as_tensor(canonical[0])[None])
    prior = avatar.skinning.grid(torch.as_tensor(canonical[0])[None])
    assert (w - prior).abs().max() > 0.05  # the learned weights differ from the body's
    path = rigged_avatar_glb(avatar, body, *canonical, tmp_path / "all.glb", influences=104)
    validate_glb(path)
    data = read_rigged_glb(path)
    # at rest (stored node rotations = the canonical pose) the file shows the canonical mesh
    rest = pose_glb_skin(data)
    assert np.abs(rest - canonical[0] @ GLTF_FROM_BODY.T).max() < 1e-5
    assert np.abs(data["vertices"] - canonical[0] @ GLTF_FROM_BODY.T).max() < 1e-6
    # the rotations stored are the canonical pose's
    stored = data["rotations"]
    expected = body_node_rotations(body, avatar.canonical_pose.numpy())
    moved = np.linalg.norm(expected, axis=1) > 0
    assert moved.sum() >= 4 and np.allclose(np.linalg.norm(stored[moved, :3], axis=1),
                                           np.sin(np.linalg.norm(expected[moved], axis=1) / 2),
                                           atol=1e-6)
    err = _glb_error_mm(body, avatar, canonical, data)
    assert err.max() < 0.05


def test_four_influences_stay_close(body, avatar, canonical, tmp_path):
    path = rigged_avatar_glb(avatar, body, *canonical, tmp_path / "four.glb")
    validate_glb(path)
    data = read_rigged_glb(path)
    assert data["joints"].shape == (len(canonical[0]), 4)
    err = _glb_error_mm(body, avatar, canonical, data)
    print(f"\navatar GLB, 4 influences: mean {err.mean():.2f} mm, max {err.max():.1f} mm")
    assert err.mean() < 5.0 and np.percentile(err, 99) < 30.0


def test_colours_and_bad_rest_rotations(body, avatar, canonical, tmp_path):
    colours = np.tile(np.array([[200, 30, 40]], np.uint8), (len(canonical[0]), 1))
    data = read_rigged_glb(rigged_avatar_glb(avatar, body, *canonical, tmp_path / "c.glb",
                                             colours))
    assert np.abs(data["colours"][:, :3] * 255 - colours).max() < 0.6
    v = np.zeros((3, 3))
    v[1, 0] = v[2, 1] = 1.0
    with pytest.raises(ValueError, match="joint_rest_rotations"):
        write_rigged_glb(tmp_path / "bad.glb", v, np.array([[0, 1, 2]]), np.ones((3, 1)),
                         ["root"], [-1], np.zeros((1, 3)), joint_rest_rotations=np.zeros((2, 3)))


# ---------------------------------------------------------------- motions
def test_interpolation_ends_and_midpoint():
    from scipy.spatial.transform import Rotation

    from icon.avatar.motion import interpolate_rotvecs

    a = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]])
    b = np.array([[0.0, 0.0, 1.0], [-0.5, 0.4, 0.2]])
    assert np.allclose(interpolate_rotvecs(a, b, 0.0), a)
    assert np.allclose(interpolate_rotvecs(a, b, 1.0), b)
    mid = interpolate_rotvecs(a, b, 0.5)
    assert np.allclose(mid[0], [0, 0, 0.5])  # same axis: half the angle
    # the midpoint is equally far (geodesically) from both ends
    ra, rb, rm = (Rotation.from_rotvec(x[1]) for x in (a, b, mid))
    assert np.isclose((ra.inv() * rm).magnitude(), (rm.inv() * rb).magnitude())


def test_builtin_motion_loops_through_its_keys(body):
    from icon.avatar.motion import builtin_motion, motion_keys

    shape = body.default_shape
    motion = builtin_motion(body, shape, keys=3, frames_per_key=4, seed=1)
    assert motion.batch_size == 12 and motion.body_pose.shape == (12, body.num_joints, 3)
    keys = motion_keys(body, shape, keys=3, seed=1)
    for k, key in enumerate(keys):  # frame 4k is key k exactly
        assert np.allclose(motion.body_pose[4 * k].numpy(), key.body_pose, atol=1e-5)
        assert key.family == "dance"
    again = builtin_motion(body, shape, keys=3, frames_per_key=4, seed=1)
    assert torch.equal(motion.body_pose, again.body_pose)  # deterministic
    other = builtin_motion(body, shape, keys=3, frames_per_key=4, seed=2)
    assert not torch.equal(motion.body_pose, other.body_pose)
    with pytest.raises(ValueError, match="at least 2"):
        builtin_motion(body, shape, keys=1)


def test_animated_glb_keyframes_are_the_posed_avatar(body, tmp_path):
    """Without pose conditioning (pose_dim 0) pose_avatar meshes the same canonical surface
    in every pose, so the GLB (bound in the canonical pose, every influence kept), skinned
    from the animation it reads back, must be pose_avatar's mesh at each keyframe."""
    from icon.avatar.animate import pose_avatar
    from icon.avatar.export import gltf_animation_from_body_params
    from icon.avatar.motion import builtin_motion
    from icon.body.anny_body import example_params

    torch.manual_seed(1)
    avatar = build_avatar(body, example_params(body).shape, dataclasses.replace(TINY, pose_dim=0))
    with torch.no_grad():
        avatar.skinning.fwd.net[-1].weight.normal_(std=0.5)  # weights unlike the body's
    motion = builtin_motion(body, avatar.body_shape[0], keys=2, frames_per_key=2)
    motion.transl = motion.transl + torch.tensor([0.3, -0.1, 0.05], dtype=motion.transl.dtype)
    verts, faces, _ = canonical_mesh(avatar, resolution=48)
    path = rigged_avatar_glb(avatar, body, verts, faces, tmp_path / "motion.glb", influences=104,
                             animation=gltf_animation_from_body_params(body, motion, fps=8.0))
    validate_glb(path)
    data = read_rigged_glb(path)
    assert data["animation"].frames == 4
    for k in (0, 3):
        frame = BodyParams(*(x[k:k + 1] for x in dataclasses.astuple(motion)))
        posed = pose_avatar(avatar, body, frame, resolution=48)
        assert np.array_equal(posed.canonical_vertices, verts)
        glb = pose_glb_skin(data, *data["animation"].frame(k))
        error = np.abs(glb - posed.vertices @ GLTF_FROM_BODY.T).max()
        assert error < 1e-4, f"keyframe {k}: {error * 1e3:.3f} mm"
        assert np.abs(posed.vertices - verts).max() > 0.1  # the pose moved it


# ---------------------------------------------------------------- colours
def test_canonical_colours_trust_what_each_frame_saw(body, avatar, canonical):
    """Two frames of the naked body: the first saw the front (truly red there), the second
    the back (truly blue); each frame's unseen half carries a wrong guess (green). The
    canonical mesh must come out red in front and blue behind, never green."""
    from icon.avatar.colour import canonical_colours
    from icon.body.anny_body import example_params

    frames = []
    for params, front_seen in ((body.default_params(1), True), (example_params(body), False)):
        params = dataclasses.replace(params, shape=avatar.body_shape.to(body.dtype))
        with torch.no_grad():
            out = body(params)
        v = out.vertices[0].double().numpy()
        # front/back from the body's own rest-pose side (the body faces -Y)
        rest = body(dataclasses.replace(body.default_params(1),
                                        shape=params.shape)).vertices[0].numpy()
        front = rest[:, 1] < CENTRE_Y
        seen = front if front_seen else ~front
        colours = np.where(front[:, None], [[220, 20, 20]], [[20, 20, 220]]).astype(np.uint8)
        colours[~seen] = (20, 220, 20)
        frames.append((v, colours, seen, params))
    # the canonical mesh is the canonical body (g = 0): sides from the canonical body
    result = canonical_colours(avatar, body, canonical[0], frames)
    c = result.colours.astype(int)
    assert result.seen_fraction > 0.9
    assert (c[:, 1] > 128).mean() < 0.01  # no green guess leaked in
    y = canonical[0][:, 1]
    front, back = y < CENTRE_Y - 0.04, y > CENTRE_Y + 0.04
    assert (c[front, 0] > c[front, 2]).mean() > 0.9
    assert (c[back, 2] > c[back, 0]).mean() > 0.9
    with pytest.raises(ValueError, match="frame 0"):
        canonical_colours(avatar, body, canonical[0], [(frames[0][0], frames[0][1][:5],
                                                        frames[0][2], frames[0][3])])


def test_a_shared_body_distance_cache_gives_the_same_meshes(body, avatar):
    """Posing with a shared BodyDistanceCache gives the meshes posing without it gives,
    bit for bit, and the second pose asks the body for only the distances the first did
    not need; a cache made for another resolution is refused."""
    from icon.avatar.animate import BodyDistanceCache, pose_avatar

    params = _posed_params(body, avatar)
    bent = dataclasses.replace(params, body_pose=params.body_pose * 0.5)
    cache = BodyDistanceCache(avatar, 48)
    for k, p in enumerate((params, bent)):
        plain = pose_avatar(avatar, body, p, resolution=48)
        before = cache.computed
        cached = pose_avatar(avatar, body, p, resolution=48, body_distance=cache)
        np.testing.assert_array_equal(cached.vertices, plain.vertices)
        np.testing.assert_array_equal(cached.faces, plain.faces)
        if k == 0:
            assert cache.computed == plain.queries  # every distance once, the first time
        else:
            assert cache.computed - before < 0.5 * plain.queries
    with pytest.raises(ValueError, match="another avatar or resolution"):
        pose_avatar(avatar, body, params, resolution=40, body_distance=cache)
