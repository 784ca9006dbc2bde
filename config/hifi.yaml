# High fidelity for GPU machines, merged over config/config.yaml:
#   snakemake -j2 --configfile config/hifi.yaml
# The co-simulations run on the DEM soil with finer grains (r = 0.015 m instead of 0.02 m,
# about 2.4 times as many per patch), and the calibration shears samples of the same grains
# (the SVM's micro-parameters belong to one grain size), in the same 0.6 m box. The shear
# phases keep the solver's step (shear_dt_fraction null): config.yaml's full step for them was
# validated on the default box's r = 0.02 m grains only (2026-12-18), not on these.
calibration:
  shear:
    preset: default
    overrides: {radius: 0.015, n_particles: 5926, shear_dt_fraction: null}
  device: auto
  ranges:
    mu_r: [0.3, 0.3]  # the DEM runs' fixed rolling resistance, as in config/dem.yaml
cosim:
  terrain: dem
  dem: {radius: 0.015, device: auto}
  settings: {steady_window: 4.0}  # the DEM protocol's window, as in config/dem.yaml
