"""The plate pressure as a third calibration target (an option of section III-B).

The direct shear test fixes (c, phi) and leaves free how the bed sinks: sets that shear alike
carry plate pressures up to 2.4 times apart, and the DEM tyre's pull ranks with the plate's
pressure, not with phi (docs/dem_soil.md). With ``calibration.plate.enabled`` each
Latin-hypercube set also takes a plate sinkage test (``gspknn.dem.plate``), the SVM maps
(c, phi, p) back to the micro-parameters, and a terrain of strength (c, phi) is asked for the
pressure that the ``bekker`` terrain's law gives it (:class:`PlateTarget`), so the DEM bed
sinks as the Bekker-Wong vehicle's soil does.

The target law is Reece's, as ``BekkerSoil.from_c_phi`` builds it (Reece 1965; Wong, Theory
of Ground Vehicles, ch. 2):

    p(z) = (c k'c + gamma b k'phi) (z / b)^n

with the clayey-soil class moduli, averaged over the sinkage window [z1, z2] of the plate
record (the DEM's pressure is the mean of its records there):

    p_mean = k(b) (z2^(n+1) - z1^(n+1)) / ((n + 1)(z2 - z1)),   k(b) = (c k'c + gamma b k'phi) / b^n

In that law phi does not act, so the target grows with c alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gspknn.dem.plate import PlateSettings


@dataclass(frozen=True)
class PlateTarget:
    """The plate pressure a terrain of strength (c, phi) is calibrated to: Reece's law of the
    ``bekker`` terrain for a square plate of side ``width`` (m), averaged over the sinkage
    window ``sinkage`` = (z1, z2) (m below the free surface)."""

    width: float = 0.15
    sinkage: tuple[float, float] = (0.05, 0.10)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width > 0.0):
            raise ValueError(f"calibration.plate.width must be positive, got {self.width}")
        z1, z2 = (float(z) for z in self.sinkage)
        if not (math.isfinite(z1) and math.isfinite(z2) and 0.0 <= z1 < z2):
            raise ValueError(
                f"calibration.plate.sinkage_m must be [z1, z2] with 0 <= z1 < z2, got "
                f"{list(self.sinkage)}"
            )

    def pressure_kpa(self, c_kpa: Any, phi_deg: Any) -> np.ndarray:
        """Mean Reece pressure (kPa) over the window, for each (c kPa, phi deg)."""
        from gspknn.cosim.terrains import BekkerSoil

        c = np.atleast_1d(np.asarray(c_kpa, dtype=np.float64))
        phi = np.atleast_1d(np.asarray(phi_deg, dtype=np.float64))
        if c.shape != phi.shape or c.ndim != 1:
            raise ValueError(f"c and phi must be equal-length 1-D, got {c.shape}, {phi.shape}")
        z1, z2 = self.sinkage
        out = np.empty_like(c)
        for i, (ci, pi) in enumerate(zip(c, phi, strict=True)):
            soil = BekkerSoil.from_c_phi(float(ci), float(pi))
            n = soil.n
            mean_zn = (z2 ** (n + 1.0) - z1 ** (n + 1.0)) / ((n + 1.0) * (z2 - z1))
            out[i] = soil.k(self.width) * mean_zn / 1e3
        return out

    @classmethod
    def from_params(cls, plate: dict[str, Any]) -> PlateTarget:
        """The target of a ``calibration.plate`` config section."""
        return cls(float(plate["width"]), tuple(float(z) for z in plate["sinkage_m"]))


def plate_settings(plate: dict[str, Any]) -> PlateSettings:
    """The PlateSettings of a ``calibration.plate`` section: a preset plus overrides, one
    plate of the target's width, driven at least to the window's end."""
    from gspknn.dem.plate import PlateSettings

    base = PlateSettings.quick() if plate.get("preset") == "quick" else PlateSettings()
    d = base.to_dict()
    d.update(plate.get("overrides", {}))
    target = PlateTarget.from_params(plate)
    d["plate_widths"] = [target.width]
    try:
        settings = PlateSettings.from_dict(d)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"calibration.plate: {exc}") from exc
    z2 = target.sinkage[1]
    if z2 > settings.max_sinkage + 1e-12:
        raise ValueError(
            f"calibration.plate.sinkage_m ends at {z2} m, beyond the plate's max_sinkage "
            f"{settings.max_sinkage} m"
        )
    return settings
