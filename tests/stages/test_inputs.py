"""Subject discovery in an input folder."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from icon.stages.inputs import SUBJECT_PATTERN, InputError, discover_subjects, sanitize_name


def touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def test_one_subject_per_video_image_folder_and_image(tmp_path: Path) -> None:
    touch(tmp_path / "walk.mp4")
    touch(tmp_path / "SPIN.MOV")  # extensions are case-insensitive
    touch(tmp_path / "dance.gif")
    touch(tmp_path / "pose" / "0001.png")
    touch(tmp_path / "pose" / "0002.JPG")
    touch(tmp_path / "still.jpeg")
    subjects = discover_subjects(tmp_path)
    assert list(subjects) == ["SPIN", "dance", "pose", "still", "walk"]  # sorted
    kinds = {name: s.kind for name, s in subjects.items()}
    assert kinds == {"SPIN": "video", "dance": "video", "pose": "images", "still": "image",
                     "walk": "video"}
    assert subjects["pose"].path == tmp_path / "pose"
    assert subjects["walk"].path == tmp_path / "walk.mp4"


def test_ignores_hidden_unknown_and_imageless_entries(tmp_path: Path) -> None:
    touch(tmp_path / "a.mp4")
    touch(tmp_path / ".hidden.mp4")
    touch(tmp_path / "notes.txt")
    touch(tmp_path / "docs" / "readme.md")  # a folder without images is no subject
    touch(tmp_path / ".cache" / "x.png")
    assert list(discover_subjects(tmp_path)) == ["a"]


def test_names_are_sanitised_to_wildcard_safe(tmp_path: Path) -> None:
    touch(tmp_path / "my clip (1).mp4")
    touch(tmp_path / "ok_name-2.v1.mkv")
    subjects = discover_subjects(tmp_path)
    assert set(subjects) == {"my_clip__1_", "ok_name-2.v1"}
    assert all(re.fullmatch(SUBJECT_PATTERN, name) for name in subjects)
    assert sanitize_name("é/ü") == "___"


@pytest.mark.parametrize("first, second", [("a.mp4", "a/0.png"), ("a b.mp4", "a_b.mov"),
                                           ("a.mp4", "a.png")])
def test_name_collision_names_both_paths(tmp_path: Path, first: str, second: str) -> None:
    touch(tmp_path / first)
    touch(tmp_path / second)
    with pytest.raises(InputError) as info:
        discover_subjects(tmp_path)
    message = str(info.value)
    assert str(tmp_path / first) in message
    assert str(tmp_path / Path(second).parts[0]) in message
    assert "rename" in message


def test_missing_folder_says_what_is_expected(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist.*expected one video file"):
        discover_subjects(tmp_path / "nope")


def test_file_instead_of_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is not a folder"):
        discover_subjects(touch(tmp_path / "a.mp4"))


def test_empty_folder_says_what_is_expected(tmp_path: Path) -> None:
    touch(tmp_path / "notes.txt")
    with pytest.raises(InputError, match="holds no subjects.*sub-folder of images"):
        discover_subjects(tmp_path)
