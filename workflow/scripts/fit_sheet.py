"""Adapter of rule fit_sheet: a contact sheet of one subject's body-fit overlays."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.stages.preview import fit_contact_sheet

with job_log(snakemake.log[0]):
    fit_contact_sheet(snakemake.input[0], snakemake.output[0])
