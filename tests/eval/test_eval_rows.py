"""Row bookkeeping of the evaluation (stand-in frames and producers), and one tiny real run."""

from __future__ import annotations

import numpy as np
import pytest

import icon.eval.evaluate as ev


def _sphere(radius: float):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _fake_frame(body, split, index, seed=0):
    v, f = _sphere(1.0)
    return ev.TestFrame(split, index, None, None, None, v, f, None, None, None, None)


def _exact(frame, models):
    return frame.gt_vertices, frame.gt_faces


def _bigger(frame, models):
    return _sphere(1.01)


def _flaky(frame, models):
    if frame.split == "test-nfp":
        raise ev.Unavailable("no landmarks")
    return _exact(frame, models)


def _count_frames(frames, models):
    for frame in frames:
        frame.cache["split_size"] = len(frames)


def _prepared(frame, models):
    assert frame.cache["split_size"] == 2  # prepare saw the whole split first
    return _exact(frame, models)


def _no_weights(frame, models):
    raise FileNotFoundError("x.pt: no implicit-function checkpoint; train one")


def test_rows_are_produced_averaged_skipped_or_marked_missing(monkeypatch):
    monkeypatch.setattr(ev, "make_test_frame", _fake_frame)
    monkeypatch.setattr(ev, "ROWS", (
        ev.RowSpec("exact", "Exact", "the ground truth", _exact),
        ev.RowSpec("bigger", "Bigger", "1 cm bigger", _bigger),
        ev.RowSpec("flaky", "Flaky", "fp only", _flaky),
        ev.RowSpec("absent", "Absent", "needs weights", _no_weights),
        ev.RowSpec("prepared", "Prepared", "split-wise first", _prepared,
                   prepare=_count_frames)))
    table = ev.evaluate(ev.EvalSettings(subjects=2, samples=10_000, normal_size=64),
                        body=object())
    exact, bigger, flaky, absent, prepared = table.rows
    assert prepared.frames["all"] == 4
    assert exact.produced and exact.value("all", "chamfer_cm") == pytest.approx(0, abs=1e-4)
    assert exact.value("test-nfp", "normal") == pytest.approx(0, abs=1e-9)
    assert exact.frames == {"test-fp": 2, "test-nfp": 2, "all": 4}
    assert bigger.value("test-fp", "chamfer_cm") == pytest.approx(1.0, abs=0.05)
    assert flaky.produced and flaky.frames == {"test-fp": 2, "test-nfp": 0, "all": 2}
    assert flaky.value("test-nfp", "chamfer_cm") is None and "no landmarks" in flaky.how
    assert not absent.produced and absent.missing == "x.pt: no implicit-function checkpoint"
    assert not absent.figures


def test_unknown_rows_are_refused():
    with pytest.raises(ValueError, match="unknown rows"):
        ev.EvalSettings(rows=("ours", "nonsense"))


def test_a_tiny_real_evaluation(body, tmp_path):
    """One subject per split, low resolution, the rows without a learned body fit."""
    s = ev.EvalSettings(subjects=1, resolution=64, samples=10_000, normal_size=64,
                        rows=("body_gt", "ours_gt_body"))
    table = ev.evaluate(s, body=body, mesh_dir=tmp_path)
    gt, ours = table.rows
    assert gt.produced and ours.produced
    # the clothed person is bigger than the naked body; the reconstruction is closer
    assert 0.5 < gt.value("all", "chamfer_cm") < 10
    assert ours.value("all", "chamfer_cm") < gt.value("all", "chamfer_cm")
    assert (tmp_path / "test-nfp_0_ours_gt_body.npz").is_file()
    assert ev.summary(table)["body_only_chamfer_nfp"] == round(gt.value("test-nfp",
                                                                        "chamfer_cm"), 3)


def test_the_icp_rows_align_both_ways_so_a_wrong_mesh_does_not_shrink_onto_the_truth():
    """A mesh that is the truth (a sphere) plus a limb the truth does not have, shifted:
    one-way similarity ICP would shrink it into the sphere to hide the limb; the rows'
    two-way ICP keeps its size and ends nearer the truth than where it started."""
    import trimesh

    from icon.metrics.surface import surface_metrics

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    limb = trimesh.creation.cylinder(radius=0.05, height=0.5)
    limb.apply_translation((0.0, 0.0, 0.5))
    wrong = trimesh.util.concatenate([sphere, limb])
    start = np.asarray(wrong.vertices) + (0.05, 0.0, 0.0)
    frame = ev.TestFrame("val", 0, None, None, None, np.asarray(sphere.vertices),
                         np.asarray(sphere.faces), None, None, None, None)
    aligned = ev._icp(frame, start, np.asarray(wrong.faces))
    gt = (frame.gt_vertices, frame.gt_faces)
    before = surface_metrics(gt, (start, wrong.faces)).chamfer_cm
    after = surface_metrics(gt, (aligned, wrong.faces)).chamfer_cm
    assert after < before
    size = np.ptp(aligned[: len(sphere.vertices)], axis=0).mean() / 0.6
    assert 0.9 < size < 1.1
    # what the one-way fit does with it: shrinks it and ends further than it started
    from icon.metrics.align import SimilarityTransform, icp_align

    oneway, t = icp_align(start, *gt, with_scale=True, init=SimilarityTransform.identity())
    assert t.scale < size - 0.03
    assert surface_metrics(gt, (oneway, wrong.faces)).chamfer_cm > before
