# A tiny configuration for a first look and for CI, merged over config/config.yaml:
#   snakemake -j2 --configfile config/quick.yaml
terrain:
  synthetic:
    rows: 24
    cols: 30
sampling:
  sizes: [6, 12]
  validation_sizes: [3, 6]
tracking:
  experiment: gspknn-quick
