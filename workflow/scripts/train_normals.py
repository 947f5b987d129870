"""Adapter of rule train_normals."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.normals.train import TrainSettings, train_normals
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    train_normals(snakemake.input.train, snakemake.input.val,
                  Path(snakemake.output.weights).parent,
                  TrainSettings(**snakemake.params.settings),
                  fitted_train=list(snakemake.input.fitted_train),
                  fitted_val=list(snakemake.input.fitted_val),
                  train_dir=snakemake.params.train_dir, restart_on_mismatch=True)
