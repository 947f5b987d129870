"""Adapter of rule fitted_bodies: the fitted body's normal maps for one synthetic shard."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.normals.fitted import fitted_maps, write_fitted
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    write_fitted(fitted_maps(snakemake.input.shard, hps=snakemake.params.hps,
                             segment=snakemake.params.segment), snakemake.output[0])
