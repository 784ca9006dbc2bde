# The DEM soil for every co-simulation, merged over config/config.yaml (or config/quick.yaml):
#   snakemake -j2 --configfile config/quick.yaml config/dem.yaml
cosim:
  terrain: dem
  # the DEM protocol's steady window: 4 s, not 2. The vehicle's speed on grains fluctuates
  # by 0.01-0.02 m/s with a correlation time near 0.5 s, which leaves the least-squares
  # dv/dt of a 2 s window about 0.01 m/s^2 of noise against the 0.02 bound, and 0.004 over
  # 4 s; near immobilisation a 2 s window also read a pause in a slow deceleration as the
  # steady state (docs/cosimulation.md, "The steady test on grains"). Costs 0.8-1.7 s of
  # simulated time a run.
  settings: {steady_window: 4.0}
# The calibration for DEM runs fixes the rolling resistance at 0.3 as a shape parameter
# (config/rolling.yaml): only the DEM co-simulation drives on the SVM's picks, and there the
# fixed picks carry the vehicle (soil 1 at 6.7 km/h, soil 4 at 5.0 on level ground, the
# 80-set default-box campaign) where every free-mu_r pick for soil 1 immobilised it; the round
# trip is no better either way within its replicates' scatter (docs/dem_soil.md, "Should
# config.yaml fix mu_r?").
calibration:
  ranges:
    mu_r: [0.3, 0.3]
