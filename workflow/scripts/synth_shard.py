"""Adapter of rule synth_shard: one shard of synthetic clothed humans."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.joblog import job_log
from icon.synth.generate import SynthSettings, generate_shard

with job_log(snakemake.log[0]):
    p = snakemake.params
    generate_shard(snakemake.output[0], split=snakemake.wildcards.split,
                   shard=int(snakemake.wildcards.shard), subjects_per_shard=p.subjects_per_shard,
                   seed=p.seed,
                   settings=SynthSettings(size=p.size, views=p.views, resolution=p.resolution,
                                         cloth=p.cloth, look=p.look))
