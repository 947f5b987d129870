"""Adapter of rule synth_manifest: the manifest of one split."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.synth.shards import write_split_manifest

with job_log(snakemake.log[0]):
    write_split_manifest(snakemake.input.shards, snakemake.output[0])
