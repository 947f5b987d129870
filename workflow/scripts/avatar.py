"""Adapter of rule avatar: one subject's avatar from its coloured per-frame meshes
(icon.stages.avatar.build_avatar)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from pathlib import Path

from icon.stages.avatar import build_avatar
from icon.stages.hps import read_fit_index
from icon.stages.joblog import job_log
from icon.stages.per_frame import MESH_PLY, REFINED_BODY

with job_log(snakemake.log[0]):
    frames = read_fit_index(snakemake.input.fit)["fitted"]
    build_avatar(
        [Path(snakemake.input.coloured) / f / MESH_PLY for f in frames],
        [Path(snakemake.input.refine) / f / REFINED_BODY for f in frames],
        Path(snakemake.output.record).parent,
        snakemake.params.train_dir,
        snakemake.params.settings,
        crop_paths=[Path(snakemake.input.segment) / f"{f}.png" for f in frames],
    )
