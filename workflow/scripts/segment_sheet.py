"""Adapter of rule segment_sheet: a contact sheet of one subject's crops."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.stages.preview import segment_contact_sheet

with job_log(snakemake.log[0]):
    segment_contact_sheet(snakemake.input[0], snakemake.output[0])
