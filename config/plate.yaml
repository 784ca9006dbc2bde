# The plate pressure as a third calibration target, merged over config/config.yaml (and
# config/quick.yaml, which sets its own small plate):
#   snakemake -j2 --configfile config/plate.yaml
#   snakemake -j2 --configfile config/quick.yaml config/plate.yaml
# Each Latin-hypercube set also takes a plate sinkage test, the SVM maps (c, phi, p) back to
# the micro-parameters, and a terrain is asked for the pressure of the bekker terrain's Reece
# law at its (c, phi), so the DEM bed sinks as the Bekker-Wong soil does (gspknn.calibration.
# plate; why: docs/dem_soil.md). A plate test costs about two shear tests on the CPU.
calibration:
  plate:
    enabled: true
