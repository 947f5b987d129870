"""Adapter of rule frames: decode one subject into frames (icon.stages.frames)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.frames import extract_frames
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    extract_frames(
        snakemake.input[0],
        snakemake.output[0],
        stride=snakemake.params.stride,
        fps=snakemake.params.fps,
        max_frames=snakemake.params.max_frames,
        max_side=snakemake.params.max_side,
    )
