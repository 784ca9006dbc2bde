$schema: "https://json-schema.org/draft/2020-12/schema"
description: >-
  Configuration of the gspknn workflow (config/config.yaml). Snakemake validates the merged
  config against this schema before building the DAG; the gspknn CLI validates the subtree
  each stage receives against the matching property.
type: object
additionalProperties: false
required: [seed, terrain, sampling, cosim, tracking]
properties:
  seed:
    type: integer
    minimum: 0
    default: 20240613
    description: Master seed; every stage derives its own random stream from it.

  terrain:
    type: object
    additionalProperties: false
    required: [source, soil_table]
    description: Terrain map (paper section II, Fig. 1a).
    properties:
      source:
        type: string
        enum: [synthetic, jacksboro, geotiff]
        default: synthetic
        description: >-
          synthetic: spectral-synthesis elevation and five soil zones; jacksboro: the USGS
          elevation model shipped with matplotlib; geotiff: the user's own rasters.
      soil_table:
        type: string
        minLength: 1
        default: config/soils_table1.csv
        description: >-
          CSV with columns soil_id, c_mean_kpa, c_std_kpa, phi_mean_deg, phi_std_deg (Table I).
      parameter_correlation_m:
        type: number
        exclusiveMinimum: 0
        default: 800.0
        description: Correlation length of the c and phi fields drawn within the soil zones.
      soil_correlation_m:
        type: number
        exclusiveMinimum: 0
        default: 2500.0
        description: Correlation length of the synthetic soil zones (synthetic and jacksboro).
      synthetic:
        type: object
        additionalProperties: false
        default: {}
        description: Settings of the synthetic map.
        properties:
          rows: {type: integer, minimum: 3, default: 61, description: Raster rows.}
          cols: {type: integer, minimum: 3, default: 90, description: Raster columns.}
          cell_size_m:
            type: number
            exclusiveMinimum: 0
            default: 234.0
            description: Raster edge length in metres (61 x 90 x 234^2 m^2 = 300.6 km^2).
          spectral_exponent:
            type: number
            exclusiveMinimum: 0
            default: 3.6
            description: Exponent beta of the elevation power spectrum P(k) ~ k^-beta.
          slope_quantile:
            type: number
            exclusiveMinimum: 0
            exclusiveMaximum: 1
            default: 0.9
            description: Quantile of the slope distribution pinned by slope_at_quantile_deg.
          slope_at_quantile_deg:
            type: number
            exclusiveMinimum: 0
            exclusiveMaximum: 90
            default: 24.0
            description: Relief is scaled so that this quantile of slope has this value.
          base_elevation_m: {type: number, default: 300.0, description: Elevation of the lowest raster (m).}
          origin_xy:
            type: array
            items: {type: number}
            minItems: 2
            maxItems: 2
            default: [500000.0, 3300000.0]
            description: Upper-left corner (easting, northing) in the CRS below.
          crs:
            type: string
            default: "EPSG:32649"
            description: Projected CRS written into the GeoTIFFs (the placement is nominal).
      jacksboro:
        type: object
        additionalProperties: false
        default: {}
        description: Settings of the Jacksboro (USGS, 3 arc-second) elevation model.
        properties:
          block:
            type: integer
            minimum: 1
            default: 3
            description: Aggregate block x block source cells (mean elevation) into one raster.
      geotiff:
        type: object
        additionalProperties: false
        default: {}
        description: The user's own rasters (source geotiff).
        properties:
          elevation:
            type: [string, "null"]
            default: null
            description: Elevation GeoTIFF (metres); must carry a CRS.
          soil_id:
            type: [string, "null"]
            default: null
            description: Soil-ID GeoTIFF on the same grid (shape, transform and CRS).

  sampling:
    type: object
    additionalProperties: false
    required: [sizes, methods, slope_deg, domain, validation_sizes]
    description: Training designs (section III-A) and held-out validation terrains.
    properties:
      sizes:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 1
        uniqueItems: true
        default: [220, 440, 660]
        description: Design sizes; designs of one method are nested.
      methods:
        type: array
        items: {type: string, enum: [gaussian, random, lhs]}
        minItems: 1
        uniqueItems: true
        default: [gaussian, random, lhs]
        description: Sampling methods; gaussian is the paper's GS, the others are for Table IV.
      slope_deg:
        type: array
        items: {type: number, minimum: 0, exclusiveMaximum: 90}
        minItems: 2
        maxItems: 2
        default: [0.0, 30.0]
        description: Slope range [min, max] in degrees (systematic sampling for GS).
      domain:
        type: object
        additionalProperties: false
        required: [c_kpa, phi_deg]
        description: Parameter domain of random sampling and LHS.
        properties:
          c_kpa:
            type: array
            items: {type: number, minimum: 0}
            minItems: 2
            maxItems: 2
            default: [3.0, 17.0]
            description: Cohesion range [min, max] in kPa.
          phi_deg:
            type: array
            items: {type: number, minimum: 0, exclusiveMaximum: 90}
            minItems: 2
            maxItems: 2
            default: [10.0, 50.0]
            description: Friction-angle range [min, max] in degrees.
      lhs_optimization:
        type: [string, "null"]
        enum: [null, random-cd, lloyd]
        default: null
        description: Optional scipy.stats.qmc.LatinHypercube optimisation of each slice.
      validation_sizes:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 1
        uniqueItems: true
        default: [20, 200]
        description: Held-out random rasters (nested), disjoint from every training design.

  cosim:
    type: object
    additionalProperties: false
    required: [terrain]
    description: >-
      Simulator settings that affect a co-simulation's result. They enter every terrain's
      content id, so changing them gives new ids and new simulations.
    properties:
      terrain:
        type: string
        enum: [rigid, bekker, dem]
        description: Wheel-terrain model of the co-simulation.
      settings:
        type: object
        default: {}
        description: >-
          Protocol settings (gspknn.cosim.run.CosimSettings: dt, t_max, steady_threshold,
          steady_window, ...); unknown keys are an error.
      vehicle:
        type: object
        default: {}
        description: >-
          Overrides of the HMMWV parameters (gspknn.vehicle.hmmwv.HMMWVParams, Chrono's
          values by default); unknown keys are an error.
      dem:
        type: object
        default: {}
        description: >-
          Fidelity of the DEM terrain (gspknn.cosim.dem_terrain.DemTerrainSettings: radius,
          patch_length, depth, shift, lead, device, ...); unknown keys are an error.
        properties:
          radius: {type: number, exclusiveMinimum: 0}
          density: {type: number, exclusiveMinimum: 0}
          patch_length: {type: number, exclusiveMinimum: 0}
          depth: {type: number, exclusiveMinimum: 0}
          warm_start: {type: boolean}
          warm_start_cap:
            type: [number, "null"]
            exclusiveMinimum: 0
            description: >-
              m/s; a Bekker-Wong warm start faster than this becomes a rolling start at this
              speed, from which the vehicle accelerates to its DEM steady state (default 3).
          device: {type: string, minLength: 1}

  tracking:
    type: object
    additionalProperties: false
    required: [enabled]
    description: MLflow experiment tracking (SQLite store, no server).
    properties:
      enabled: {type: boolean, default: true, description: Log runs to MLflow.}
      uri:
        type: string
        default: sqlite:///results/mlflow.db
        description: MLflow tracking URI.
      experiment: {type: string, minLength: 1, default: gspknn, description: Experiment name.}

  calibration:
    type: object
    additionalProperties: false
    default: {}
    description: >-
      DEM micro-parameter calibration (section III-B): Latin-hypercube sets of the contact
      parameters, direct shear tests of each, and the SVM from (c, phi) back to them.
    properties:
      n_sets: {type: integer, minimum: 4, default: 80, description: Micro-parameter sets.}
      n_train:
        type: integer
        minimum: 2
        default: 60
        description: Sets that train the SVM; the rest test it.
      pressures_kpa:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        minItems: 2
        uniqueItems: true
        default: [25.0, 50.0, 100.0]
        description: Normal stresses of the shear tests (kPa).
      ranges:
        type: object
        additionalProperties: false
        description: Uniform ranges [min, max] of the seven micro-parameters (gspknn.dem.params).
        default:
          kn: [2.0e+6, 1.0e+7]
          ks: [5.0e+5, 2.0e+6]
          bn: [40.0, 250.0]
          bs: [10.0, 80.0]
          mu: [0.0, 0.6]
          mu_r: [0.0, 0.15]
          cohesion: [0.0, 1.0e+5]
        properties:
          kn: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2}
          ks: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2}
          bn: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
          bs: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
          mu: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
          mu_r: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
          cohesion: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
      shear:
        type: object
        additionalProperties: false
        default: {preset: default}
        description: Shear-box fidelity (gspknn.dem.shear.ShearSettings).
        properties:
          preset:
            type: string
            enum: [default, quick]
            default: default
            description: default (2500 grains, 15 d box) or quick (500 grains, trends only).
          overrides:
            type: object
            default: {}
            description: ShearSettings fields to change; unknown fields are an error.
      plate:
        type: object
        additionalProperties: false
        default: {}
        description: >-
          The plate pressure as a third calibration target (gspknn.calibration.plate): each
          set also takes a plate sinkage test, the SVM maps (c, phi, p) back to the
          micro-parameters, and a terrain is asked for the pressure of the bekker terrain's
          Reece law at its (c, phi). Off by default (a plate test costs about two shear tests).
        properties:
          enabled: {type: boolean, default: false, description: Take the plate as a target.}
          preset:
            type: string
            enum: [default, quick]
            default: default
            description: default (4500 grains, 0.8 m box) or quick (900 grains, 0.4 m box).
          overrides:
            type: object
            default: {}
            description: PlateSettings fields to change (gspknn.dem.plate); unknown fields are an error.
          width:
            type: number
            exclusiveMinimum: 0
            default: 0.15
            description: Side of the square plate (m).
          sinkage_m:
            type: array
            items: {type: number, minimum: 0}
            minItems: 2
            maxItems: 2
            default: [0.05, 0.10]
            description: >-
              Sinkage window [z1, z2] (m) over which the plate's pressure and the target's are
              averaged; z2 at most the plate's max_sinkage.
      replicates:
        type: integer
        minimum: 1
        default: 3
        description: >-
          Shear campaigns (each its own packing) per soil in the refinement and the round
          trip; the (c, phi) of a soil is their mean, and their spread is reported.
      refine_step:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.5
        description: >-
          Fraction of a soil's miss by which a refinement round moves its query (1: the plain
          fixed point; the SVM's picks respond about twice as strongly as the query).
      refine_rounds:
        type: integer
        minimum: 0
        default: 1
        description: >-
          Rounds that shear the calibration's prediction for every Table I soil and move
          that soil's query by refine_step times the miss (0: the Latin-hypercube fit alone).
      svm:
        type: object
        additionalProperties: false
        default: {n_iter: 40, cv: 5}
        description: Hyper-parameter search of the hybrid-kernel SVR.
        properties:
          n_iter: {type: integer, minimum: 1, default: 40, description: Random-search draws.}
          cv: {type: integer, minimum: 2, default: 5, description: Cross-validation folds.}
      device:
        type: string
        default: auto
        description: Warp device of the DEM runs (auto, cpu, cuda:0, ...).

  models:
    type: object
    additionalProperties: false
    default: {}
    description: >-
      Hyper-parameters of the five surrogates (gspknn.models.make_model); random_state comes
      from the master seed.
    properties:
      pknn:
        type: object
        default:
          hidden_layer_sizes: [40, 40, 40]
          n_particles: 40
          pso_iter: 100
          inertia: 0.729
          cognitive: 1.495
          social: 1.495
        description: PKNN (section IV); PSO 40 x 100, s = 0.729, l1 = l2 = 1.495 (eq. 7).
      bpnn:
        type: object
        default: {hidden_layer_sizes: [40, 40, 40]}
        description: BPNN, the same network trained by backpropagation.
      boosted_trees:
        type: object
        default: {n_estimators: 300, learning_rate: 0.05, max_depth: 3, min_samples_leaf: 8}
        description: Gradient-boosted trees (scikit-learn).
      knn:
        type: object
        default: {n_neighbors: 10, power: 2.0}
        description: Distance-weighted k-NN.
      svm:
        type: object
        default: {C: 10.0, epsilon: 0.05, gamma: scale, kernel: rbf}
        description: Support vector regression (scikit-learn SVR).

  evaluation:
    type: object
    additionalProperties: false
    default: {}
    description: >-
      Experiments of section V (Fig. 6, Tables II-V, Fig. 7). Designs are taken from the
      sampling config: Fig. 6 uses every GS size, Tables II-V the largest design of each
      method, Table IV's held-out set and Table V the validation sets.
    properties:
      class_counts:
        type: array
        items: {type: integer, minimum: 2}
        minItems: 1
        uniqueItems: true
        default: [2, 5, 7]
        description: Speed-class counts (Fig. 5, Fig. 6, Table V).
      speed_range_kmh:
        type: array
        items: {type: number, minimum: 0}
        minItems: 2
        maxItems: 2
        default: [0.0, 80.0]
        description: >-
          Range of the equal-width class bins, shared by every model (the vehicle's rigid-ground
          top speed is about 70 km/h).
      p_classes: {type: integer, minimum: 2, default: 7, description: Class count behind P.}
      train_fraction:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.7
        description: Training share of the Fig. 6 and Table II splits.
      repeats: {type: integer, minimum: 1, default: 10, description: Random 70/30 splits.}
      cv_folds: {type: integer, minimum: 2, default: 10, description: k of the k-fold CV.}
      confidence:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
        description: Level of the Wilson interval on Table V's error rate.
      fig6_models:
        type: array
        items: {type: string, enum: [pknn, bpnn, boosted_trees, knn, svm]}
        minItems: 1
        default: [pknn, bpnn, boosted_trees, knn, svm]
        description: Algorithms compared in Fig. 6 (Table II takes PKNN and BPNN from them).
      table5_models:
        type: array
        items: {type: string, enum: [pknn, bpnn, boosted_trees, knn, svm]}
        minItems: 1
        default: [bpnn, pknn]
        description: Algorithms of Table V.
      map_model:
        type: string
        enum: [pknn, bpnn, boosted_trees, knn, svm]
        default: pknn
        description: The surrogate that draws the global mobility map (Fig. 7).
      map_classes: {type: integer, minimum: 2, default: 7, description: Classes of Fig. 7.}
      cone_index:
        type: object
        default: {unit_weight_kn_m3: 16.0, depth_m: 0.075, cone_diameter_m: 0.0203}
        description: Parameters of the cone-index relation of Table III (metrics.cone_index).
      threads:
        type: integer
        minimum: 1
        default: 1
        description: torch threads per training job.

  preview:
    type: object
    additionalProperties: false
    default: {}
    description: Plot settings of the terrain preview.
    properties:
      dpi: {type: integer, minimum: 30, maximum: 600, default: 120, description: PNG dpi.}
  figures:
    type: object
    additionalProperties: false
    default: {}
    description: Plot settings of Figs. 5-7.
    properties:
      dpi: {type: integer, minimum: 30, maximum: 600, default: 150, description: PNG dpi.}
