# A tiny configuration for a first look and for CI, merged over config/config.yaml:
#   snakemake -j2 --configfile config/quick.yaml
terrain:
  synthetic:
    rows: 24
    cols: 30
sampling:
  sizes: [12, 24]
  validation_sizes: [4, 8]
tracking:
  experiment: gspknn-quick
