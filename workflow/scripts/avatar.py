"""Adapter of rule avatar: one subject's avatar from its coloured per-frame meshes
(icon.stages.avatar.build_avatar)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.avatar import build_avatar
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    build_avatar(
        list(snakemake.input.meshes),
        list(snakemake.input.bodies),
        Path(snakemake.output.record).parent,
        snakemake.params.train_dir,
        snakemake.params.settings,
    )
