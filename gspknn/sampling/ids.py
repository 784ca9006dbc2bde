"""Content ids of sampled terrains: a hash of a terrain's physics and of the simulator settings
that decide its co-simulation's result.

Apart from :mod:`gspknn.sampling.designs` (the samplers, pandas) because every co-simulation
job computes its terrain's id to check it against the one it was asked for, and a job is a
fresh process that should load no more than its simulation needs.
"""

from __future__ import annotations

from typing import Any

from gspknn.config import DEM_TERRAIN_VERSION, SIMULATOR_VERSION, content_hash


def simulator_key(cosim: dict[str, Any]) -> dict[str, Any]:
    """The part of the ``cosim`` section that determines a run's result: everything but the
    DEM fidelity (``dem``) unless the terrain is ``dem``; then the DEM settings in full, their
    defaults resolved, so that a changed default gives DEM runs new ids."""
    if cosim.get("terrain") != "dem":
        return {k: v for k, v in cosim.items() if k != "dem"}
    from gspknn.cosim.dem_terrain import DemTerrainSettings

    return {**cosim, "dem": DemTerrainSettings.from_dict(cosim.get("dem")).to_dict()}


def terrain_id(c_kpa: float, phi_deg: float, slope_deg: float, simulator: dict[str, Any]) -> str:
    """Stable content id of a terrain: hash of (c, phi, slope), the simulator settings and
    :data:`gspknn.config.SIMULATOR_VERSION` (the version of the models that simulate it; for
    a DEM run also :data:`gspknn.config.DEM_TERRAIN_VERSION`).

    Parameters are rounded to 10 significant digits first, so an id does not hinge on the
    last bit of a float. The DEM fidelity section (``dem``) enters only the ids of DEM runs: a
    DEM setting must not rerun rigid or Bekker-Wong co-simulations.
    """
    simulator = simulator_key(simulator)
    physics = {
        k: float(f"{v:.10g}")
        for k, v in (("c_kpa", c_kpa), ("phi_deg", phi_deg), ("slope_deg", slope_deg))
    }
    key = {"physics": physics, "simulator": simulator, "version": SIMULATOR_VERSION}
    if simulator.get("terrain") == "dem":
        key["dem_version"] = DEM_TERRAIN_VERSION
    return "t" + content_hash(key)
