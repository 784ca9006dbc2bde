# SLURM profile for DEM campaigns on GPU nodes (config/hifi.yaml or cosim.terrain: dem):
#   snakemake --workflow-profile workflow/profiles/slurm_gpu --configfile config/hifi.yaml
# As workflow/profiles/slurm, plus one GPU for every DEM co-simulation, shear and plate job,
# and for the refinement and the round trip, which test the soils' picks (the plugin turns
# `gpu` into --gpus; SLURM then shows each job only its own card, which the job's
# `device: auto` resolves to cuda:0, see gspknn.dem.devices).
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
    mem_mb: 4000
    runtime: 60
    gpu: 1
  shear_test:
    mem_mb: 4000
    runtime: 30
    gpu: 1
  plate_test:
    mem_mb: 4000
    runtime: 30
    gpu: 1
  refine_svm:
    mem_mb: 4000
    runtime: 60
    gpu: 1
  roundtrip:
    mem_mb: 4000
    runtime: 60
    gpu: 1
  collect_dataset:
    mem_mb: 2000
    runtime: 10
