"""Adapter of rule animate: an avatar driven by a filmed subject's motion
(icon.stages.animate.animate_avatar)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.animate import animate_avatar
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    animate_avatar(
        Path(snakemake.input.avatar).parent,
        Path(snakemake.input.fit).parent,  # results/{motion}
        Path(snakemake.output.record).parent,
        snakemake.params.settings,
    )
