"""Stage segment: crop geometry, mask handling, skipped frames, a real person."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from icon.io import read_image, read_json, write_image
from icon.segment import (
    CROP_MARGIN,
    CROP_MARGIN_NDC,
    REASON_NO_PERSON,
    Crop,
    crop_camera,
    crop_image,
    crop_margin_ndc,
    crop_to_frame,
    frame_to_crop,
    largest_component,
    square_crop,
)
from icon.stages.frames import FrameError, extract_frames
from icon.stages.segment import SEGMENT_INDEX, segment_frames

# ---------------------------------------------------------------- crop geometry


def test_known_bbox_gives_known_crop() -> None:
    # bbox 100 x 200 px centred on (150, 150); side = 200 * (1 + 2 * 0.1) = 240
    assert square_crop((100, 50, 200, 250), 0.1) == Crop(x0=30, y0=30, side=240)
    assert square_crop((100, 50, 200, 250), 0.0) == Crop(x0=50, y0=50, side=200)
    # wide bbox: the longer side is the width
    assert square_crop((0, 0, 50, 10), 0.5) == Crop(x0=-25, y0=-45, side=100)


def test_crop_margin_ndc_frames_a_box_as_the_crop_does() -> None:
    # the bbox's longer side (200 px) spans 200 / 240 of its crop's side; a camera with
    # the NDC margin spans the same share of the image (2 * (1 - margin) of 2 NDC)
    crop = square_crop((100, 50, 200, 250), CROP_MARGIN)
    assert 1.0 - crop_margin_ndc(CROP_MARGIN) == pytest.approx(200 / crop.side)
    assert CROP_MARGIN_NDC == 1.0 - 1.0 / 1.2
    assert crop_margin_ndc(0.0) == 0.0


def test_square_crop_rejects_empty_bbox_and_negative_margin() -> None:
    with pytest.raises(ValueError):
        square_crop((5, 5, 5, 10), 0.1)
    with pytest.raises(ValueError):
        square_crop((0, 0, 10, 10), -0.1)


def test_crop_frame_mapping_known_points_and_round_trip() -> None:
    crop, size = Crop(x0=30, y0=-20, side=240), 512
    corners = np.array([[30.0, -20.0], [270.0, 220.0], [150.0, 100.0]])
    np.testing.assert_allclose(frame_to_crop(corners, crop, size),
                               [[0, 0], [512, 512], [256, 256]])
    rng = np.random.default_rng(0)
    points = rng.uniform(-100, 600, size=(4, 7, 2))  # any leading batch shape
    back = crop_to_frame(frame_to_crop(points, crop, size), crop.to_dict(), size)
    np.testing.assert_allclose(back, points, rtol=0, atol=1e-9)
    with pytest.raises(ValueError):
        frame_to_crop(np.zeros((3, 3)), crop, size)


def test_crop_image_pads_outside_the_frame_with_zeros() -> None:
    image = np.arange(1, 101, dtype=np.uint8).reshape(10, 10)
    out = crop_image(image, Crop(x0=-5, y0=-3, side=20), 20)
    assert out.shape == (20, 20)
    np.testing.assert_array_equal(out[3:13, 5:15], image)
    out[3:13, 5:15] = 0
    assert not out.any()


@pytest.mark.parametrize("crop, size", [(Crop(50, 20, 150), 64), (Crop(100, 70, 40), 128)])
def test_crop_image_follows_the_pixel_convention(crop: Crop, size: int) -> None:
    """A blob's centroid in the resampled crop maps back onto its centroid in the frame."""
    height, width = 200, 300
    centre = np.array([123.5, 87.5])  # continuous px: the centre of pixel (123, 87)
    ys, xs = np.mgrid[0:height, 0:width]
    image = (np.hypot(xs + 0.5 - centre[0], ys + 0.5 - centre[1]) <= 6).astype(np.float32)
    out = crop_image(image, crop, size)
    ys, xs = np.mgrid[0:size, 0:size]
    centroid_crop = np.array([(out * (xs + 0.5)).sum(), (out * (ys + 0.5)).sum()]) / out.sum()
    np.testing.assert_allclose(crop_to_frame(centroid_crop, crop, size), centre, atol=0.05)


@pytest.mark.parametrize("crop", [Crop(x0=-14, y0=-14, side=540), Crop(x0=100, y0=37, side=211)])
def test_crop_camera_projects_like_frame_to_crop(crop: Crop) -> None:
    from icon.render.camera import OrthoCamera, yaw_view

    rng = np.random.default_rng(0)
    source = OrthoCamera(rotation=yaw_view(0.7), scale=1.1, translation=np.array([0.1, -0.2, 0.3]),
                         image_size=512)
    points = rng.uniform(-0.8, 0.8, size=(50, 3))
    cam = crop_camera(source, crop, 256)
    assert cam.image_size == 256
    np.testing.assert_allclose(cam.to_pixels(points),
                               frame_to_crop(source.to_pixels(points), crop, 256), atol=1e-9)
    # depth keeps its direction and is scaled like x and y (the camera stays isotropic)
    dz = cam.to_ndc(points)[:, 2] - cam.to_ndc(points[:1])[:, 2]
    dz0 = source.to_ndc(points)[:, 2] - source.to_ndc(points[:1])[:, 2]
    np.testing.assert_allclose(dz, dz0 * 512 / crop.side, atol=1e-9)


@pytest.mark.parametrize("crop", [Crop(x0=-14, y0=-14, side=540), Crop(x0=100, y0=37, side=211)])
def test_uncrop_camera_inverts_crop_camera(crop: Crop) -> None:
    from icon.render.camera import OrthoCamera, yaw_view
    from icon.segment import uncrop_camera

    fit = OrthoCamera(rotation=yaw_view(-0.4), scale=0.9, translation=np.array([0.05, 0.1, 0.2]),
                      image_size=256)  # a camera to the crop, e.g. a body fit's
    back = uncrop_camera(fit, crop, 512)
    assert back.image_size == 512
    again = crop_camera(back, crop, 256)
    points = np.random.default_rng(1).uniform(-0.8, 0.8, size=(20, 3))
    np.testing.assert_allclose(again.to_ndc(points), fit.to_ndc(points), atol=1e-12)
    np.testing.assert_allclose(frame_to_crop(back.to_pixels(points), crop, 256),
                               fit.to_pixels(points), atol=1e-9)


def test_largest_component_keeps_the_biggest_blob() -> None:
    mask = np.zeros((40, 50), dtype=bool)
    mask[2:6, 3:8] = True      # 20 px
    mask[10:20, 20:25] = True  # 50 px
    mask[20, 25] = True        # touches the big blob's corner (19, 24) diagonally
    component, area, bbox = largest_component(mask)
    assert area == 51 and bbox == (20, 10, 26, 21)  # 8-connected: the diagonal pixel joins
    assert component.sum() == 51 and not component[2:6, 3:8].any()
    empty, zero, none = largest_component(np.zeros((4, 4), dtype=bool))
    assert zero == 0 and none is None and not empty.any()


# ---------------------------------------------------------------- MediaPipe


def frames_from_images(tmp_path: Path, images: list[np.ndarray]) -> Path:
    """A frames-stage folder holding ``images`` (RGB uint8)."""
    src = tmp_path / "src"
    for i, image in enumerate(images):
        write_image(src / f"{i:04d}.png", image)
    frames_dir = tmp_path / "frames"
    extract_frames(src, frames_dir)
    return frames_dir


def test_frames_without_a_person_are_skipped(tmp_path: Path) -> None:
    blank = [np.zeros((96, 128, 3), np.uint8), np.full((96, 128, 3), 200, np.uint8)]
    out = tmp_path / "segment"
    index = segment_frames(frames_from_images(tmp_path, blank), out, size=64)
    assert read_json(out / SEGMENT_INDEX) == index
    assert index["kept"] == [] and index["all_skipped"] and index["n_frames"] == 2
    for record in index["frames"]:
        assert not record["kept"] and record["reason"] == REASON_NO_PERSON
        assert record["bbox"] is None and record["crop"] is None
    assert sorted(p.name for p in out.iterdir()) == [SEGMENT_INDEX]


def astronaut() -> np.ndarray:
    """A photograph of a person shipped with scikit-image: (512, 512, 3) uint8 RGB."""
    from skimage import data

    return data.astronaut()


def test_person_is_kept_with_consistent_crop(tmp_path: Path) -> None:
    photo = astronaut()
    size, margin = 128, 0.1
    out = tmp_path / "segment"
    index = segment_frames(frames_from_images(tmp_path, [photo]), out, size=size,
                           margin=margin)
    assert index["kept"] == ["000000"] and not index["all_skipped"]
    record = index["frames"][0]
    assert record["kept"] and record["reason"] is None
    x0, y0, x1, y1 = record["bbox"]
    assert 0 <= x0 < x1 <= photo.shape[1] and 0 <= y0 < y1 <= photo.shape[0]
    crop = square_crop(record["bbox"], margin)
    assert record["crop"] == crop.to_dict() and record["scale"] == pytest.approx(size / crop.side)
    assert 0.2 < record["mask_area"] < 0.7  # the astronaut fills about 43 % of the photo
    assert len(record["landmarks"]) == 33
    nose = np.array(record["landmarks"][0][:2])
    assert x0 <= nose[0] <= x1 and y0 <= nose[1] <= y1

    rgba = read_image(out / "000000.png", keep_alpha=True)
    assert rgba.shape == (size, size, 4)
    assert set(np.unique(rgba[..., 3])) == {0, 255}
    np.testing.assert_array_equal(rgba[..., :3], crop_image(photo, crop, size))
    person_px = (rgba[..., 3] > 0).sum() / record["scale"] ** 2  # in source pixels
    assert person_px == pytest.approx(record["mask_area"] * photo.shape[0] * photo.shape[1],
                                      rel=0.05)


def test_small_person_below_min_area_is_skipped(tmp_path: Path) -> None:
    index = segment_frames(frames_from_images(tmp_path, [astronaut()]), tmp_path / "s",
                           size=64, min_area=0.9)
    record = index["frames"][0]
    assert not record["kept"] and "below min_area 0.9" in record["reason"]
    assert 0 < record["mask_area"] < 0.9 and index["all_skipped"]


@pytest.mark.slow  # renders the anny body
def test_demo_video_person_is_kept(tmp_path: Path) -> None:
    demo = pytest.importorskip("icon.stages.demo")
    video = demo.make_demo_video(tmp_path / "demo.mp4", n_frames=2, size=256, resolution=128)
    extract_frames(video, tmp_path / "frames")
    index = segment_frames(tmp_path / "frames", tmp_path / "segment", size=128)
    assert index["n_kept"] >= 1


def test_not_a_frames_folder(tmp_path: Path) -> None:
    with pytest.raises(FrameError, match="frames.json not found"):
        segment_frames(tmp_path, tmp_path / "segment")


@pytest.mark.parametrize("kwargs", [{"size": 0}, {"margin": -1}, {"threshold": 1.0},
                                    {"min_area": 2.0}])
def test_bad_arguments(tmp_path: Path, kwargs) -> None:
    with pytest.raises(ValueError):
        segment_frames(tmp_path, tmp_path / "segment", **kwargs)


def test_observe_frame_is_the_two_stages_on_one_frame() -> None:
    """``observe_frame`` crops as ``segment_frames`` does and detects on the crop; a frame
    without a person says which stage dropped it."""
    import mediapipe as mp

    from icon.hps.landmarks import create_pose
    from icon.hps.observe import observe_frame
    from icon.segment import POSE_MODEL_COMPLEXITY

    photo, size = astronaut(), 128
    with mp.solutions.pose.Pose(static_image_mode=True, model_complexity=POSE_MODEL_COMPLEXITY,
                                enable_segmentation=True) as seg, create_pose() as marks:
        seen = observe_frame(seg, marks, photo, {"size": size})
        blank = observe_frame(seg, marks, np.zeros((96, 128, 3), np.uint8), {"size": size})
    assert seen.ok and seen.reason is None and seen.record["kept"]
    np.testing.assert_array_equal(seen.rgb, crop_image(photo, seen.record["crop"], size))
    assert seen.mask.shape == (size, size) and 0.2 < seen.mask.mean() < 0.9
    assert seen.landmarks.keypoints_px.shape == (33, 2)
    assert not blank.ok and blank.reason == f"segment: {REASON_NO_PERSON}"
    assert blank.rgb is None and blank.landmarks is None


def test_of_two_people_the_larger_is_kept_and_the_choice_recorded(tmp_path: Path) -> None:
    import cv2

    photo = astronaut()
    small = cv2.resize(photo, (410, 410), interpolation=cv2.INTER_AREA)
    for larger_on_the_right in (True, False):
        canvas = np.full((512, 512 + 410 + 32, 3), 255, np.uint8)
        big_x = 410 + 32 if larger_on_the_right else 0
        small_x = 0 if larger_on_the_right else 512 + 32
        canvas[:, big_x:big_x + 512] = photo
        canvas[51:461, small_x:small_x + 410] = small
        index = segment_frames(frames_from_images(tmp_path / str(big_x), [canvas]),
                               tmp_path / f"s{big_x}", size=64)
        record = index["frames"][0]
        assert record["kept"] and record["people"] == 2
        kept, other = record["people_areas"]
        assert kept > other > 0
        x0, _, x1, _ = record["bbox"]
        assert big_x < (x0 + x1) / 2 < big_x + 512  # the larger astronaut's box


def test_one_person_is_recorded_as_one(tmp_path: Path) -> None:
    index = segment_frames(frames_from_images(tmp_path, [astronaut()]), tmp_path / "s", size=64)
    record = index["frames"][0]
    assert record["people"] == 1 and record["people_areas"] == [record["mask_area"]]
