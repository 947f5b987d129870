"""Adapter of rule synth_sheet: a contact sheet of one shard."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.stages.preview import shard_contact_sheet

with job_log(snakemake.log[0]):
    shard_contact_sheet(snakemake.input[0], snakemake.output[0])
