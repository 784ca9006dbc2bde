"""Discrete element soil engine on NVIDIA Warp (CPU and CUDA) and the direct shear test.

Only numpy and warp are imported here (pandas only inside ``ShearResult.to_frame``), so the
engine and its benchmark run without the rest of the project's dependencies.
"""

from .params import (
    CALIBRATION_RANGES,
    MICRO_NAMES,
    MICRO_UNITS,
    MicroParams,
    ParticleSpec,
    scale_to_radius,
)
from .shear import (
    CampaignResult,
    ShearResult,
    ShearRig,
    ShearSettings,
    mohr_coulomb_fit,
    run_shear_test,
    shear_campaign,
)
from .solver import (
    Body,
    ContactForces,
    DemError,
    DemSolver,
    NeighbourCapacityError,
    SimulationUnstable,
    SolverSettings,
    critical_time_step,
    resolve_device,
)

__all__ = [
    "CALIBRATION_RANGES",
    "MICRO_NAMES",
    "MICRO_UNITS",
    "Body",
    "CampaignResult",
    "ContactForces",
    "DemError",
    "DemSolver",
    "MicroParams",
    "NeighbourCapacityError",
    "ParticleSpec",
    "ShearResult",
    "ShearRig",
    "ShearSettings",
    "SimulationUnstable",
    "SolverSettings",
    "critical_time_step",
    "mohr_coulomb_fit",
    "resolve_device",
    "run_shear_test",
    "scale_to_radius",
    "shear_campaign",
]
