# Run defaults Snakemake loads by itself (found through the top-level `profiles` link).
# Command-line flags override them, e.g. `snakemake -j2` sets the cores.
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
keep-incomplete: false
latency-wait: 10
# MLflow's SQLite store takes one writer at a time: rules that log declare mlflow=1.
resources:
  - mlflow=1
default-resources:
  - mem_mb=2000
