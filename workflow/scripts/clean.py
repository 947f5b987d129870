"""Adapter of rule clean: one frame's raw mesh cleaned and exported
(icon.stages.reconstruct.clean_frame)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.joblog import job_log
from icon.stages.reconstruct import clean_frame

with job_log(snakemake.log[0]):
    clean_frame(snakemake.input[0], Path(snakemake.output.record).parent,
                settings=dict(snakemake.params.settings))
