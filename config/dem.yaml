# The DEM soil for every co-simulation, merged over config/config.yaml (or config/quick.yaml):
#   snakemake -j2 --configfile config/quick.yaml config/dem.yaml
cosim:
  terrain: dem
