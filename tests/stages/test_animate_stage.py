"""Stage animate: an avatar driven by a filmed subject's motion (icon.stages.animate), on a
tiny avatar and a 4-frame subject."""

from __future__ import annotations

import dataclasses
import shutil

import cv2
import numpy as np
import pytest
from avatar_helpers import FRAME_STEP_S, write_filmed_subject, write_tiny_avatar

from icon.avatar.animate import load_avatar, pose_avatar
from icon.avatar.export import pose_glb_skin, read_rigged_glb, validate_glb
from icon.avatar.retarget import retarget_motion
from icon.body.model import BodyParams
from icon.io import read_json, write_json
from icon.render.camera import GLTF_FROM_BODY
from icon.stages import animate as stage

RESOLUTION = 40
#: every influence kept: the GLB's skin is then the avatar's own, exactly
SETTINGS = {"resolution": RESOLUTION, "size": 96, "influences": 104, "smooth_sigma": 1.0}


@pytest.fixture(scope="module")
def inputs(body, tmp_path_factory):
    root = tmp_path_factory.mktemp("animate_in")
    return (write_tiny_avatar(body, root / "alice" / "avatar", RESOLUTION),
            write_filmed_subject(body, root / "bob"))


@pytest.fixture(scope="module")
def animated(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("animate_out") / "animated"
    return out, stage.animate_avatar(*inputs, out, SETTINGS)


def test_writes_the_video_the_glb_and_a_record(animated):
    out, record = animated
    assert sorted(p.name for p in out.iterdir()) == sorted(stage.ANIMATE_FILES)
    assert read_json(out / stage.MOTION_RECORD) == record
    assert record["frames"] == ["000000", "000001", "000002", "000003"]
    assert record["source"] == stage.SOURCE_REFINE
    assert record["fps"] == pytest.approx(1.0 / FRAME_STEP_S)  # the frames' own rate
    assert record["travel_m"] > 0.01  # the crops slid to the right
    assert record["glb_first_frame_mm"]["max"] < 0.1
    video = cv2.VideoCapture(str(out / stage.MOTION_MP4))
    frames = []
    while True:
        ok, frame = video.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 4 and frames[0].shape == (96, 96, 3)
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(5.0)
    assert (frames[0] < 200).any()  # the avatar is in the picture


def test_glb_first_frame_is_the_avatar_posed_by_the_first_motion_frame(body, inputs, animated):
    out, _ = animated
    path = out / stage.MOTION_GLB
    validate_glb(path)
    data = read_rigged_glb(path)
    animation = data["animation"]
    assert animation.frames == 4
    assert np.allclose(animation.times, FRAME_STEP_S * np.arange(4), atol=1e-6)
    avatar = load_avatar(inputs[0] / "avatar.pt")
    filmed, _, _ = stage.read_filmed_motion(inputs[1], body)
    poses = retarget_motion(filmed, body, avatar.body_shape[0], SETTINGS["smooth_sigma"])
    for k in (0, 3):
        frame = BodyParams(*(x[k:k + 1] for x in dataclasses.astuple(poses)))
        posed = pose_avatar(avatar, body, frame, resolution=RESOLUTION)
        glb = pose_glb_skin(data, *animation.frame(k))
        assert np.abs(glb - posed.vertices @ GLTF_FROM_BODY.T).max() < 1e-4


def test_fitted_bodies_stand_in_for_missing_refined_ones(body, inputs, tmp_path):
    motion = tmp_path / "bob"
    shutil.copytree(inputs[1], motion)
    shutil.rmtree(motion / "refine" / "000002")
    filmed, source, fps = stage.read_filmed_motion(motion, body)
    assert source == stage.SOURCE_FIT and fps == pytest.approx(5.0)
    refined, _, _ = stage.read_filmed_motion(inputs[1], body)
    assert np.allclose(filmed.params.body_pose.numpy(), refined.params.body_pose.numpy())
    shutil.rmtree(motion / "segment")
    (motion / "frames" / "frames.json").unlink()
    filmed, _, fps = stage.read_filmed_motion(motion, body)
    assert filmed.crops is None and fps is None


def _broken(tmp_path, inputs, what):
    avatar, motion = tmp_path / "a" / "avatar", tmp_path / "b"
    shutil.copytree(inputs[0], avatar)
    shutil.copytree(inputs[1], motion)
    if what == "no avatar.pt":
        (avatar / "avatar.pt").unlink()
    elif what == "truncated avatar.pt":
        (avatar / "avatar.pt").write_bytes((inputs[0] / "avatar.pt").read_bytes()[:100])
    elif what == "no fit":
        shutil.rmtree(motion / "fit")
    elif what == "one frame":
        write_json(motion / "fit" / "index.json", {"fitted": ["000000"],
                                                   "error": None})
    elif what == "missing body":
        shutil.rmtree(motion / "refine")
        (motion / "fit" / "000001.npz").unlink()
    return avatar, motion


@pytest.mark.parametrize("what, message", [
    ("no avatar.pt", r"avatar\.pt: no such file; --avatar must be the avatar stage's folder"),
    ("truncated avatar.pt", r"avatar\.pt: not a whole avatar .*; rebuild it: snakemake"),
    ("no fit", r"fit/index\.json: no such file, so .* has no fitted bodies; --motion must be"),
    ("one frame", r"1 fitted frame\(s\); a motion needs at least 2"),
    ("missing body", r"000001\.npz: no such file, though .* lists its frame as fitted"),
])
def test_bad_inputs_name_the_file_and_the_fix(tmp_path, inputs, what, message):
    avatar, motion = _broken(tmp_path, inputs, what)
    with pytest.raises(stage.MotionInputError, match=message):
        stage.animate_avatar(avatar, motion, tmp_path / "out", SETTINGS)
    assert not (tmp_path / "out").exists()


def test_settings_and_default_folder(tmp_path):
    assert stage.default_out_dir("results/alice/avatar", "results/bob") == \
        stage.Path("results/alice/animated/bob")
    with pytest.raises(ValueError, match="fps"):
        stage.AnimateSettings(fps=0.0)
    with pytest.raises(ValueError, match="unknown animate setting"):
        stage.animate_avatar(tmp_path, tmp_path, tmp_path / "o", {"speed": 2})
