"""The bad-input corpus of ``python -m icon.bench robust``, through the frames and segment
stages: every case fails with its message or goes through with what happened recorded."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from icon.bench import robust
from icon.io import read_json
from icon.segment import create_segmenter
from icon.stages.frames import FrameError, extract_frames
from icon.stages.inputs import discover_subjects
from icon.stages.segment import segment_frames

pytestmark = pytest.mark.slow  # renders a person, runs MediaPipe on every case

#: corpus error cases that show only after the segment stage (no person in any frame)
NO_PERSON = {"no_person", "tiny_person"}


@pytest.fixture(scope="module")
def person() -> tuple[np.ndarray, np.ndarray]:
    return robust.make_person()


def test_every_input_case_fails_clearly_or_goes_through(person, tmp_path: Path) -> None:
    rgb, mask = person
    folder = tmp_path / "input"
    cases = robust.write_input_corpus(folder, rgb, mask, tmp_path / "elsewhere")
    subjects = discover_subjects(folder)
    assert len(cases) >= 22 and {c.name for c in cases} <= set(subjects)
    segmenter_warm = create_segmenter()  # MediaPipe loads once for the whole corpus
    segmenter_warm.close()
    for case in cases:
        out = tmp_path / "results" / case.name
        try:
            extract_frames(subjects[case.name].path, out / "frames", max_frames=3,
                           max_side=1024)
        except FrameError as exc:
            assert case.expect == "error" and case.name not in NO_PERSON, (case.name, exc)
            assert re.search(case.needle, str(exc)), (case.name, str(exc))
            assert not (out / "frames").exists()  # nothing half-written
            continue
        index = segment_frames(out / "frames", out / "segment", size=128)
        if case.name in NO_PERSON:
            assert index["all_skipped"], case.name
            assert all(re.search(case.needle, f["reason"]) for f in index["frames"])
            continue
        assert case.expect == "through", f"{case.name} should have failed"
        assert index["n_kept"] == index["n_frames"] >= 1, (case.name, index["frames"])
        if case.check is not None:
            problem = case.check(out)
            # the checks read landmarks.json only through _landmarks, not called here
            assert problem is None, (case.name, problem)


def test_lying_header_is_rewritten(tmp_path: Path) -> None:
    import cv2

    frames = [np.full((48, 64, 3), 40 * i, np.uint8) for i in range(3)]
    video = robust.write_video(tmp_path / "v.avi", frames, fourcc="MJPG")
    robust.lie_about_avi(video, frames=500, fps=240)
    capture = cv2.VideoCapture(str(video))
    assert capture.get(cv2.CAP_PROP_FRAME_COUNT) == 500 and capture.get(cv2.CAP_PROP_FPS) == 240
    capture.release()
    records = extract_frames(video, tmp_path / "frames")
    assert len(records) == 3
    assert read_json(tmp_path / "frames" / "frames.json")["notes"] == [
        "decoded 3 of the 500 frames the file claims (truncated, or its header is wrong)"]
