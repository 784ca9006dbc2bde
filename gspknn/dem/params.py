"""The DEM micro-parameter vector, the particle specification and their validation.

The paper calibrates five contact parameters {kn, ks, bn, bs, mu} (section III-B). Frictional
spheres alone saturate near a macroscopic friction angle of 22-25 degrees and carry no cohesion,
while the target soils have c = 4-16 kPa and phi = 15-45 degrees, so the calibrated vector here
has seven entries:

===========  =========  =================================================================
name         unit       meaning
===========  =========  =================================================================
kn           N/m        normal contact spring, F_n = kn * delta (delta = overlap)
ks           N/m        tangential contact spring on the Cundall-Strack displacement xi
bn           N s/m      normal dashpot, F_n += -bn * v_n
bs           N s/m      tangential dashpot, F_t += -bs * v_t
mu           -          Coulomb sliding friction, |F_t| <= mu * F_n (+ f_c, see cohesion)
mu_r         -          rolling resistance, |M_r| <= mu_r * R_eff * F_n (elastic-plastic
                        spring-dashpot, stiffness k_r = 2.25 kn mu_r^2 R_eff^2)
cohesion     Pa         adhesive pressure sigma_a: every contact carries a pull
                        f_c = sigma_a * pi * R_eff^2 that fades linearly to zero over a gap
                        of 0.05 R_eff after separation, and an overlapping contact resists
                        sliding up to |F_t| <= mu F_n + f_c (Mohr-Coulomb contact bond)
===========  =========  =================================================================

with R_eff = r_i r_j / (r_i + r_j) for two spheres and R_eff = r_i against a wall.
``CALIBRATION_RANGES`` holds the ranges recommended for the Latin hypercube campaign.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

MICRO_NAMES: tuple[str, ...] = ("kn", "ks", "bn", "bs", "mu", "mu_r", "cohesion")
MICRO_UNITS: dict[str, str] = {
    "kn": "N/m",
    "ks": "N/m",
    "bn": "N s/m",
    "bs": "N s/m",
    "mu": "-",
    "mu_r": "-",
    "cohesion": "Pa",
}

# Ranges for an 80-set Latin hypercube (uniform in each), for 0.02 m grains of 2500 kg/m^3 and
# the default ShearSettings (dense preparation, 15 d box). kn keeps the overlap below 0.2 % of a
# diameter at 100 kPa; ks <= kn; bn and bs stay below about half of critical damping (normal
# restitution about 0.2-0.9), so the time step stays near sqrt(m / kn). mu and mu_r span a peak
# friction angle of about 15-49 deg; the adhesive pressure spans c of about 0-22 kPa
# (c ~ 0.2 sigma_a, nearly independent of mu). Measured (c, phi) are listed in
# gspknn.dem.shear.
CALIBRATION_RANGES: dict[str, tuple[float, float]] = {
    "kn": (2.0e6, 1.0e7),
    "ks": (5.0e5, 2.0e6),
    "bn": (40.0, 250.0),
    "bs": (10.0, 80.0),
    "mu": (0.0, 0.6),
    "mu_r": (0.0, 0.15),
    "cohesion": (0.0, 1.0e5),
}


def _require_finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True)
class MicroParams:
    """The calibrated contact micro-parameters (units in the module docstring)."""

    kn: float = 5.0e6
    ks: float = 2.0e6
    bn: float = 150.0
    bs: float = 40.0
    mu: float = 0.5
    mu_r: float = 0.1
    cohesion: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _require_finite(f.name, getattr(self, f.name))
        for name in ("kn", "ks"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"stiffness {name} must be positive, got {getattr(self, name)}")
        for name in ("bn", "bs", "mu", "mu_r", "cohesion"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")
        if self.mu_r > 1.0:
            raise ValueError(f"rolling resistance mu_r must be at most 1, got {self.mu_r}")

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MicroParams:
        unknown = set(d) - set(MICRO_NAMES)
        if unknown:
            raise ValueError(f"unknown micro-parameters {sorted(unknown)}; known: {MICRO_NAMES}")
        return cls(**{k: float(v) for k, v in d.items()})

    def to_array(self) -> list[float]:
        return [float(getattr(self, k)) for k in MICRO_NAMES]

    @classmethod
    def from_array(cls, values: Any) -> MicroParams:
        vals = list(values)
        if len(vals) != len(MICRO_NAMES):
            raise ValueError(f"expected {len(MICRO_NAMES)} values {MICRO_NAMES}, got {len(vals)}")
        return cls(**dict(zip(MICRO_NAMES, (float(v) for v in vals), strict=True)))

    def replace(self, **changes: float) -> MicroParams:
        d = self.to_dict()
        d.update(changes)
        return MicroParams.from_dict(d)


#: Exponent e of the similarity law x_to = x_from (r_to / r_from)^e (:func:`scale_to_radius`).
SIMILARITY_EXPONENTS: dict[str, int] = {"kn": 1, "ks": 1, "bn": 2, "bs": 2}


def similarity_factors(radius_from: float, radius_to: float) -> dict[str, float]:
    """The factors (r_to / r_from)^e of the micro-parameters that change between similar
    grains (:data:`SIMILARITY_EXPONENTS`); the others are kept."""
    for name, r in (("radius_from", radius_from), ("radius_to", radius_to)):
        if not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"{name} must be positive and finite, got {r}")
    k = radius_to / radius_from
    return {name: k**e for name, e in SIMILARITY_EXPONENTS.items()}


def scale_to_radius(micro: MicroParams, radius_from: float, radius_to: float) -> MicroParams:
    """The micro-parameters of geometrically similar grains of radius ``radius_to``.

    With every length scaled by k = radius_to / radius_from at the same stresses sigma: the
    stiffness number kn / (sigma r), so the relative overlap delta / r, is kept by kn, ks ~ k;
    the damping ratio b / (2 sqrt(k m)) (m ~ r^3) by bn, bs ~ k^2; mu, mu_r and the adhesive
    pressure sigma_a (a stress) are dimensionless or stresses and stay. The rolling stiffness
    2.25 kn mu_r^2 R^2 then scales as k^3, as moments do. The quasi-static strength (c, phi)
    of a sample is then that of the coarser one, up to the sample's grain count; what is not
    kept is the inertial number I = gamma_dot d / sqrt(sigma / rho) of a given shear rate,
    which falls with k.
    """
    f = similarity_factors(radius_from, radius_to)
    return micro.replace(**{name: getattr(micro, name) * x for name, x in f.items()})


@dataclass(frozen=True)
class ParticleSpec:
    """Sphere sizes and material density.

    Radii are drawn uniformly from [radius (1 - spread), radius (1 + spread)]. The defaults are
    the vehicle-scale grains of Chrono's granular terrain node (r = 0.02 m, 2500 kg/m^3).
    """

    radius: float = 0.02
    spread: float = 0.2
    density: float = 2500.0

    def __post_init__(self) -> None:
        r = _require_finite("radius", self.radius)
        s = _require_finite("spread", self.spread)
        rho = _require_finite("density", self.density)
        if r <= 0.0:
            raise ValueError(f"particle radius must be positive, got {r}")
        if rho <= 0.0:
            raise ValueError(f"particle density must be positive, got {rho}")
        if not 0.0 <= s < 1.0:
            raise ValueError(f"radius spread must lie in [0, 1), got {s}")

    @property
    def r_min(self) -> float:
        return self.radius * (1.0 - self.spread)

    @property
    def r_max(self) -> float:
        return self.radius * (1.0 + self.spread)

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def validate_radii_density(radii: Any, density: float) -> None:
    """Raise ValueError unless every radius and the density are finite and positive."""
    import numpy as np

    r = np.asarray(radii, dtype=np.float64)
    if r.ndim != 1 or r.size == 0:
        raise ValueError("radii must be a non-empty 1-D array")
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise ValueError(f"every particle radius must be finite and positive (min {r.min()})")
    rho = _require_finite("density", density)
    if rho <= 0.0:
        raise ValueError(f"particle density must be positive, got {rho}")
