"""Adapter of rule landmarks: MediaPipe landmarks of one subject's crops (icon.stages.hps)."""

# ruff: noqa: F821  (`snakemake` is defined by the preamble Snakemake inserts)

from icon.stages.hps import detect_subject_landmarks
from icon.stages.joblog import job_log

with job_log(snakemake.log[0]):
    detect_subject_landmarks(snakemake.input[0], snakemake.output[0])
