# The plate pressure as a third calibration target, merged over config/config.yaml (and
# config/quick.yaml, which sets its own small plate):
#   snakemake -j2 --configfile config/plate.yaml
#   snakemake -j2 --configfile config/quick.yaml config/plate.yaml
# Each Latin-hypercube set also takes a plate sinkage test, the SVM maps (c, phi, p) back to
# the micro-parameters, and a terrain is asked for the pressure of the bekker terrain's Reece
# law at its (c, phi), so that the DEM bed sinks as the Bekker-Wong soil does
# (gspknn.calibration.plate; why: docs/dem_soil.md). A plate job costs about two shear jobs on
# the CPU (98-127 s against 55-70 s alone on 2026-12-18; medians 59 and 26 s in a 40-set
# campaign on 2026-12-24).
calibration:
  plate:
    enabled: true
  # The plate sees the rolling resistance that the shear box barely does, so the range reaches
  # the 0.3 of the hand-made sets of default stiffness that carry the Reece pressure of soils
  # 1-5 (docs/dem_soil.md; config.yaml stops at 0.15, where the shear test alone cannot place
  # it). With stiffness free, a stronger bond carries it too: soil 1's pick of a 40-set campaign
  # does with mu_r 0.09 and a 25 kPa bond.
  ranges:
    mu_r: [0.0, 0.3]
