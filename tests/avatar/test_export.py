"""Rigged glTF export: written by hand, read back through trimesh, posed by glTF skinning."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import torch
from mesh_helpers import bar

from icon.avatar.export import (
    JointAnimation,
    _glb_bytes,
    _parse_glb,
    continuous_quaternions,
    gltf_animation_from_body_params,
    gltf_pose_from_body_params,
    gltf_rotation_from_body_rotvec,
    joint_global_matrices,
    pose_glb_skin,
    quaternion_to_matrix,
    read_rigged_glb,
    rigged_body_glb,
    skeleton_order,
    top_influences,
    validate_glb,
    write_rigged_glb,
)
from icon.body.model import lbs
from icon.render.camera import GLTF_FROM_BODY


def to_body(points: np.ndarray) -> np.ndarray:
    """glTF frame -> body frame."""
    return points @ GLTF_FROM_BODY


# ---- a tiny two-bone chain: exact values ----------------------------------------------

def test_bar_round_trip_and_pose(tmp_path):
    v, f, w, names, parents, rest = bar()
    colours = np.linspace(0.0, 1.0, 3 * len(v)).reshape(-1, 3)
    path = write_rigged_glb(tmp_path / "bar.glb", v, f, w, names, parents, rest, colours)
    validate_glb(path)
    data = read_rigged_glb(path)
    assert np.allclose(to_body(data["vertices"]), v, atol=1e-7)
    assert np.array_equal(data["faces"], f)
    assert np.allclose(data["colours"], colours, atol=1e-6)
    assert data["joint_names"] == names and list(data["joint_parents"]) == parents
    # rotating the tip joint 90 degrees about body +Z swings the far end to +Y
    q = gltf_rotation_from_body_rotvec(np.array([0.0, 0.0, np.pi / 2]))
    posed = to_body(pose_glb_skin(data, {"tip": q}))
    far = np.isclose(v[:, 0], 2.0)
    expected = np.stack([1.0 - v[far, 1], v[far, 0] - 1.0, v[far, 2]], 1)
    assert np.allclose(posed[far], expected, atol=1e-6)
    assert np.allclose(posed[v[:, 0] < 1.0], v[v[:, 0] < 1.0], atol=1e-6)
    # the leftover temporary file of the atomic write is gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bar.glb"]


def test_frame_and_rotation_conventions():
    assert np.allclose(GLTF_FROM_BODY @ GLTF_FROM_BODY.T, np.eye(3))
    assert np.isclose(np.linalg.det(GLTF_FROM_BODY), 1.0)
    # body up (+Z) -> glTF up (+Y); body front (-Y) -> glTF front (+Z); left stays +X
    assert np.allclose(GLTF_FROM_BODY @ [0, 0, 1], [0, 1, 0])
    assert np.allclose(GLTF_FROM_BODY @ [0, -1, 0], [0, 0, 1])
    rng = np.random.default_rng(0)
    import roma

    for rotvec in rng.normal(size=(5, 3)):
        r_body = roma.rotvec_to_rotmat(torch.as_tensor(rotvec)).numpy()
        r_gltf = quaternion_to_matrix(gltf_rotation_from_body_rotvec(rotvec))
        assert np.allclose(r_gltf, GLTF_FROM_BODY @ r_body @ GLTF_FROM_BODY.T, atol=1e-12)


def test_top_influences_keeps_largest_and_renormalises():
    w = np.array([[0.1, 0.5, 0.05, 0.2, 0.15, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    joints, weights = top_influences(w)
    assert joints.tolist() == [[1, 3, 4, 0], [2, 0, 0, 0]]
    assert np.allclose(weights[0], np.array([0.5, 0.2, 0.15, 0.1]) / 0.95)
    assert np.allclose(weights.sum(1), 1.0) and (weights[1, 1:] == 0).all()


@pytest.mark.parametrize("parents", [[-1, 0, -1], [1, 2, 0], [-1, 5, 0], [-1, 1]])
def test_invalid_skeletons_are_refused(parents):
    with pytest.raises(ValueError):
        skeleton_order(parents)


def test_validation_finds_a_missing_position_bound(tmp_path):
    v, f, w, names, parents, rest = bar()
    path = write_rigged_glb(tmp_path / "bar.glb", v, f, w, names, parents, rest)
    header, binary = _parse_glb(path.read_bytes())
    del header["accessors"][header["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["min"]
    header["skins"][0]["joints"] = [0, 0]
    bad = tmp_path / "bad.glb"
    bad.write_bytes(_glb_bytes(header, binary))
    with pytest.raises(ValueError, match="min/max") as err:
        validate_glb(bad)
    assert "distinct" in str(err.value)
    # the container itself is checked too
    blob = bytearray(path.read_bytes())
    blob[8:12] = struct.pack("<I", len(blob) + 4)
    bad.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="GLB header"):
        validate_glb(bad)


# ---- animations -------------------------------------------------------------------------
def _bar_animation(frames: int = 5, fps: float = 8.0) -> tuple[JointAnimation, np.ndarray]:
    """The bar's tip turning 0 -> 3 rad about body +Z and its base sliding along +X;
    the angles."""
    angles = np.linspace(0.0, 3.0, frames)
    rotvecs = np.stack([np.zeros(frames), np.zeros(frames), angles], 1)
    slide = np.stack([np.linspace(0.0, 0.5, frames), np.zeros(frames), np.zeros(frames)], 1)
    return JointAnimation(times=np.arange(frames) / fps,
                          rotations={"tip": gltf_rotation_from_body_rotvec(rotvecs)},
                          translations={"base": slide @ GLTF_FROM_BODY.T},
                          name="swing"), angles


def test_animation_channels_round_trip(tmp_path):
    v, f, w, names, parents, rest = bar()
    anim, angles = _bar_animation()
    path = write_rigged_glb(tmp_path / "bar.glb", v, f, w, names, parents, rest, animation=anim)
    validate_glb(path)
    data = read_rigged_glb(path)
    back = data["animation"]
    assert back.name == "swing" and back.frames == 5
    assert np.array_equal(back.times, anim.times.astype(np.float32))
    assert set(back.rotations) == {"tip"} and set(back.translations) == {"base"}
    assert np.allclose(back.rotations["tip"], anim.rotations["tip"], atol=1e-7)
    assert np.allclose(back.translations["base"], anim.translations["base"], atol=1e-7)
    channels = data["header"]["animations"][0]["channels"]
    assert [(c["target"]["node"], c["target"]["path"]) for c in channels] == \
        [(1, "rotation"), (0, "translation")]
    assert {s["interpolation"] for s in data["header"]["animations"][0]["samplers"]} == {"LINEAR"}
    # keyframe k poses the bar: the far end swung by angle k about the tip joint, slid
    far = np.isclose(v[:, 0], 2.0)
    for k in (0, 2, 4):
        posed = to_body(pose_glb_skin(data, *back.frame(k)))
        c, s = np.cos(angles[k]), np.sin(angles[k])
        local = v[far] - (1.0, 0.0, 0.0)
        expected = np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1],
                             local[:, 2]], 1) + (1.0 + 0.5 * k / 4, 0.0, 0.0)
        assert np.allclose(posed[far], expected, atol=1e-6)
    # a file without an animation reads back None
    plain = write_rigged_glb(tmp_path / "plain.glb", v, f, w, names, parents, rest)
    assert read_rigged_glb(plain)["animation"] is None


def test_quaternion_keys_stay_on_one_hemisphere():
    """A rotation past pi flips its axis-angle's quaternion sign; the keys are made
    continuous so that a slerp between them takes the short way."""
    q = gltf_rotation_from_body_rotvec(np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]]))
    assert np.dot(q[0], q[1]) < 0
    c = continuous_quaternions(q)
    assert np.dot(c[0], c[1]) > 0 and np.allclose(c[0], q[0]) and np.allclose(c[1], -q[1])


@pytest.mark.parametrize("change, message", [
    ({"times": np.array([0.0, 0.1, 0.1, 0.2, 0.3])}, "strictly increasing"),
    ({"rotations": {"elbow": np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))}}, "unknown joint"),
    ({"rotations": {"tip": np.zeros((5, 4))}}, "zero quaternion"),
    ({"translations": {"base": np.zeros((4, 3))}}, r"\(5, 3\)"),
    ({"rotations": {}, "translations": {}}, "at least one"),
])
def test_bad_animations_are_refused(tmp_path, change, message):
    import dataclasses

    anim = dataclasses.replace(_bar_animation()[0], **change)
    with pytest.raises(ValueError, match=message):
        write_rigged_glb(tmp_path / "bad.glb", *bar(), animation=anim)
    assert not (tmp_path / "bad.glb").exists()


def test_validation_finds_a_broken_animation(tmp_path):
    path = write_rigged_glb(tmp_path / "bar.glb", *bar(), animation=_bar_animation()[0])
    header, binary = _parse_glb(path.read_bytes())
    header["animations"][0]["channels"][1]["target"] = {"node": 9, "path": "rotation"}
    del header["accessors"][header["animations"][0]["samplers"][0]["input"]]["min"]
    bad = tmp_path / "bad.glb"
    bad.write_bytes(_glb_bytes(header, binary))
    with pytest.raises(ValueError, match="node 9 does not exist") as err:
        validate_glb(bad)
    assert "min/max" in str(err.value)


# ---- the anny body ---------------------------------------------------------------------
SHAPE = (0.3, 0.6, 0.5, 0.4, 0.6, 0.5)  # a young, slightly tall, male-leaning body


@pytest.fixture(scope="module")
def anny_glb(body, tmp_path_factory):
    path = rigged_body_glb(body, torch.tensor(SHAPE), tmp_path_factory.mktemp("glb") / "anny.glb")
    return path, read_rigged_glb(path)


@pytest.fixture(scope="module")
def zero_pose(body):
    p = body.default_params(1)
    p.shape = torch.tensor([SHAPE], dtype=body.dtype)
    with torch.no_grad():
        return p, body(p)


def test_anny_file_is_valid_gltf(anny_glb):
    path, data = anny_glb
    validate_glb(path)
    header = data["header"]
    skin = header["skins"][0]
    assert header["nodes"][skin["skeleton"]]["name"] == "root"
    assert all("mesh" not in header["nodes"][j] for j in skin["joints"])
    print(f"\nanny GLB: {path.stat().st_size / 1e6:.2f} MB, {len(skin['joints'])} joints")


def test_anny_counts_weights_and_bind_matrices(body, anny_glb, zero_pose):
    _, data = anny_glb
    _, rest = zero_pose
    assert data["vertices"].shape == (body.num_vertices, 3)
    assert np.array_equal(data["faces"], body.faces.numpy())
    assert np.allclose(to_body(data["vertices"]), rest.vertices[0].double().numpy(), atol=1e-6)
    assert data["joint_names"] == list(body.all_joint_names)
    assert list(data["joint_parents"]) == list(body._anny.bone_parents)
    assert np.allclose(data["weights"].sum(1), 1.0, atol=1e-6)
    assert (data["weights"] >= 0).all() and data["joints"].max() < len(body.all_joint_names)
    # each vertex keeps its 4 largest anny weights (largest first)
    dense = body.skinning_weights.double().numpy()
    largest = np.take_along_axis(dense, data["joints"][:, :1], 1)[:, 0]
    assert np.allclose(largest, dense.max(1))
    # inverse bind matrices invert the joints' rest world matrices as trimesh composes them
    ibm, rest_globals = data["inverse_bind_matrices"], data["rest_globals_trimesh"]
    assert np.allclose(ibm @ rest_globals, np.eye(4), atol=1e-6)
    assert np.allclose(joint_global_matrices(data), rest_globals, atol=1e-9)
    assert np.allclose(to_body(rest_globals[:, :3, 3]), rest.joints[0].double().numpy(), atol=1e-6)
    # at rest, skinning from the file reproduces the bind mesh
    assert np.abs(pose_glb_skin(data) - data["vertices"]).max() < 1e-6


def _posed_params(body):
    p = body.default_params(1)
    p.shape = torch.tensor([SHAPE], dtype=body.dtype)
    j = body.joint_names.index
    pose = {"lowerarm01.L": (-1.2, 0.0, 0.3),   # elbow bent
            "lowerleg01.R": (1.1, 0.0, 0.0),    # knee bent
            "upperarm01.R": (-0.4, 0.7, 0.0),   # arm raised sideways and forward
            "upperleg01.L": (-0.6, -0.2, 0.0),  # hip flexed, slightly abducted
            "spine03": (0.2, 0.1, 0.3), "neck01": (0.3, 0.0, -0.4)}
    for joint, rotvec in pose.items():
        p.body_pose[0, j(joint)] = torch.tensor(rotvec, dtype=p.body_pose.dtype)
    p.global_orient[0] = torch.tensor([0.1, -0.2, 0.6], dtype=p.global_orient.dtype)
    p.transl[0] = torch.tensor([0.3, -0.1, 0.05], dtype=p.transl.dtype)
    return p


def _pose_error_mm(body, data, rest) -> np.ndarray:
    """Pose the file like :func:`_posed_params`; check the node chain and the skinning
    exactly, and return the per-vertex distance (mm) to the body's own posed mesh."""
    params = _posed_params(body)
    with torch.no_grad():
        posed = body(params)
    rotations, translations = gltf_pose_from_body_params(body, params)

    # joints: the node chain reproduces the body's posed joints exactly (no weights involved)
    globals_ = joint_global_matrices(data, rotations, translations)
    joint_err = to_body(globals_[:, :3, 3]) - posed.joints[0].double().numpy()
    assert np.abs(joint_err).max() < 1e-5

    glb = to_body(pose_glb_skin(data, rotations, translations))
    # the same skinning on the same (truncated) weights in torch: equal to float precision
    joints, weights = data["joints"], data["weights"]
    dense = np.zeros((len(joints), len(body.all_joint_names)))
    np.add.at(dense, (np.arange(len(joints))[:, None], joints), weights)  # unused slots add 0
    rel = posed.joint_transforms.double() @ torch.linalg.inv(rest.joint_transforms.double())
    reference = lbs(rest.vertices.double(), torch.as_tensor(dense), rel)[0].numpy()
    assert np.abs(glb - reference).max() < 1e-5
    # the pose really moved the body (the comparison below is not trivially passing)
    assert torch.linalg.norm(posed.vertices[0] - rest.vertices[0], dim=1).max() > 0.3
    return np.linalg.norm(glb - posed.vertices[0].double().numpy(), axis=1) * 1e3


def _report(label: str, err_mm: np.ndarray) -> None:
    print(f"\nglTF skin vs anny posed, {label}: max {err_mm.max():.2f} mm, "
          f"mean {err_mm.mean():.3f} mm, 99th percentile {np.percentile(err_mm, 99):.2f} mm")


def test_anny_pose_from_file_matches_body(body, anny_glb, zero_pose):
    """Elbow, knee, shoulder, hip, spine, neck, global orientation and translation, posed
    through node rotations read back from the file. The differences from anny's own mesh
    come from keeping 4 of up to 9 influences (worst where neck, clavicle and shoulder
    blend) and from anny's zero pose not being one bind pose (~2 mm, see the module)."""
    err_mm = _pose_error_mm(body, anny_glb[1], zero_pose[1])
    _report("4 influences", err_mm)
    assert err_mm.max() < 15.0 and err_mm.mean() < 0.2 and np.percentile(err_mm, 99) < 3.0


def test_anny_eight_influences_cut_the_error(body, zero_pose, tmp_path):
    path = rigged_body_glb(body, torch.tensor(SHAPE), tmp_path / "anny8.glb", influences=8)
    validate_glb(path)
    data = read_rigged_glb(path)
    assert data["joints"].shape == (body.num_vertices, 8)
    assert "JOINTS_1" in data["header"]["meshes"][0]["primitives"][0]["attributes"]
    err_mm = _pose_error_mm(body, data, zero_pose[1])
    _report("8 influences", err_mm)
    assert err_mm.max() < 3.0 and err_mm.mean() < 0.1


def test_anny_colours_round_trip(body, tmp_path):
    rng = np.random.default_rng(1)
    colours = rng.integers(0, 256, size=(body.num_vertices, 3), dtype=np.uint8)
    path = rigged_body_glb(body, torch.tensor(SHAPE), tmp_path / "c.glb", colours=colours)
    data = read_rigged_glb(path)
    assert np.abs(data["colours"] * 255 - colours).max() < 0.01
    header = json.loads(json.dumps(data["header"]))
    assert "COLOR_0" in header["meshes"][0]["primitives"][0]["attributes"]


def test_anny_animation_keyframes_are_the_poses(body):
    """Keyframe k of a motion's animation holds gltf_pose_from_body_params of frame k, at
    k / fps seconds: the posable joints' and the root's rotations, the root's translation."""
    from icon.avatar.motion import builtin_motion

    motion = builtin_motion(body, torch.tensor(SHAPE), keys=2, frames_per_key=2)
    anim = gltf_animation_from_body_params(body, motion, fps=4.0)
    assert np.allclose(anim.times, [0.0, 0.25, 0.5, 0.75])
    assert set(anim.rotations) == set(body.joint_names) | {"root"}
    assert set(anim.translations) == {"root"}
    for k in range(4):
        rotations, translations = gltf_pose_from_body_params(body, motion, k)
        got_r, got_t = anim.frame(k)
        assert all(np.array_equal(got_r[n], rotations[n]) for n in rotations)
        assert np.array_equal(got_t["root"], translations["root"])
    with pytest.raises(ValueError, match="fps"):
        gltf_animation_from_body_params(body, motion, fps=0.0)
