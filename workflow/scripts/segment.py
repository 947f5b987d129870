"""Adapter of rule segment: person crops for one subject (icon.stages.segment)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.stages.segment import segment_frames

with job_log(snakemake.log[0]):
    segment_frames(
        snakemake.input[0],
        snakemake.output[0],
        size=snakemake.params.size,
        margin=snakemake.params.margin,
        threshold=snakemake.params.threshold,
        min_area=snakemake.params.min_area,
    )
