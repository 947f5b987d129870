"""Adapter of rule refine: one frame's body refined against predicted clothed normals, and
the final clothed normal maps (icon.stages.reconstruct.refine_frame)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.joblog import job_log
from icon.stages.reconstruct import refine_frame

frame = snakemake.wildcards.frame
with job_log(snakemake.log[0]):
    refine_frame(
        Path(snakemake.input.segment) / f"{frame}.png",
        Path(snakemake.input.fit) / f"{frame}.npz",
        Path(snakemake.output.body).parent,
        settings=dict(snakemake.params.settings),
        normals_checkpoint=snakemake.input.normals,
        loop_normals_checkpoint=snakemake.input.loop_normals,
    )
