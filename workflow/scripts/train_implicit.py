"""Adapter of rule train_implicit."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.implicit.train import TrainSettings, train_implicit
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    train_implicit(snakemake.input.train, snakemake.input.val,
                   Path(snakemake.output.checkpoint).parent,
                   TrainSettings(**snakemake.params.settings),
                   fitted_train=list(snakemake.input.fitted_train),
                   fitted_val=list(snakemake.input.fitted_val),
                   train_dir=snakemake.params.train_dir, restart_on_mismatch=True)
