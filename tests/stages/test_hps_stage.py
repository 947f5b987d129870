"""Stages landmarks and fit_body: outputs, user parameters, failures (fit core faked)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from icon.body.keypoints import MEDIAPIPE33
from icon.hps.observe import REASON_NO_LANDMARKS
from icon.io import read_image, read_json, write_image, write_json
from icon.stages.hps import (
    DERIVED_SHAPES,
    FIT_INDEX,
    OVERLAY_SUFFIX,
    PARAM_SHAPES,
    SHAPE_FILE,
    FitError,
    ParamsFileError,
    detect_subject_landmarks,
    fit_subject,
    read_fit_params,
)

SIZE = 64
DIVERGED = "diverged: test"


def body_render(body, size: int, yaw: float = 0.0) -> tuple[np.ndarray, object, np.ndarray]:
    """(size, size, 4) RGBA of the bare body (alpha = body), its camera and (33, 2)
    MediaPipe-33 keypoints in pixels."""
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster, shade

    params = body.default_params(1)
    params.global_orient[0, 2] = yaw
    with torch.no_grad():
        out = body(params)
        keypoints = body.keypoints(out, "mediapipe33")[0].double().numpy()
    vertices = out.vertices[0].double().numpy()
    camera = OrthoCamera.fit(vertices, image_size=size, margin=0.1)
    maps = RayCaster(vertices, body.faces.numpy(), size).render("front", camera)
    rgb = shade(maps, np.full((size, size, 3), 0.7, np.float32), background=(0.3, 0.3, 0.3))
    alpha = np.where(maps.mask, 255, 0).astype(np.uint8)
    return np.dstack([rgb, alpha]), camera, camera.to_pixels(keypoints)


def write_segment_dir(root: Path, crops: dict[str, np.ndarray]) -> Path:
    """A minimal segment-stage folder: the crops and an index listing them as kept."""
    root.mkdir(parents=True)
    for frame, rgba in crops.items():
        write_image(root / f"{frame}.png", rgba)
    size = next(iter(crops.values())).shape[0] if crops else SIZE
    write_json(root / "index.json", {"size": size, "kept": list(crops),
                                     "frames": [{"frame": f, "kept": True} for f in crops]})
    return root


def write_landmarks(path: Path, size: int, marks: dict[str, np.ndarray | None]) -> Path:
    """A landmarks file as detect_subject_landmarks writes it (2D only matter here)."""
    from icon.hps.landmarks import Landmarks

    frames = []
    for frame, px in marks.items():
        lm = None if px is None else Landmarks(px, np.ones(33), np.full(33, np.nan),
                                               np.zeros((33, 3)))
        frames.append({"frame": frame, "ok": lm is not None,
                       "reason": None if lm else REASON_NO_LANDMARKS,
                       "landmarks": None if lm is None else lm.as_dict()})
    write_json(path, {"size": size, "frames": frames})
    return path


class FakeFit:
    """Stands in for icon.hps.fit.fit_frames: the rest-pose body and its fitted camera,
    with ``global_orient`` set to the frame's position so outputs differ; frames listed
    in ``diverge`` (by position in the call) come back ok=False."""

    def __init__(self, diverge: tuple[int, ...] = ()) -> None:
        self.diverge = diverge
        self.calls: list[dict] = []

    def __call__(self, body, observations, *, video, settings=None):
        from icon.hps.fit import FitResult
        from icon.render.camera import OrthoCamera

        self.calls.append({"n": len(observations), "video": video, "settings": settings,
                           "sizes": [o.size for o in observations],
                           "mask_px": [int(o.mask.sum()) for o in observations]})
        results = []
        for i, obs in enumerate(observations):
            params = body.default_params(1)
            params.global_orient[0, 2] = 0.1 * i
            with torch.no_grad():
                vertices = body(params).vertices[0].double().numpy()
            camera = OrthoCamera.fit(vertices, image_size=obs.size, margin=0.1)
            ok = i not in self.diverge
            results.append(FitResult(params=params, camera=camera,
                                     losses={"keypoints": 0.5, "total": 1.25}, ok=ok,
                                     reason=None if ok else DIVERGED))
        return results


@pytest.fixture
def fake_fit(monkeypatch) -> FakeFit:
    fake = FakeFit()
    monkeypatch.setattr("icon.hps.fit.fit_frames", fake)
    return fake


@pytest.fixture(scope="module")
def person(body) -> tuple[np.ndarray, np.ndarray]:
    rgba, _, keypoints_px = body_render(body, SIZE)
    return rgba, keypoints_px


@pytest.fixture
def subject(tmp_path: Path, person) -> tuple[Path, Path]:
    """Four kept frames; the third has no landmarks."""
    rgba, px = person
    frames = ["000000", "000001", "000002", "000003"]
    segment = write_segment_dir(tmp_path / "demo" / "segment", dict.fromkeys(frames, rgba))
    marks = {f: (None if f == "000002" else px) for f in frames}
    return segment, write_landmarks(tmp_path / "demo" / "landmarks.json", SIZE, marks)


def test_fit_subject_writes_every_output(tmp_path, body, subject, fake_fit) -> None:
    segment, landmarks = subject
    fake_fit.diverge = (1,)  # the second frame fitted: 000001
    out = tmp_path / "demo" / "fit"
    index = fit_subject(segment, landmarks, out, settings={"iterations": 7}, body=body)

    (call,) = fake_fit.calls
    assert call["n"] == 3 and call["video"] is True  # default for > 1 frame
    assert call["settings"].iterations == 7 and call["sizes"] == [SIZE] * 3
    assert call["mask_px"][0] == int((person_alpha(segment) > 127).sum())

    assert index == read_json(out / FIT_INDEX)
    assert index["fitted"] == ["000000", "000003"]
    by_frame = {r["frame"]: r for r in index["frames"]}
    assert by_frame["000001"]["ok"] is False and by_frame["000001"]["reason"] == DIVERGED
    assert by_frame["000002"]["reason"] == REASON_NO_LANDMARKS
    assert by_frame["000000"]["source"] == "fit" and by_frame["000000"]["reason"] is None
    assert index["settings"]["iterations"] == 7 and index["video"] is True

    dims = {"S": body.num_shape, "J": body.num_joints}
    for frame in ("000001", "000002"):
        assert not list(out.glob(f"{frame}*"))
    for frame in index["fitted"]:
        npz = np.load(out / f"{frame}.npz")
        assert set(npz.files) == set(PARAM_SHAPES) | set(DERIVED_SHAPES)
        for key, spec in {**PARAM_SHAPES, **DERIVED_SHAPES}.items():
            assert npz[key].shape == tuple(dims.get(d, d) for d in spec), key
        assert int(npz["image_size"]) == SIZE
        doc = read_json(out / f"{frame}.json")
        assert doc["losses"] == {"keypoints": 0.5, "total": 1.25} and doc["source"] == "fit"
        np.testing.assert_allclose(doc["body_pose"], npz["body_pose"])
        # the fake fit's camera frames the same body as the crop: keypoints land on it
        assert by_frame[frame]["median_keypoint_error_px"] < 2.0
        import trimesh

        mesh = trimesh.load(out / f"{frame}.ply", process=False)
        assert mesh.vertices.shape == (body.num_vertices, 3)
        overlay = read_image(out / f"{frame}{OVERLAY_SUFFIX}")
        assert overlay.shape == (SIZE, SIZE, 3)
        crop = read_image(segment / f"{frame}.png")
        assert np.abs(overlay.astype(int) - crop).sum(-1)[person_alpha(segment) > 0].mean() > 20
    np.testing.assert_allclose(np.load(out / "000003.npz")["global_orient"], [0.0, 0.0, 0.2],
                               atol=1e-6)  # the third observation's result
    shape = read_json(out / SHAPE_FILE)
    assert shape["shape_names"] == list(body.shape_names) and shape["shared"] is True
    assert len(shape["shape"]) == body.num_shape
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temp left

    from icon.stages.preview import fit_contact_sheet

    sheet = read_image(fit_contact_sheet(out, tmp_path / "sheet.png", tile=32))
    assert sheet.shape == (32, 4 * 32, 3)


def person_alpha(segment: Path) -> np.ndarray:
    return read_image(segment / "000000.png", keep_alpha=True)[..., 3]


def test_one_frame_is_not_a_video(tmp_path, body, person, fake_fit) -> None:
    rgba, px = person
    segment = write_segment_dir(tmp_path / "s" / "segment", {"000005": rgba})
    landmarks = write_landmarks(tmp_path / "s" / "landmarks.json", SIZE, {"000005": px})
    index = fit_subject(segment, landmarks, tmp_path / "s" / "fit", body=body)
    assert fake_fit.calls[0]["video"] is False and index["video"] is False
    assert index["fitted"] == ["000005"]


@pytest.mark.parametrize("ext", [".json", ".npz"])
def test_user_parameters_replace_the_fit(tmp_path, body, subject, fake_fit, ext) -> None:
    segment, landmarks = subject
    first = fit_subject(segment, landmarks, tmp_path / "first", body=body)
    assert first["fitted"] == ["000000", "000001", "000003"]
    user = tmp_path / "user"
    user.mkdir()
    arrays = dict(np.load(tmp_path / "first" / "000001.npz"))
    arrays["global_orient"] = np.array([0.0, 0.0, 0.7], np.float32)
    arrays["camera_scale"] = arrays["camera_scale"] * 0.5
    arrays["image_size"] = np.int64(512)  # NDC does not depend on it
    for frame in ("000001", "000002"):  # 000002 has no landmarks: the user's fill in
        if ext == ".json":
            write_json(user / f"{frame}.json", {k: v.tolist() for k, v in arrays.items()})
        else:
            np.savez(user / f"{frame}.npz", **arrays)

    index = fit_subject(segment, landmarks, tmp_path / "fit", params_dir=user, body=body)
    assert fake_fit.calls[-1]["n"] == 2  # 000000 and 000003 only
    assert index["fitted"] == ["000000", "000001", "000002", "000003"]
    sources = {r["frame"]: r["source"] for r in index["frames"]}
    assert sources == {"000000": "fit", "000001": "user", "000002": "user", "000003": "fit"}
    out = np.load(tmp_path / "fit" / "000001.npz")
    np.testing.assert_allclose(out["global_orient"], [0.0, 0.0, 0.7], atol=1e-6)
    np.testing.assert_allclose(out["camera_scale"], arrays["camera_scale"])
    assert int(out["image_size"]) == SIZE  # rendered at the crop size
    assert read_json(tmp_path / "fit" / "000002.json")["losses"] is None
    assert read_json(tmp_path / "fit" / SHAPE_FILE)["shared"] is True


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("transl"), "missing key 'transl'"),
    (lambda a: a.update(body_pose=np.zeros((3, 3))), r"'body_pose' has shape \(3, 3\)"),
    (lambda a: a.update(camera_rotation=2 * np.eye(3)), "not a rotation matrix"),
    (lambda a: a.update(shape=np.full(6, 3.0)), "'shape' must lie in"),
    (lambda a: a.update(camera_scale=np.float64(np.nan)), "non-finite"),
])
def test_bad_user_file_is_named(tmp_path, body, subject, fake_fit, change, message) -> None:
    segment, landmarks = subject
    fit_subject(segment, landmarks, tmp_path / "first", body=body)
    arrays = dict(np.load(tmp_path / "first" / "000003.npz"))
    change(arrays)
    user = tmp_path / "user"
    user.mkdir()
    bad = user / "000003.json"
    write_json(bad, {k: np.asarray(v).tolist() for k, v in arrays.items()})
    with pytest.raises(ParamsFileError, match=message) as info:
        fit_subject(segment, landmarks, tmp_path / "fit", params_dir=user, body=body)
    assert str(bad) in str(info.value)
    assert not (tmp_path / "fit").exists()


def test_unreadable_user_file_is_named(tmp_path, body, subject) -> None:
    segment, landmarks = subject
    user = tmp_path / "user"
    user.mkdir()
    (user / "000000.npz").write_bytes(b"not a zip")
    with pytest.raises(ParamsFileError, match=f"{user / '000000.npz'}: not a readable"):
        fit_subject(segment, landmarks, tmp_path / "fit", params_dir=user, body=body)


def test_read_fit_params_round_trips_an_output(tmp_path, body, subject, fake_fit) -> None:
    segment, landmarks = subject
    fit_subject(segment, landmarks, tmp_path / "fit", body=body)
    for ext in (".npz", ".json"):
        params, camera = read_fit_params(tmp_path / "fit" / f"000003{ext}", body)
        assert params.batch_size == 1 and camera.image_size == SIZE
        np.testing.assert_allclose(params.global_orient[0].numpy(), [0, 0, 0.2], atol=1e-6)


def test_no_landmarks_anywhere_is_a_fit_error(tmp_path, body, person, fake_fit) -> None:
    rgba, _ = person
    segment = write_segment_dir(tmp_path / "walk" / "segment", {"000000": rgba,
                                                                "000001": rgba})
    landmarks = write_landmarks(tmp_path / "walk" / "landmarks.json", SIZE,
                                {"000000": None, "000001": None})
    with pytest.raises(FitError, match="no landmarks in any of its 2 kept frames") as info:
        fit_subject(segment, landmarks, tmp_path / "walk" / "fit", body=body)
    assert str(tmp_path / "walk") in str(info.value)
    assert not (tmp_path / "walk" / "fit").exists() and not fake_fit.calls


def test_every_fit_diverged_is_a_fit_error(tmp_path, body, subject, fake_fit) -> None:
    segment, landmarks = subject
    fake_fit.diverge = (0, 1, 2)
    with pytest.raises(FitError, match=f"every fit diverged .*000003: {DIVERGED}") as info:
        fit_subject(segment, landmarks, tmp_path / "fit", body=body)
    assert str(segment.parent) in str(info.value)
    assert not (tmp_path / "fit").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".fit")]


def test_unknown_setting_and_mismatched_inputs(tmp_path, body, subject, person) -> None:
    segment, landmarks = subject
    with pytest.raises(ValueError, match="unknown fit setting.*w_keypoint .*known: iterations"):
        fit_subject(segment, landmarks, tmp_path / "fit", settings={"w_keypoint": 1},
                    body=body)
    other = write_landmarks(tmp_path / "other.json", SIZE, {"000000": person[1]})
    with pytest.raises(ValueError, match="rerun the landmarks stage"):
        fit_subject(segment, other, tmp_path / "fit", body=body)


def test_detect_subject_landmarks_records_frames_without_a_person(tmp_path, body) -> None:
    from icon.hps.landmarks import Landmarks

    size = 256
    rgba, _, keypoints_px = body_render(body, size)
    blank = np.zeros_like(rgba)
    segment = write_segment_dir(tmp_path / "segment", {"000000": rgba, "000001": blank})
    out = tmp_path / "landmarks.json"
    result = detect_subject_landmarks(segment, out)
    assert result == read_json(out)
    assert result["size"] == size and result["n_frames"] == 2 and result["n_detected"] == 1
    assert len(result["names"]) == 33
    person, empty = result["frames"]
    assert person["ok"] and person["reason"] is None
    assert not empty["ok"] and empty["reason"] == REASON_NO_LANDMARKS
    assert empty["landmarks"] is None
    marks = Landmarks.from_dict(person["landmarks"])
    left, right = (MEDIAPIPE33.index(f"{side}_wrist") for side in ("left", "right"))
    assert marks.keypoints_px[left, 0] > marks.keypoints_px[right, 0]  # left on the right
    assert np.median(np.linalg.norm(marks.keypoints_px - keypoints_px, axis=1)) < 10.0


def test_subject_without_kept_frames_is_a_fit_error(tmp_path, body, fake_fit) -> None:
    segment = write_segment_dir(tmp_path / "gray" / "segment", {})
    landmarks = write_landmarks(tmp_path / "gray" / "landmarks.json", SIZE, {})
    with pytest.raises(FitError, match="the segment stage kept no frame"):
        fit_subject(segment, landmarks, tmp_path / "gray" / "fit", body=body)
    assert not (tmp_path / "gray" / "fit").exists()
