"""Adapter of rule mesh_sheet: one contact sheet of a subject's coloured meshes
(icon.stages.reconstruct.mesh_sheet)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.joblog import job_log
from icon.stages.reconstruct import mesh_sheet

with job_log(snakemake.log[0]):
    mesh_sheet([Path(p).parent for p in snakemake.input.turntables], snakemake.output[0])
