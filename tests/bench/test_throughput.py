"""The throughput bench's pieces: distinct inputs, job counts, per-rule seconds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from icon.bench.throughput import job_total, stage_seconds, variants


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
    output = ("Finished jobid: 3 (Rule: frames)\nFinished jobid: 2 (Rule: segment)\n"
              "Finished jobid: 7 (Rule: fit_body)\nFinished jobid: 0 (Rule: all)\n")
    assert job_total(output) == 3


def test_stage_seconds_sums_the_benchmark_files(tmp_path: Path) -> None:
    header = "s\th:m:s\tmax_rss\n"
    for rule, name, seconds in (("fit_body", "a", 4.5), ("fit_body", "b", 1.0),
                                ("frames", "a", 0.25), ("refine", "a/000000", 2.0),
                                ("refine", "a/000001", 3.0)):
        path = tmp_path / "benchmarks" / rule / f"{name}.tsv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"{header}{seconds}\t0:00:04\t100\n")
    assert stage_seconds(tmp_path) == {"fit_body": 5.5, "frames": 0.2, "refine": 5.0}
