"""Discrete element soil engine on NVIDIA Warp (CPU and CUDA), the direct shear test, the
plate sinkage test and the angle of repose test.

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
from .plate import (
    BekkerFit,
    PlateCampaign,
    PlateResult,
    PlateRig,
    PlateSettings,
    bekker_fit,
    plate_sinkage_campaign,
)
from .repose import (
    HeapProfile,
    ReposeResult,
    ReposeRig,
    ReposeSettings,
    heap_profile,
    repose_test,
)
from .shear import (
    CampaignResult,
    ShearResult,
    ShearRig,
    ShearSettings,
    mohr_coulomb_fit,
    run_shear_test,
    shear_campaign,
    ultimate_strength,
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
    "BekkerFit",
    "CALIBRATION_RANGES",
    "MICRO_NAMES",
    "MICRO_UNITS",
    "Body",
    "CampaignResult",
    "ContactForces",
    "DemError",
    "DemSolver",
    "HeapProfile",
    "MicroParams",
    "NeighbourCapacityError",
    "ParticleSpec",
    "PlateCampaign",
    "PlateResult",
    "PlateRig",
    "PlateSettings",
    "ReposeResult",
    "ReposeRig",
    "ReposeSettings",
    "ShearResult",
    "ShearRig",
    "ShearSettings",
    "SimulationUnstable",
    "SolverSettings",
    "bekker_fit",
    "critical_time_step",
    "heap_profile",
    "mohr_coulomb_fit",
    "plate_sinkage_campaign",
    "repose_test",
    "resolve_device",
    "run_shear_test",
    "scale_to_radius",
    "shear_campaign",
    "ultimate_strength",
]
