"""Co-simulation stage: terrains behind one wheel-wrench interface and the v_max protocol.

The names below are loaded on first use (PEP 562), so that importing a light submodule, such
as :mod:`gspknn.cosim.dem_terrain` for its settings when the Snakefile computes terrain ids,
does not load the vehicle model (Pinocchio) with it."""

from __future__ import annotations

from gspknn._lazy import lazy_names

_RUN = (
    "CosimSettings",
    "RunRecord",
    "SteadyState",
    "TractionLimitError",
    "replay_protocol",
    "rigid_gradeability",
    "rigid_steady_state",
    "simulate",
    "simulate_vmax",
)
_TERRAINS = (
    "REPRESENTATIVE_PRESSURE_SINKAGE",
    "BekkerSoil",
    "BekkerWongTerrain",
    "DugIn",
    "RigidParams",
    "RigidTerrain",
    "RolledBack",
    "Terrain",
    "WheelGeometry",
    "WheelKinematics",
    "WheelWrench",
    "WongReeceParams",
    "bekker_normal",
    "driven_torque",
    "equivalent_shear_modulus",
    "make_terrain",
    "static_sinkage",
    "wong_reece",
    "wong_reece_at_load",
)
_HOME = {
    **dict.fromkeys(_RUN, "gspknn.cosim.run"),
    **dict.fromkeys(_TERRAINS, "gspknn.cosim.terrains"),
}

__all__ = sorted(_HOME)


__getattr__, __dir__ = lazy_names(globals(), _HOME)
