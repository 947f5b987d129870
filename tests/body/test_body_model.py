"""The body interface on the anny backend: shapes, packing, bounds, skinning, parts, keypoints."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from icon.body import COCO17, MEDIAPIPE33, PART_NAMES, BodyParams, lbs, load_body_model
from icon.body.keypoints import correspondence, mirror_name
from icon.geometry.mesh import mesh_edges
from icon.render.camera import OrthoCamera
from icon.render.diff import coverage


def test_shapes_and_units(body):
    out = body(body.default_params(2))
    assert out.vertices.shape == (2, body.num_vertices, 3)
    assert out.joints.shape == (2, len(body.all_joint_names), 3)
    assert body.faces.shape[1] == 3 and body.faces.max() < body.num_vertices
    v = out.vertices[0]
    height = (v[:, 2].max() - v[:, 2].min()).item()
    assert 1.5 < height < 1.75, "default anny is ~1.63 m tall (metres, Z up)"
    # faces -Y: the nose is in front (more negative Y) of the back of the head
    nose = body.keypoints(out, "coco17")[0, COCO17.index("nose")]
    assert nose[1] < v[:, 1].mean()
    # subject's left is +X
    kp = body.keypoints(out, "coco17")[0]
    assert kp[COCO17.index("left_shoulder"), 0] > 0 > kp[COCO17.index("right_shoulder"), 0]


def test_bad_params_named(body):
    p = body.default_params(1)
    p.body_pose = torch.zeros(1, 5, 3)
    with pytest.raises(ValueError, match="body_pose"):
        body(p)
    with pytest.raises(ValueError, match="unknown body backend 'smpl'"):
        load_body_model("smpl")


def test_pack_unpack_round_trip(body):
    g = torch.Generator().manual_seed(0)
    p = body.default_params(3)
    p.body_pose = torch.randn(p.body_pose.shape, generator=g) * 0.2
    p.transl = torch.randn(3, 3, generator=g)
    x = body.pack(p)
    assert x.shape == (3, body.num_params)
    q = body.unpack(x)
    for a, b in zip(torch.utils._pytree.tree_leaves(p.__dict__),
                    torch.utils._pytree.tree_leaves(q.__dict__), strict=True):
        assert torch.equal(a, b)
    arrays = p.as_numpy()
    assert torch.equal(BodyParams.from_numpy(arrays).body_pose, p.body_pose)


def test_bounds_contain_defaults_and_clamp(body):
    lower, upper = body.bounds()
    assert lower.shape == upper.shape == (body.num_params,)
    assert torch.all(lower < upper)
    for params in (body.default_params(1), body.canonical_params(1)):
        x = body.pack(params)[0]
        assert torch.all(x >= lower) and torch.all(x <= upper)
    wild = body.unpack(torch.full((1, body.num_params), 100.0))
    clamped = body.pack(body.clamp(wild))[0]
    assert torch.allclose(clamped, upper)
    s = body.param_slices()
    assert torch.all(lower[s["shape"]] == 0) and torch.all(upper[s["shape"]] == 1)
    knee = body.joint_names.index("lowerleg01.L")
    knee_x = s["body_pose"].start + 3 * knee
    assert lower[knee_x] == 0 and upper[knee_x] > math.radians(120), "knee flexes one way"


def test_population_shape_is_the_synthetic_population_mean(body):
    """anny's ``population_shape`` is the mean phenotype of the people the project
    synthesises; refresh ``POPULATION_SHAPE`` when the sampler changes."""
    from icon.body.anny_body import POPULATION_SHAPE
    from icon.synth.subjects import PHENOTYPE_NAMES, sample_subject

    assert tuple(body.shape_names) == PHENOTYPE_NAMES
    rng = np.random.default_rng(0)
    mean = np.mean([sample_subject(rng).phenotype for _ in range(5000)], axis=0)
    np.testing.assert_allclose(mean, POPULATION_SHAPE, atol=6e-4)
    assert torch.equal(body.population_shape, torch.tensor(POPULATION_SHAPE, dtype=body.dtype))


def test_rom_is_mirror_symmetric(body):
    for j, name in enumerate(body.joint_names):
        if name.endswith(".L"):
            r = body.joint_names.index(name[:-2] + ".R")
            lo_l, hi_l = body.pose_lower[j], body.pose_upper[j]
            lo_r, hi_r = body.pose_lower[r], body.pose_upper[r]
            assert torch.allclose(lo_l[0], lo_r[0]) and torch.allclose(hi_l[0], hi_r[0])
            assert torch.allclose(lo_l[1:], -hi_r[1:]) and torch.allclose(hi_l[1:], -lo_r[1:])


def test_sign_conventions(body):
    """Named signs of the pose box: +x flexes the knee backwards, -x swings the leg forward,
    -y raises the left arm sideways."""
    j = body.joint_names.index
    kp_rest = body.keypoints(body(body.default_params(1)), "coco17")[0]

    def kp_with(joint, rotvec):
        p = body.default_params(1)
        p.body_pose[0, j(joint)] = torch.tensor(rotvec)
        return body.keypoints(body(p), "coco17")[0]

    ankle = COCO17.index("left_ankle")
    assert kp_with("lowerleg01.L", [1.0, 0, 0])[ankle, 1] > kp_rest[ankle, 1] + 0.2  # backwards
    knee = COCO17.index("left_knee")
    assert kp_with("upperleg01.L", [-1.0, 0, 0])[knee, 1] < kp_rest[knee, 1] - 0.2  # forwards
    wrist = COCO17.index("left_wrist")
    assert kp_with("upperarm01.L", [0, -1.0, 0])[wrist, 2] > kp_rest[wrist, 2] + 0.3  # raised


def test_global_orient_and_translation(body):
    p = body.default_params(1)
    rest = body(p)
    p.global_orient[0] = torch.tensor([0.0, 0.0, math.pi / 2])
    p.transl[0] = torch.tensor([1.0, 2.0, 3.0])
    out = body(p)
    # a quarter turn about Z through the pelvis (origin), then the translation
    rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    expected = rest.vertices[0] @ rz.T + p.transl[0]
    assert torch.allclose(out.vertices[0], expected, atol=1e-4)


def test_skinning_weights_and_lbs(body):
    w = body.skinning_weights
    assert w.shape == (body.num_vertices, len(body.all_joint_names))
    assert torch.all(w >= 0)
    assert torch.allclose(w.sum(1), torch.ones(body.num_vertices), atol=1e-5)
    g = torch.Generator().manual_seed(1)
    p = body.default_params(2)
    p.body_pose = (torch.rand(p.body_pose.shape, generator=g) - 0.5) * 0.8
    p.global_orient = torch.randn(2, 3, generator=g) * 0.3
    out = body(p)
    # our LBS with the dense weights and the model's joint transforms reproduces anny
    assert torch.allclose(lbs(out.rest_vertices, w, out.joint_transforms), out.vertices,
                          atol=1e-5)
    # joint transforms are rigid
    rot = out.joint_transforms[..., :3, :3]
    eye = torch.eye(3).expand_as(rot)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-5)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(rot.shape[:-2]), atol=1e-5)


def test_part_labels_are_anatomical(body):
    labels = body.part_labels
    assert labels.shape == (body.num_vertices,)
    assert set(labels.unique().tolist()) == set(range(len(PART_NAMES)))
    v = body(body.default_params(1)).vertices[0]

    def mean_of(part):
        return v[labels == PART_NAMES.index(part)].mean(0)

    for side, sign in (("l", 1), ("r", -1)):
        assert sign * mean_of(f"hand_{side}")[0] > sign * mean_of(f"lower_arm_{side}")[0] > \
            sign * mean_of(f"upper_arm_{side}")[0] > 0
        z = [mean_of(f"{p}_{side}")[2] for p in ("upper_leg", "lower_leg", "foot")]
        assert z[0] > z[1] > z[2]
    assert mean_of("head")[2] > mean_of("torso")[2]


def test_keypoint_sets(body):
    out = body(body.default_params(1))
    coco = body.keypoints(out, "coco17")[0]
    mp = body.keypoints(out, "mediapipe33")[0]
    assert coco.shape == (17, 3) and mp.shape == (33, 3)
    for w in (body.keypoint_regressor("coco17"), body.keypoint_regressor("mediapipe33")):
        assert torch.allclose(w.sum(1), torch.ones(w.shape[0]), atol=1e-4)
    # corresponding points coincide
    pairs = correspondence("mediapipe33", "coco17")
    assert len(pairs) == 17
    for i_mp, i_coco in pairs:
        assert torch.allclose(mp[i_mp], coco[i_coco])
    # every MediaPipe landmark lies near its mirror image (left/right symmetric body)
    for i, name in enumerate(MEDIAPIPE33):
        mirrored = mp[MEDIAPIPE33.index(mirror_name(name))] * torch.tensor([-1.0, 1.0, 1.0])
        assert (mp[i] - mirrored).norm() < 0.02, name
    # face landmarks are on the face: mouth below the nose, eye corners beside the eyes
    nose, mouth = mp[MEDIAPIPE33.index("nose")], mp[MEDIAPIPE33.index("mouth_left")]
    assert 0.02 < (nose[2] - mouth[2]) < 0.07
    inner, eye, outer = (mp[MEDIAPIPE33.index(f"left_eye{s}")] for s in ("_inner", "", "_outer"))
    assert inner[0] < eye[0] < outer[0]
    # hand landmarks beyond the wrist
    wrist, index = mp[MEDIAPIPE33.index("left_wrist")], mp[MEDIAPIPE33.index("left_index")]
    elbow = mp[MEDIAPIPE33.index("left_elbow")]
    assert (index - elbow).norm() > (wrist - elbow).norm()
    with pytest.raises(KeyError, match="unknown keypoint set"):
        body.keypoint_regressor("h36m")


def test_gradients_reach_every_parameter(body64):
    p = body64.default_params(1)
    x = body64.pack(p).clone().requires_grad_(True)
    out = body64(body64.unpack(x))
    loss = body64.keypoints(out, "coco17").sum() + out.vertices[..., 0].square().sum()
    (grad,) = torch.autograd.grad(loss, x)
    s = body64.param_slices()
    assert torch.all(grad[0, s["transl"]] != 0)
    assert torch.count_nonzero(grad[0, s["shape"]]) == body64.num_shape
    assert torch.count_nonzero(grad[0, s["body_pose"]]) > 0.8 * 3 * body64.num_joints


def test_canonical_pose_is_da_pose(body):
    out = body(body.canonical_params(1))
    kp = body.keypoints(out, "coco17")[0]
    rest = body.keypoints(body(body.default_params(1)), "coco17")[0]
    la, ra = COCO17.index("left_ankle"), COCO17.index("right_ankle")
    assert (kp[la, 0] - kp[ra, 0]) > (rest[la, 0] - rest[ra, 0]) + 0.1  # legs apart
    lw = COCO17.index("left_wrist")
    assert kp[lw, 2] > rest[lw, 2]  # arms raised


def test_float64_matches_float32(body, body64):
    p32 = body.default_params(1)
    p32.body_pose[:] = 0.1
    out32 = body(p32)
    out64 = body64(p32.to(torch.float64))
    np.testing.assert_allclose(out32.vertices.numpy(), out64.vertices.numpy(), atol=1e-4)


def _posed_batch(body) -> BodyParams:
    """Two bodies, far from the default: random phenotypes, poses, orientations, shifts."""
    g = torch.Generator().manual_seed(3)
    p = body.default_params(2)
    kw = {"dtype": body.dtype, "generator": g}
    p.shape = torch.rand(2, body.num_shape, **kw)
    p.body_pose = 0.4 * (torch.rand(2, body.num_joints, 3, **kw) - 0.5)
    p.global_orient = torch.rand(2, 3, **kw) - 0.5
    p.transl = torch.rand(2, 3, **kw) - 0.5
    return p


@pytest.mark.parametrize("set_name", ["mediapipe33", "coco17"])
def test_posed_keypoints_equal_the_keypoints_of_the_posed_mesh(body64, set_name):
    """The mesh-free keypoints are the same function: values and gradients agree with
    ``keypoints(body(params))`` to float64 rounding."""
    p = _posed_batch(body64)
    x = body64.pack(p).clone().requires_grad_(True)
    weights = torch.linspace(-1.0, 2.0, 3 * len(body64.keypoint_regressor(set_name)),
                             dtype=torch.float64).reshape(-1, 3)
    full = body64.keypoints(body64(body64.unpack(x)), set_name)
    fast = body64.posed_keypoints(body64.unpack(x), set_name)
    torch.testing.assert_close(fast, full, atol=1e-10, rtol=0)
    (g_full,) = torch.autograd.grad((full * weights).sum(), x)
    (g_fast,) = torch.autograd.grad((fast * weights).sum(), x)
    torch.testing.assert_close(g_fast, g_full, atol=1e-8, rtol=1e-8)
    assert torch.count_nonzero(g_fast[:, body64.param_slices()["shape"]]) == 2 * body64.num_shape


def test_posed_points_equal_the_posed_mesh(body64):
    """Keypoints and a vertex subset from one kinematic pass: values and gradients agree
    with the full forward's to float64 rounding (the coarse mesh's vertices, shuffled)."""
    p = _posed_batch(body64)
    index = body64.coarse_mesh()[0].flip(0)
    x = body64.pack(p).clone().requires_grad_(True)
    out = body64(body64.unpack(x))
    full = (body64.keypoints(out, "mediapipe33"), out.vertices[:, index])
    fast = body64.posed_points(body64.unpack(x), "mediapipe33", index)
    w = [torch.linspace(-1.0, 2.0, t.numel(), dtype=torch.float64).reshape(t.shape)
         for t in full]
    for a, b in zip(fast, full, strict=True):
        torch.testing.assert_close(a, b, atol=1e-10, rtol=0)
    (g_full,) = torch.autograd.grad((full[0] * w[0]).sum() + (full[1] * w[1]).sum(), x)
    (g_fast,) = torch.autograd.grad((fast[0] * w[0]).sum() + (fast[1] * w[1]).sum(), x)
    torch.testing.assert_close(g_fast, g_full, atol=1e-8, rtol=1e-8)


def test_phenotype_weights_are_annys_bit_for_bit(body64):
    """Our vectorised phenotype coefficients against anny's own: the same numbers and
    gradients exactly, on the anchors, at the bounds, beyond them (clamped) and between."""
    m = body64._anny
    assert body64._phenotype_weights is not None
    g = torch.Generator().manual_seed(0)
    shape = torch.rand(5, 6, generator=g, dtype=torch.float64)
    shape[0] = torch.tensor([0, 1, 0.5, 1 / 3, 2 / 3, 1.0], dtype=torch.float64)
    shape[1] = torch.tensor([1, 0, 1, 0, 0.5, 0.25], dtype=torch.float64)
    shape[2] = torch.tensor([-0.1, 1.2, 0.75, 0.999, 0.001, 0.5], dtype=torch.float64)
    out = []
    for _ in range(2):
        x = shape.clone().requires_grad_(True)
        _, phen, local, facial = m.get_tensor_inputs(
            body64._pose_matrices(body64.default_params(5)), x, None, None)
        out.append((x, phen, local, facial))
    ref = m._get_phenotype_blendshape_coefficients(*out[0][1:])
    got = body64._phenotype_weights(out[1][1])
    assert torch.equal(got, ref)
    w = torch.linspace(-1.0, 1.0, ref.numel(), dtype=torch.float64).reshape(ref.shape)
    (g_ref,) = torch.autograd.grad((ref * w).sum(), out[0][0])
    (g_got,) = torch.autograd.grad((got * w).sum(), out[1][0])
    assert torch.equal(g_got, g_ref) and g_got.abs().sum() > 0


def test_forward_is_annys_own(body64, body, monkeypatch):
    """The body's forward (anny's rest vertices and skinning with our kinematics and
    phenotype coefficients) gives anny's own public forward's vertices, joints and
    gradients to float64 rounding, and to float32's in float32; for rest models that our
    kinematics does not cover, anny's forward itself, bit for bit."""
    p = _posed_batch(body64)
    x = body64.pack(p).clone().requires_grad_(True)
    out = body64(body64.unpack(x))
    q = body64.unpack(x)
    ref = body64._anny(pose_parameters=body64._pose_matrices(q), phenotype_kwargs=q.shape)
    torch.testing.assert_close(out.vertices, ref["vertices"], atol=1e-12, rtol=0)
    torch.testing.assert_close(out.joints, ref["bone_poses"][..., :3, 3], atol=1e-12, rtol=0)
    w = torch.linspace(-1.0, 1.0, out.vertices.numel(), dtype=torch.float64).reshape(
        out.vertices.shape)
    (g_ours,) = torch.autograd.grad((out.vertices * w).sum(), x)
    (g_ref,) = torch.autograd.grad((ref["vertices"] * w).sum(), x)
    torch.testing.assert_close(g_ours, g_ref, atol=1e-8, rtol=1e-8)

    p32 = _posed_batch(body)
    ref32 = body._anny(pose_parameters=body._pose_matrices(p32), phenotype_kwargs=p32.shape)
    torch.testing.assert_close(body(p32).vertices, ref32["vertices"], atol=2e-6, rtol=0)

    monkeypatch.setattr(body64, "_rest_frames_without_vertices", lambda: False)
    assert torch.equal(body64(q).vertices, ref["vertices"])


def test_coarse_mesh_is_closed_on_the_bodys_own_vertices(body):
    """A quarter of the triangles, every edge shared by two of them, on a subset of the
    body's vertices; its silhouette in a posed view stays within a pixel of the full
    mesh's at the fit's 256^2."""
    index, faces = body.coarse_mesh()
    assert 0.2 < len(faces) / len(body.faces) < 0.3
    assert len(torch.unique(index)) == len(index) and int(index.max()) < body.num_vertices
    assert int(faces.max()) == len(index) - 1
    _, edge_faces = mesh_edges(faces.numpy())
    assert (edge_faces[:, 1] >= 0).all()  # closed
    p = _posed_batch(body)
    with torch.no_grad():
        v = body(p).vertices[0]
    cam = OrthoCamera.fit(v.double().numpy(), image_size=256)
    ndc = cam.to_ndc(v.double()).float()
    full = coverage(ndc, body.faces, 256).reshape(256, 256).numpy()
    coarse = coverage(ndc[index], faces, 256).reshape(256, 256).numpy()
    ring = np.ones((3, 3), np.uint8)
    assert (full ^ coarse).sum() < 0.05 * full.sum()
    assert not (coarse & ~cv2.dilate(full.astype(np.uint8), ring).astype(bool)).any()
    assert not (full & ~cv2.dilate(coarse.astype(np.uint8), ring).astype(bool)).any()


def test_posed_keypoints_fall_back_to_the_mesh_for_other_rest_models(body64, monkeypatch):
    p = _posed_batch(body64)
    expected = body64.keypoints(body64(p), "mediapipe33")
    monkeypatch.setattr(body64, "_rest_frames_without_vertices", lambda: False)
    calls = []
    forward = body64._forward
    monkeypatch.setattr(body64, "_forward", lambda q: calls.append(1) or forward(q))
    torch.testing.assert_close(body64.posed_keypoints(p, "mediapipe33"), expected)
    assert calls == [1]
