# gspknn configuration: the defaults that reproduce the paper (GS-PKNN).
# Every key is described in gspknn/schemas/config.schema.yaml, which validates this file.

# Master seed; every stage derives its own random stream from it.
seed: 20240613

# Terrain map (paper section II, Fig. 1a): 300 km^2 in 5490 rasters.
terrain:
  # synthetic | jacksboro (the USGS DEM matplotlib ships) | geotiff (your own rasters)
  source: synthetic
  # Soil table: per soil ID the mean and standard deviation of c (kPa) and phi (deg).
  # This copy is the paper's Table I.
  soil_table: config/soils_table1.csv
  # Correlation length (m) of the c and phi fields within the soil zones.
  parameter_correlation_m: 800.0
  # Correlation length (m) of the synthetic soil zones (synthetic and jacksboro sources).
  soil_correlation_m: 2500.0
  synthetic:
    rows: 61                     # 61 x 90 = 5490 rasters
    cols: 90
    cell_size_m: 234.0           # 5490 x 234^2 m^2 = 300.6 km^2
    spectral_exponent: 3.6       # elevation power spectrum P(k) ~ k^-3.6
    slope_quantile: 0.9          # relief scaled so that 90 % of rasters are below ...
    slope_at_quantile_deg: 24.0  # ... 24 deg; the steepest reach well beyond 30 deg
    base_elevation_m: 300.0      # elevation of the lowest raster
    origin_xy: [500000.0, 3300000.0]  # nominal upper-left corner in the CRS below
    crs: "EPSG:32649"
  jacksboro:
    block: 3                     # 3 x 3 source cells of 3 arc-seconds per raster
  geotiff:
    elevation: null              # path to an elevation GeoTIFF (metres, with a CRS)
    soil_id: null                # path to a soil-ID GeoTIFF on the same grid

# Training designs (section III-A) and held-out validation terrains.
sampling:
  sizes: [220, 440, 660]         # nested: each design contains the smaller ones
  methods: [gaussian, random, lhs]
  slope_deg: [0.0, 30.0]         # systematic slope sampling range (vehicle limit)
  domain:                        # parameter box of random sampling and LHS (Table IV)
    c_kpa: [3.0, 17.0]
    phi_deg: [10.0, 50.0]
  lhs_optimization: null         # or random-cd / lloyd (scipy.stats.qmc)
  validation_sizes: [20, 200]    # Table V's 20 and a larger set for an honest accuracy

# DEM micro-parameter calibration (section III-B): 80 Latin-hypercube sets of the seven contact
# parameters (gspknn.dem.params), direct shear at 25/50/100 kPa, SVM from (c, phi) back to them.
calibration:
  n_sets: 80
  n_train: 60                    # the other 20 test the SVM (normalised MAE; paper 0.013)
  pressures_kpa: [25.0, 50.0, 100.0]
  ranges:                        # uniform ranges for 0.02 m grains of 2500 kg/m^3
    kn: [2.0e+6, 1.0e+7]           # N/m
    ks: [5.0e+5, 2.0e+6]           # N/m
    bn: [40.0, 250.0]            # N s/m
    bs: [10.0, 80.0]             # N s/m
    mu: [0.0, 0.6]               # sliding friction
    mu_r: [0.0, 0.15]            # rolling resistance
    cohesion: [0.0, 1.0e+5]       # Pa, adhesive pressure of the contact bond
  shear:
    preset: default              # 2500 grains in a 0.6 m box; `quick`: 500 grains, trends only
    overrides:                   # ShearSettings fields (gspknn.dem.shear)
      inertial_number: 4.0e-3    # quasi-static shear rate; 2e-3 gives the same c, phi, 1.5x slower
      shear_dt_fraction: 1.0     # consolidate and shear at the full step (deposit at the solver's 0.5)
  svm: {n_iter: 40, cv: 5}
  refine_rounds: 1               # shear the SVM's picks for the Table I soils, correct them
  replicates: 3                  # shear campaigns per soil there and in the round trip (mean)
  refine_step: 0.5               # damping of the query correction (the picks respond twice)
  device: auto                   # Warp device: auto picks CUDA where present

# Simulator settings that affect a co-simulation's result; they enter every terrain id.
cosim:
  terrain: bekker                # rigid | bekker | dem (Warp DEM; needs the calibration)
  settings: {}                   # protocol: dt, t_max, steady_threshold, steady_window, ...
  vehicle: {}                    # overrides of the HMMWV parameters (Chrono's by default; e.g.
                                 # {powertrain: {centre_lock_torque: 1.0e+9}} locks the centre diff.;
                                 # finite: JSON, which carries the settings, has no .inf)
  dem: {}                        # DEM terrain fidelity (gspknn.cosim.dem_terrain defaults)

# MLflow tracking on a SQLite store under results/ (no server).
tracking:
  enabled: true
  uri: sqlite:///results/mlflow.db
  experiment: gspknn

# Plot settings.
preview:
  dpi: 120

# Surrogates (section IV) and their hyper-parameters (gspknn.models.make_model).
models:
  pknn:                          # PSO 40 particles x 100 iterations, eq. 7 constants
    hidden_layer_sizes: [40, 40, 40]
    n_particles: 40
    pso_iter: 100
    inertia: 0.729
    cognitive: 1.495
    social: 1.495
  bpnn:
    hidden_layer_sizes: [40, 40, 40]
  boosted_trees: {n_estimators: 300, learning_rate: 0.05, max_depth: 3, min_samples_leaf: 8}
  knn: {n_neighbors: 10, power: 2.0}
  svm: {C: 10.0, epsilon: 0.05, gamma: scale, kernel: rbf}

# Experiments of section V. Designs come from `sampling`: Fig. 6 uses every GS size,
# Tables II-V the largest design of each method and the validation sets.
evaluation:
  class_counts: [2, 5, 7]        # speed classes (Figs. 5-6, Table V)
  speed_range_kmh: [0.0, 80.0]   # equal-width class bins over this range, for every model
  p_classes: 7                   # P = class accuracy at this class count
  train_fraction: 0.7            # 70/30 splits (Fig. 6, Table II)
  repeats: 10                    # splits per design
  cv_folds: 10                   # k-fold cross-validation (Tables III, IV)
  confidence: 0.95               # Wilson interval of Table V's error rate
  fig6_models: [pknn, bpnn, boosted_trees, knn, svm]
  table5_models: [bpnn, pknn]
  map_model: pknn                # draws the global mobility map (Fig. 7)
  map_classes: 7
  cone_index: {unit_weight_kn_m3: 16.0, depth_m: 0.075, cone_diameter_m: 0.0203}
  threads: 1                     # torch threads per training job

# Plot settings of Figs. 5-7.
figures:
  dpi: 150
