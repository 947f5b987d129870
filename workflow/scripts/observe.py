"""Adapter of rule observe: one subject's frames, crops, landmarks and fitted body
(icon.stages.chain.observe_subject)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.io import write_json
from icon.stages.chain import observe_subject
from icon.stages.joblog import job_log

with job_log(snakemake.log.log):
    record = observe_subject(
        snakemake.input.source,
        Path(snakemake.output.fit).parent,
        frames=dict(snakemake.params.frames),
        segment=dict(snakemake.params.segment),
        fit=dict(snakemake.params.fit),
        video=snakemake.params.video,
        params_dir=snakemake.params.params_dir,
        memo=snakemake.params.memo,
    )
    write_json(snakemake.log.stages, record)
