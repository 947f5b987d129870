# SLURM cluster: snakemake --profile profiles/slurm
# Set your account/partition in default-resources (slurm_account, slurm_partition).
executor: slurm
jobs: 50
keep-going: true
rerun-incomplete: true
# a job killed by its time limit runs again with more time (the trainings' runtime grows
# with the attempt) and resumes from its checkpoint
retries: 2
printshellcmds: true
latency-wait: 60
default-resources:
  mem_mb: 4000
  runtime: 30        # minutes
  # slurm_account: my_account
  # slurm_partition: cpu
# every rule sets its own mem_mb and runtime (growing with the attempt; the per-subject
# jobs' runtime also with the subject's frames: workflow/rules/common.smk job_minutes)
