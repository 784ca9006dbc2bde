# Run defaults Snakemake loads by itself (found through the top-level `profiles` link).
# Command-line flags override them, e.g. `snakemake -j2` sets the cores.
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
keep-incomplete: false
latency-wait: 10
# The greedy job selector: the default ILP one solves a problem over every ready job each time a
# job ends (PuLP and CBC). Our jobs are single-core with like resources and no temp files, which
# is what the ILP would optimise; 2000 one-line jobs took 201 s under it and 41 s under greedy
# (-j2, this 2-core machine, 2026-12-17).
scheduler: greedy
default-resources:
  - mem_mb=2000
