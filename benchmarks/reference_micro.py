"""The micro-parameter sets the DEM benchmarks share, so that their figures stay comparable, and
the calibration's pick for a soil (``--model``, ``--soil C:PHI``).

``MICRO`` is the engine's reference set (the grains of r = 0.02 m the shear, plate and engine
benchmarks measure); ``MICRO_BONDED`` is the same set with the stronger bond that the
single-wheel and co-simulation benchmarks drive on. Imported by the scripts beside it (each
script's folder is on ``sys.path`` when it runs, and each puts the repository there first).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gspknn.dem import MicroParams

MICRO = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=2.0e4)
# c = 12.3 kPa, phi = 44.3 deg in the default shear test
MICRO_BONDED = MICRO.replace(cohesion=5.0e4)


def soil_c_phi(spec: str) -> tuple[float, float]:
    """A ``--soil`` argument ``C:PHI`` (kPa:deg) as (c, phi): an argparse ``type``, so that a
    malformed one is the parser's usage error."""
    try:
        c, phi = (float(v) for v in spec.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected C:PHI (kPa:deg), got {spec!r}") from None
    return c, phi


def calibrated_micro(model: Path, c_kpa: float, phi_deg: float) -> MicroParams:
    """The micro-parameters a calibration (``--model``, joblib) picks for soil (c, phi)."""
    from gspknn.calibration import load_calibration, predict_micro

    micro = MicroParams.from_array(predict_micro(load_calibration(model), c_kpa, phi_deg)[0])
    print(f"soil c {c_kpa} kPa, phi {phi_deg} deg from {model}")
    return micro
