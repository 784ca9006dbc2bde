# SLURM profile for snakemake-executor-plugin-slurm (pip install -e ".[slurm]"):
#   snakemake --workflow-profile workflow/profiles/slurm
# Each job is submitted with sbatch; resources below are per rule (runtime in minutes).
executor: slurm
jobs: 100
# With an executor, --cores caps the threads of one job and not how many run at once (jobs
# does that); the onstart campaign estimate needs it set (workflow.cores).
cores: 100
latency-wait: 60
printshellcmds: true
rerun-incomplete: true
default-resources:
  - mem_mb=2000
  - runtime=30
set-resources:
  terrain:
    mem_mb: 4000
    runtime: 10
  sample:
    mem_mb: 4000
    runtime: 10
  run_cosim:
    mem_mb: 2000
    runtime: 30
  collect_dataset:
    mem_mb: 2000
    runtime: 10
