"""The real-video avatar bench: its scoring on small synthetic inputs, the held-out split,
the baseline's re-posing, and the skip without the shared data (the bench itself, hours of
CPU, is not run here)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from icon.avatar.canonical import repose_with_body_weights
from icon.bench.__main__ import main
from icon.bench.avatar_real import (
    HELDOUT_EVERY,
    VIDEOS_SUBDIR,
    frame_stride,
    mask_picture,
    nearest_frame,
    normal_difference_deg,
    score_render,
    split_frames,
)
from icon.paths import shared_dir

VIDEOS = shared_dir() / VIDEOS_SUBDIR


def _disc(size: int, cx: float, cy: float, r: float) -> np.ndarray:
    v, u = np.mgrid[:size, :size]
    return (u - cx) ** 2 + (v - cy) ** 2 <= r * r


def test_normal_difference_of_identical_turned_and_flipped_maps() -> None:
    rng = np.random.default_rng(0)
    n = rng.normal(size=(16, 16, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    mask = np.ones((16, 16), bool)
    assert normal_difference_deg(n, n, mask) == pytest.approx(0.0, abs=0.05)
    # the length of either map does not matter
    assert normal_difference_deg(3.0 * n, 0.5 * n, mask) == pytest.approx(0.0, abs=0.05)
    assert normal_difference_deg(n, -n, mask) == pytest.approx(180.0, abs=0.05)
    z, x = np.zeros_like(n), np.zeros_like(n)
    z[..., 2], x[..., 0] = 1.0, 1.0
    assert normal_difference_deg(z, x, mask) == pytest.approx(90.0, abs=1e-3)
    # only the mask's pixels count: half the pixels at 90 degrees, half identical
    half = z.copy()
    half[:, :8] = x[:, :8]
    assert normal_difference_deg(half, z, mask) == pytest.approx(45.0, abs=1e-3)
    assert normal_difference_deg(half, z, ~np.zeros_like(mask) & (np.arange(16) >= 8)) == \
        pytest.approx(0.0, abs=1e-3)
    assert math.isnan(normal_difference_deg(n, n, np.zeros_like(mask)))


def test_score_render_of_a_mesh_against_its_own_render(posed_body) -> None:
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import render_normal_maps

    v, f = posed_body
    camera = OrthoCamera.fit(v, image_size=96)
    front, back = render_normal_maps(v, f, camera)
    s = score_render(front, back, front.mask, front.normal, back.normal)
    assert s["iou"] == 1.0
    assert s["normal_deg"] == pytest.approx(0.0, abs=0.05)
    assert s["normal_back_deg"] == pytest.approx(0.0, abs=0.05)
    # the same body shifted by 8 pixels: the IoU drops, the scoring sees it
    shifted = OrthoCamera(rotation=camera.rotation, scale=camera.scale,
                          translation=camera.translation + np.array([16 / 96, 0, 0]),
                          image_size=96)
    f2, b2 = render_normal_maps(v, f, shifted)
    s2 = score_render(f2, b2, front.mask, front.normal, back.normal)
    assert 0.2 < s2["iou"] < 0.9 and s2["normal_deg"] > 5.0


def test_split_holds_out_every_fourth_frame_with_training_frames_on_both_sides() -> None:
    frames = [f"{i * 9:06d}" for i in range(46)]
    train, held = split_frames(frames)
    assert held == list(range(2, 46, HELDOUT_EVERY)) and len(held) == 11
    assert sorted(train + held) == list(range(46)) and not set(train) & set(held)
    assert all(h - 1 in train and h + 1 in train for h in held[:-1])
    assert split_frames(["000000"]) == ([0], [])  # one frame: nothing to hold out


def test_nearest_frame_in_time_then_in_pose() -> None:
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    poses = np.array([[0.0], [5.0], [0.0], [1.0], [9.0]])
    assert nearest_frame(2, [0, 1, 3, 4], times, poses) == 3  # 1 and 3 as near; 3's pose
    assert nearest_frame(4, [0, 1], times, poses) == 1
    with pytest.raises(ValueError):
        nearest_frame(0, [], times, poses)


def test_mask_picture_colours() -> None:
    a = np.array([[True, True, False, False]])
    b = np.array([[True, False, True, False]])
    pic = mask_picture(a, b)
    assert pic[0, 0].tolist() == [60, 200, 60] and pic[0, 1].tolist() == [230, 40, 40]
    assert pic[0, 2].tolist() == [40, 90, 240] and pic[0, 3].tolist() == [0, 0, 0]


def test_repose_to_its_own_pose_is_the_identity_and_to_another_follows_the_body(body) -> None:
    from icon.body.anny_body import example_params

    source = example_params(body)
    with torch.no_grad():
        v_src = body(source).vertices[0].numpy()
    same = repose_with_body_weights(body, v_src, source, source)
    assert same.shape == (1,) + v_src.shape
    assert np.abs(same[0] - v_src).max() < 1e-4  # metres
    # the naked body re-posed to a second pose lands on that pose's body (millimetres:
    # anny's own skinning differs a little from the canonical -> posed blend)
    target = body.default_params(2)
    target.body_pose[1, body.joint_names.index("upperarm01.R")] = torch.tensor([0.0, 0.9, 0.0])
    target.transl[:] = torch.tensor([0.1, -0.2, 0.05])
    target.shape = torch.randn_like(target.shape)  # replaced by the source's shape
    moved = repose_with_body_weights(body, v_src, source, target)
    target.shape = source.shape.expand(2, -1)
    with torch.no_grad():
        expected = body(target).vertices.numpy()
    err = np.linalg.norm(moved - expected, axis=-1)
    assert err.mean() < 2e-3 and err.max() < 0.03
    assert np.linalg.norm(moved[1] - v_src, axis=-1).mean() > 0.05  # it did move
    with pytest.raises(ValueError):
        repose_with_body_weights(body, v_src, target, source)  # two source bodies


def test_frame_stride_spans_the_video(tmp_path) -> None:
    import cv2

    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 32))
    for i in range(100):
        writer.write(np.full((32, 32, 3), i, np.uint8))
    writer.release()
    assert frame_stride(path, 48) == 3  # 100 frames -> 34 kept, spanning all of it
    assert frame_stride(path, 200) == 1
    assert frame_stride(tmp_path / "absent.mp4", 48) == 1


def test_skips_with_a_json_line_without_the_shared_folder(tmp_path, capsys) -> None:
    assert main(["avatar_real", "--shared", str(tmp_path / "absent"),
                 "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out.strip().splitlines()[-1])
    assert result["bench"] == "avatar_real" and result["skipped"] is True
    assert "skipped" in captured.err and str(tmp_path / "absent") in result["reason"]
    assert not (tmp_path / "out").exists()


def test_outside_discs_leaves_out_the_pixels_near_the_centres() -> None:
    from icon.bench.avatar_real import outside_discs

    keep = outside_discs((20, 30), np.array([[5.0, 5.0], [25.0, 15.0]]), 3.0)
    assert keep.shape == (20, 30) and keep.dtype == bool
    assert not keep[5, 5] and not keep[15, 25] and not keep[5, 7]  # pixel centre 2.5 away
    assert keep[5, 9] and keep[0, 29] and keep[15, 20]  # 4.5, far, 5 away
    # the area left out is the discs' (2 x pi r^2, to the pixel grid)
    assert abs((~keep).sum() - 2 * np.pi * 9) < 12
    assert outside_discs((4, 4), np.zeros((0, 2)), 3.0).all()


def test_avatar_overrides_are_checked_before_anything_runs(tmp_path) -> None:
    from icon.bench.avatar_real import run

    with pytest.raises(ValueError, match="unknown avatar setting.*silhouette_wieght"):
        run(shared=tmp_path / "absent", avatar=["silhouette_wieght=1"])
    with pytest.raises(ValueError, match="--avatar wants KEY=VALUE"):
        run(shared=tmp_path / "absent", avatar=["silhouette_weight"])
    assert run(shared=tmp_path / "absent", avatar=["silhouette_weight=0"])["skipped"]


@pytest.mark.skipif(not VIDEOS.is_dir(), reason=f"no real videos at {VIDEOS} (shared data "
                    "absent)")
def test_the_shared_videos_are_found_and_strided_to_48_frames() -> None:
    from icon.bench.avatar_real import find_videos

    videos = find_videos(VIDEOS)
    assert videos, VIDEOS
    for video in videos:
        stride = frame_stride(video, 48)
        assert stride >= 1
