# The shear test in a 1.2 m box (10 000 grains of 0.02 m) instead of config.yaml's 0.6 m box of
# 2500, merged over config/config.yaml (with config/plate.yaml too, if wanted):
#   snakemake -j2 --configfile config/largebox.yaml
#   snakemake -j2 --configfile config/plate.yaml config/largebox.yaml
# The 0.6 m box is 15 grain diameters across and reads phi 2.5-7 deg higher than this one;
# a set that meets soil 1's phi in it reads about 30 deg here, and the set that tows like the
# Bekker-Wong soil best reads soil 1 only here (docs/dem_soil.md, "What carries the sheared
# friction angle" and "The plate pressure as a third calibration target"). The refinement and
# the round trip shear in the same box. A shear job costs about 7.5 times the small box's
# (168 s against 22.5 s on the 2-core CPU, 2026-12-24): the 80 sets take about 2 h there. With
# config/plate.yaml, 40 sets and one replicate took 118.5 min there (shear jobs median 128 s,
# two at a time; soil 1's round-trip pick within the goal and its plate; docs/dem_soil.md).
calibration:
  shear:
    overrides:
      length: 1.2
      width: 1.2
      n_particles: 10000
