"""The throughput bench's pieces: distinct inputs, job counts, per-rule seconds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from icon.bench.throughput import job_seconds, job_total, stage_seconds, variants


def test_variants_are_distinct_frames_of_the_person() -> None:
    person = np.zeros((64, 64, 3), np.uint8)
    person[8:56, 24:40] = (200, 120, 90)
    mask = person.any(-1)
    frames = variants(person, mask, 6)
    assert len(frames) == 6 and all(f.shape == person.shape for f in frames)
    digests = {f.tobytes() for f in frames}
    assert len(digests) == 6
    assert all((f == (200, 120, 90)).all(-1).sum() > 0.5 * mask.sum() for f in frames)


def test_job_total_counts_finished_jobs_but_the_aggregate() -> None:
    output = ("Finished jobid: 3 (Rule: observe)\nFinished jobid: 2 (Rule: observe)\n"
              "Finished jobid: 7 (Rule: meshes)\nFinished jobid: 0 (Rule: all)\n")
    assert job_total(output) == 3


def test_job_seconds_sums_the_benchmark_files(tmp_path: Path) -> None:
    header = "s\th:m:s\tmax_rss\n"
    for rule, name, seconds in (("observe", "a", 4.5), ("observe", "b", 1.0),
                                ("meshes", "a", 2.25), ("meshes", "b", 3.0)):
        path = tmp_path / "benchmarks" / rule / f"{name}.tsv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"{header}{seconds}\t0:00:04\t100\n")
    assert job_seconds(tmp_path) == {"observe": 5.5, "meshes": 5.2}


def test_stage_seconds_sums_the_stage_records(tmp_path: Path) -> None:
    from icon.io import write_json

    for job, subject, stages in (
            ("observe", "a", {"fit_body": 4.5, "frames": 0.25}),
            ("observe", "b", {"fit_body": 1.0}),
            ("meshes", "a", {"refine": 2.0, "clean": 0.5})):
        write_json(tmp_path / "logs" / job / f"{subject}.json",
                   {"stages": {k: {"runs": 1, "restored": 0, "seconds": v}
                               for k, v in stages.items()}})
    (tmp_path / "logs" / "observe" / "a.log").write_text("not a record")
    assert stage_seconds(tmp_path) == {"fit_body": 5.5, "frames": 0.2, "refine": 2.0,
                                       "clean": 0.5}
