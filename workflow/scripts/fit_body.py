"""Adapter of checkpoint fit_body: the body fitted to one subject's frames (icon.stages.hps)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.hps import fit_subject
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    fit_subject(
        snakemake.input.segment,
        snakemake.input.landmarks,
        snakemake.output[0],
        video=snakemake.params.video,
        params_dir=snakemake.params.params_dir,
        settings=dict(snakemake.params.settings),
    )
