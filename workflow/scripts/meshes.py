"""Adapter of rule meshes: the clothed mesh of every fitted frame of one subject
(icon.stages.chain.mesh_subject)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.io import write_json
from icon.stages.chain import mesh_subject
from icon.stages.joblog import job_log

if __name__ == "__main__":  # not in the worker processes, which import this file
    with job_log(snakemake.log.log):
        record = mesh_subject(
            Path(snakemake.output.sheet).parent,
            refine=dict(snakemake.params.refine),
            reconstruct=dict(snakemake.params.reconstruct),
            clean=dict(snakemake.params.clean),
            colour=dict(snakemake.params.colour),
            normals_checkpoint=snakemake.input.normals,
            loop_normals_checkpoint=snakemake.input.loop_normals,
            implicit_checkpoint=snakemake.input.implicit,
            memo=snakemake.params.memo,
            workers=snakemake.threads,
        )
        write_json(snakemake.log.stages, record)
