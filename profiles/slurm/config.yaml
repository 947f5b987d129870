# SLURM cluster: snakemake --profile profiles/slurm
# Set your account/partition in default-resources (slurm_account, slurm_partition).
executor: slurm
jobs: 50
keep-going: true
rerun-incomplete: true
printshellcmds: true
latency-wait: 60
default-resources:
  mem_mb: 4000
  runtime: 30        # minutes
  # slurm_account: my_account
  # slurm_partition: cpu
set-resources:
  segment:
    mem_mb: 8000
    runtime: 60
