"""Adapter of rule evaluate."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.eval.evaluate import run_evaluation
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    run_evaluation(snakemake.output.table, snakemake.output.csv, snakemake.output.picture,
                   dict(snakemake.params.settings), threads=snakemake.threads)
