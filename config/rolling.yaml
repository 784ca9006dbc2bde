# The rolling resistance fixed at 0.3 as a shape parameter, merged over config/config.yaml
# (with config/largebox.yaml, config/plate.yaml too, if wanted):
#   snakemake -j2 --configfile config/largebox.yaml config/rolling.yaml
# Spheres that roll freely stand in poorly for angular sand; a rolling resistance is the usual
# stand-in for grain shape (Wensrich and Katterfeld, Powder Technol. 217, 2012), set from the
# grains rather than fitted to a shear test, which barely sees it (docs/dem_soil.md). With mu_r
# free the SVM keeps it near 0.06-0.1 around soil 1, where the vehicle is immobilised; the
# hand-made set of mu_r 0.3 that reads soil 1 in the 1.2 m box drives it at 13 km/h. A range
# of zero width fixes the parameter: the Latin hypercube spans the other six, and the SVM maps
# (c, phi) to those six and returns mu_r as set.
calibration:
  ranges:
    mu_r: [0.3, 0.3]
