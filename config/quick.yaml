# A tiny configuration for a first look and for CI, merged over config/config.yaml:
#   snakemake -j2 --configfile config/quick.yaml
terrain:
  synthetic:
    rows: 24
    cols: 30
sampling:
  sizes: [4, 8]
  validation_sizes: [2, 4]
tracking:
  experiment: gspknn-quick
models:
  pknn: {hidden_layer_sizes: [8, 8], n_particles: 8, pso_iter: 10, max_iter: 200}
  bpnn: {hidden_layer_sizes: [8, 8], max_iter: 200}
  boosted_trees: {n_estimators: 20, learning_rate: 0.1, max_depth: 2, min_samples_leaf: 1}
  knn: {n_neighbors: 3, power: 2.0}
evaluation:
  repeats: 2
  cv_folds: 3
# Coarse grains (r = 0.04 m, twice the default) in the calibration and on the DEM terrain:
# the quick shear box keeps its 7.5 grain diameters (0.6 m), at half the cost of r = 0.02 m,
# and a DEM co-simulation (with --configfile config/quick.yaml config/dem.yaml) takes a minute.
# (inertial_number: the quick preset's own 5e-3, over config.yaml's 4e-3 for the default box)
calibration:
  n_sets: 6
  n_train: 4
  # shear_dt_fraction null: the solver's step throughout; at config.yaml's full step for the
  # shear phases the quick box's coarse grains blew up on one round-trip pick (2026-12-18)
  shear:
    preset: quick
    overrides: {radius: 0.04, length: 0.6, width: 0.6, inertial_number: 5.0e-3, shear_dt_fraction: null}
  svm: {n_iter: 4, cv: 2}
  # with config/plate.yaml: 500 of the same coarse grains in a 0.8 m box (a bed 0.43 m deep),
  # one 0.2 m plate (2.5 grain diameters) driven 0.1 m in; about 5 s a set on one core
  plate:
    preset: quick
    overrides: {radius: 0.04, length: 0.8, width: 0.8, n_particles: 500, max_sinkage: 0.1, n_records: 20}
    width: 0.2
  refine_rounds: 1
  replicates: 1
# The quick DEM beds also keep side walls 0.1 m from the tyre (the default's 0.4 m takes 2.3
# times the grains; at 0.1 m the walls cost the towed wheel up to 0.1 of DP/W: docs/dem_soil.md).
cosim:
  dem: {radius: 0.04, depth: 0.32, margin: 0.1}
