"""Stage frames: decoding, subsampling, downscaling, atomic output, clear errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from icon.io import read_image, read_json
from icon.stages.frames import (
    FRAMES_JSON,
    FrameError,
    extract_frames,
    fit_max_side,
    frame_id,
)


def source_indices(records: list[dict]) -> list[int]:
    return [r["source_index"] for r in records]


def leftovers(parent: Path) -> list[str]:
    """Hidden temporary folders an interrupted extraction might leave behind."""
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def test_video_every_frame_with_table(synth, tmp_path: Path) -> None:
    video = synth.video(n_frames=12)
    out = tmp_path / "frames"
    records = extract_frames(video, out)
    assert [r["frame"] for r in records] == [f"{i:06d}" for i in range(12)]
    assert read_json(out / FRAMES_JSON)["frames"] == records
    for i, r in enumerate(records):
        assert r["file"] == f"{i:06d}.png" and r["source"] == str(video)
        assert r["timestamp"] == pytest.approx(i / synth.VIDEO_FPS, abs=1e-6)
        assert (r["width"], r["height"]) == (synth.VIDEO_WIDTH, synth.VIDEO_HEIGHT)
        assert (r["original_width"], r["original_height"]) == (r["width"], r["height"])
        assert r["scale"] == 1.0
        rgb = read_image(out / r["file"])
        assert np.abs(rgb.astype(float) - i * synth.GRAY_STEP).max() <= synth.CODEC_TOLERANCE
    table = read_json(out / FRAMES_JSON)
    assert table["kind"] == "video" and table["source_fps"] == pytest.approx(synth.VIDEO_FPS)


def test_stride_keeps_source_indices(synth, tmp_path: Path) -> None:
    records = extract_frames(synth.video(n_frames=12), tmp_path / "f", stride=3)
    assert source_indices(records) == [0, 3, 6, 9]
    for r in records:  # the written frame really is that source frame
        assert synth.index_of(read_image(tmp_path / "f" / r["file"])) == r["source_index"]


@pytest.mark.parametrize("fps, expected", [
    (5.0, [0, 2, 4, 6, 8, 10]),      # half the source rate
    (3.3, [0, 4, 7, 10]),            # first frame of each 1/3.3 s slot
    (25.0, list(range(12))),         # above the source rate: every frame
])
def test_fps_subsamples_by_time(synth, tmp_path: Path, fps, expected) -> None:
    records = extract_frames(synth.video(n_frames=12), tmp_path / "f", fps=fps, stride=7)
    assert source_indices(records) == expected


def test_max_frames_caps_kept_frames(synth, tmp_path: Path) -> None:
    records = extract_frames(synth.video(n_frames=12), tmp_path / "f", stride=2, max_frames=4)
    assert source_indices(records) == [0, 2, 4, 6]
    assert sorted(p.name for p in (tmp_path / "f").glob("*.png")) == [
        f"{i:06d}.png" for i in (0, 2, 4, 6)]


def test_max_side_downscales(synth, tmp_path: Path) -> None:
    records = extract_frames(synth.video(n_frames=2, width=64, height=48), tmp_path / "f",
                             max_side=32)
    r = records[0]
    assert (r["width"], r["height"], r["original_width"], r["original_height"]) == (32, 24, 64,
                                                                                   48)
    assert r["scale"] == pytest.approx(0.5)
    assert read_image(tmp_path / "f" / r["file"]).shape == (24, 32, 3)
    # frames already small enough are left alone
    assert extract_frames(synth.video("b.mp4", 1), tmp_path / "g", max_side=64)[0]["scale"] == 1


def test_fit_max_side_rounds_and_keeps_aspect() -> None:
    image = np.zeros((100, 301, 3), np.uint8)
    small, scale = fit_max_side(image, 150)
    assert small.shape == (50, 150, 3) and scale == pytest.approx(150 / 301)
    same, one = fit_max_side(image, None)
    assert same is image and one == 1.0


def test_image_folder_sorted_by_name(synth, tmp_path: Path) -> None:
    synth.image("seq/b.png", 1)
    synth.image("seq/a.jpg", 0)
    synth.image("seq/c.PNG", 2)
    synth.image("seq/.hidden.png", 9)
    (synth.root / "seq" / "notes.txt").write_text("not an image")
    records = extract_frames(synth.root / "seq", tmp_path / "f", fps=1.0)  # fps ignored
    assert source_indices(records) == [0, 1, 2]
    assert [Path(r["source"]).name for r in records] == ["a.jpg", "b.png", "c.PNG"]
    assert all(r["timestamp"] is None for r in records)
    for r in records:
        assert synth.index_of(read_image(tmp_path / "f" / r["file"])) == r["source_index"]
    assert source_indices(extract_frames(synth.root / "seq", tmp_path / "g", stride=2)) == [0, 2]


def test_single_image_is_one_frame(synth, tmp_path: Path) -> None:
    records = extract_frames(synth.image("still.png", 3), tmp_path / "f")
    assert [(r["frame"], r["timestamp"]) for r in records] == [("000000", None)]
    assert read_json(tmp_path / "f" / FRAMES_JSON)["kind"] == "image"


def test_gif_with_opencv(synth, tmp_path: Path) -> None:
    records = extract_frames(synth.gif(n_frames=5, duration_ms=100), tmp_path / "f")
    assert source_indices(records) == [0, 1, 2, 3, 4]
    assert [r["timestamp"] for r in records] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    for r in records:
        assert synth.index_of(read_image(tmp_path / "f" / r["file"])) == r["source_index"]


def test_gif_falls_back_to_pillow(synth, tmp_path: Path, monkeypatch) -> None:
    import cv2

    class Unopenable:
        def __init__(self, *args) -> None: ...
        def isOpened(self) -> bool:
            return False
        def release(self) -> None: ...

    monkeypatch.setattr(cv2, "VideoCapture", Unopenable)
    records = extract_frames(synth.gif(n_frames=4, duration_ms=50), tmp_path / "f", fps=10)
    assert source_indices(records) == [0, 2]  # 20 frames/s GIF subsampled to 10 frames/s
    assert [r["timestamp"] for r in records] == pytest.approx([0.0, 0.1])
    assert synth.index_of(read_image(tmp_path / "f" / "000002.png")) == 2


def test_corrupt_video_names_the_file_and_leaves_nothing(synth, tmp_path: Path) -> None:
    bad = synth.corrupt("bad.mp4")
    out = tmp_path / "out" / "frames"
    with pytest.raises(FrameError, match="bad.mp4.*re-encode it"):
        extract_frames(bad, out)
    assert not out.exists()


def test_video_without_frames_is_an_error(synth, tmp_path: Path) -> None:
    empty = synth.video("empty.avi", n_frames=0, fourcc="MJPG")  # opens, yields no frame
    out = tmp_path / "frames"
    with pytest.raises(FrameError, match=r"empty\.avi: no frame could be decoded"):
        extract_frames(empty, out)
    assert not out.exists() and leftovers(tmp_path) == []


def test_unreadable_image_in_a_folder_is_left_out_and_recorded(synth, tmp_path: Path) -> None:
    synth.image("seq/0.png", 0)
    bad = synth.corrupt("seq/1.png")
    synth.image("seq/2.png", 2)
    out = tmp_path / "frames"
    records = extract_frames(synth.root / "seq", out)
    assert [r["frame"] for r in records] == ["000000", "000002"]  # ids keep the position
    skipped = read_json(out / FRAMES_JSON)["skipped"]
    assert skipped == [{"file": str(bad), "source_index": 1,
                        "reason": "it is a text file, not an image"}]


def test_folder_of_unreadable_images_is_an_error(synth, tmp_path: Path) -> None:
    synth.corrupt("seq/0.png")
    (synth.root / "seq" / "1.jpg").write_bytes(b"")
    out = tmp_path / "frames"
    with pytest.raises(FrameError, match=r"seq: none of its 2 images can be read"):
        extract_frames(synth.root / "seq", out)
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize(("content", "reason"), [
    (b"", "the file is empty (0 bytes)"),
    (b"just some notes\n", "it is a text file, not a video"),
    (bytes(range(256)) * 8, "not a readable video (corrupt, truncated or unsupported format)"),
])
def test_unreadable_video_says_what_it_is(tmp_path: Path, content: bytes, reason: str) -> None:
    bad = tmp_path / "clip.mp4"
    bad.write_bytes(content)
    with pytest.raises(FrameError, match=re.escape(f"{bad}: OpenCV cannot open this video: "
                                                   f"{reason}; re-encode it")):
        extract_frames(bad, tmp_path / "frames")


def test_truncated_video_is_a_clear_error(synth, tmp_path: Path) -> None:
    video = synth.video("long.mp4", n_frames=12)
    data = video.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])  # the index OpenCV's writer puts last is gone
    with pytest.raises(FrameError, match=re.escape(
            f"{cut}: OpenCV cannot open this video: not a readable video (corrupt, truncated "
            "or unsupported format)")):
        extract_frames(cut, tmp_path / "frames")
    assert not (tmp_path / "frames").exists()


def test_a_header_that_lies_is_not_believed(synth, tmp_path: Path) -> None:
    from icon.bench.robust import lie_about_avi

    video = lie_about_avi(synth.video("liar.avi", n_frames=4, fourcc="MJPG"), frames=500,
                          fps=100_000)
    records = extract_frames(video, tmp_path / "frames", fps=5.0)
    index = read_json(tmp_path / "frames" / FRAMES_JSON)
    assert index["source_fps"] is None  # 100000 frames/s is not plausible
    assert len(records) >= 1 and index["notes"] == [
        "decoded 4 of the 500 frames the file claims (truncated, or its header is wrong)"]


def test_existing_output_replaced_on_success_kept_on_failure(synth, tmp_path: Path) -> None:
    out = tmp_path / "frames"
    out.mkdir()
    (out / "stale.png").write_bytes(b"old")
    with pytest.raises(FrameError):
        extract_frames(synth.corrupt("bad.mp4"), out)
    assert (out / "stale.png").read_bytes() == b"old"  # untouched by the failed run
    extract_frames(synth.video(n_frames=2), out)
    assert sorted(p.name for p in out.iterdir()) == ["000000.png", "000001.png", FRAMES_JSON]
    assert leftovers(tmp_path) == []


def test_missing_source_and_non_media(synth, tmp_path: Path) -> None:
    with pytest.raises(FrameError, match="no such file or folder"):
        extract_frames(tmp_path / "nope.mp4", tmp_path / "f")
    (synth.root / "empty").mkdir()
    with pytest.raises(FrameError, match="folder holds no images"):
        extract_frames(synth.root / "empty", tmp_path / "f")
    with pytest.raises(FrameError, match="not a video"):
        extract_frames(synth.corrupt("notes.txt"), tmp_path / "f")


@pytest.mark.parametrize("kwargs", [{"stride": 0}, {"fps": 0}, {"max_frames": 0},
                                    {"max_side": 0}])
def test_bad_arguments(synth, tmp_path: Path, kwargs) -> None:
    with pytest.raises(ValueError):
        extract_frames(synth.video(n_frames=1), tmp_path / "f", **kwargs)


def test_frame_id_is_zero_padded() -> None:
    assert frame_id(12) == "000012"
