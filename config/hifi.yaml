# High fidelity for GPU machines, merged over config/config.yaml:
#   snakemake -j2 --configfile config/hifi.yaml
# The co-simulations run on the DEM soil with finer grains (r = 0.015 m instead of 0.02 m,
# about 2.4 times as many per patch), and the calibration shears samples of the same grains
# (the SVM's micro-parameters belong to one grain size), in the same 0.6 m box.
calibration:
  shear:
    preset: default
    overrides: {radius: 0.015, n_particles: 5926}
  device: auto
cosim:
  terrain: dem
  dem: {radius: 0.015, device: auto}
