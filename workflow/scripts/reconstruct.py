"""Adapter of rule reconstruct: one frame's raw clothed surface from its refined body and
final normal maps (icon.stages.reconstruct.reconstruct_frame)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.joblog import job_log
from icon.stages.reconstruct import reconstruct_frame

with job_log(snakemake.log[0]):
    reconstruct_frame(
        Path(snakemake.input.body).parent,
        snakemake.output.mesh,
        settings=dict(snakemake.params.settings),
        implicit_checkpoint=snakemake.input.implicit,
        stats_path=snakemake.output.stats,
    )
