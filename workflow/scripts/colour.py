"""Adapter of rule colour: one frame's cleaned mesh coloured from its crop, with an overlay
and a turntable (icon.stages.reconstruct.colour_frame)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.joblog import job_log
from icon.stages.reconstruct import colour_frame

frame = snakemake.wildcards.frame
with job_log(snakemake.log[0]):
    colour_frame(
        Path(snakemake.input.mesh).parent,
        Path(snakemake.input.segment) / f"{frame}.png",
        Path(snakemake.input.body).parent,
        Path(snakemake.output.record).parent,
    )
