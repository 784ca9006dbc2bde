"""Plate sinkage test (a bevameter in DEM) and Bekker's pressure-sinkage fit.

The direct shear test (``gspknn.dem.shear``) fixes a soil's strength (c, phi) but not how it
sinks: many micro-parameter sets shear alike and sink differently. This test measures the
other half of what a wheel feels, the pressure-sinkage relation that Bekker's law describes,

    p = (kc / b + kphi) z^n = k(b) z^n                                    (Bekker 1956)

with b the smaller side of the plate, so that a set's sinkage can be compared with the law
that the ``bekker`` terrain uses (``gspknn.cosim.terrains.BekkerSoil.k``).

Protocol (one micro-parameter set, square plates of widths b_i):

1. Generate ``n_particles`` spheres in an L x W open box and settle them as the shear samples
   and the co-simulation's beds are settled (no cohesion, preparation friction 0.1, no rolling
   resistance); the settled bed is kept as a snapshot and every plate starts from it.
2. Switch the set's own parameters on, put a rigid square plate (mu: the particle friction,
   or ``plate_friction``) centred over the bed with its underside just above the highest grain
   under it, and drive it down at the constant speed ``speed`` (velocity control, as a
   bevameter) until its sinkage reaches ``max_sinkage``.
3. The sinkage z is the depth of the underside below the bed's free surface (``bed_height``:
   the mean top of the highest 2 % of the grains); the pressure is p = F_z / b^2, the mean of
   the plate's reaction over each of ``n_records`` records.

``bekker_fit`` fits log p = log k_i + n log z over the records with z >= ``fit_from`` x
``max_sinkage`` (the shallowest records feel the single grains of the surface), with one
exponent n for all plates, and then kc, kphi from k(b_i) = kc / b_i + kphi (least squares;
exact for two plates). kc may come out negative: a granular bed whose modulus grows with the
plate's width (as Reece's frictional term gamma b k'phi does).

Side walls are frictionless and the plate's edge stays ``(L - b) / 2`` from them; a bearing
failure reaches about b to 2 b sideways, so a wide plate in a narrow box is stiffened by the
walls. The default box (0.8 m, 4500 grains of r = 0.02 m, a bed about 0.4 m deep) and plates
(0.15 and 0.25 m) keep 6-8 grain diameters between plate and wall.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from .packing import bed_height, deposit, lattice_particles, open_box
from .params import MicroParams, ParticleSpec
from .solver import Body, DemSolver, SolverSettings, resolve_device


@dataclass(frozen=True)
class PlateSettings:
    """Geometry, bed and loading of the plate sinkage test (JSON-friendly via to_dict)."""

    length: float = 0.8  # m, inner box length
    width: float = 0.8  # m, inner box width
    n_particles: int = 4500
    radius: float = 0.02  # m, mean particle radius
    radius_spread: float = 0.2  # radii uniform in r (1 +- spread)
    density: float = 2500.0  # kg/m^3
    plate_widths: tuple[float, ...] = (0.15, 0.25)  # m, sides of the square plates
    speed: float = 0.1  # m/s, plate speed (a bevameter's is a few cm/s)
    max_sinkage: float = 0.1  # m
    n_records: int = 50  # points on the pressure-sinkage curve
    fit_from: float = 0.2  # fit records with z >= fit_from * max_sinkage
    plate_friction: float | None = None  # None: particle mu
    plate_adhesive: bool = False  # the soil's cohesion also acts on the plate
    prep_friction: float = 0.1  # mu while depositing (mu_r = 0, no cohesion)
    settle_max_time: float = 2.0  # s
    settle_rms_speed: float = 0.01  # m/s
    solver: SolverSettings = field(default_factory=SolverSettings)

    def __post_init__(self) -> None:
        ParticleSpec(self.radius, self.radius_spread, self.density)  # validates
        for name in ("length", "width", "speed", "max_sinkage", "prep_friction"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"plate test: {name} must be positive, got {val}")
        if self.n_particles < 1:
            raise ValueError(f"plate test: n_particles must be >= 1, got {self.n_particles}")
        if self.n_records < 3:
            raise ValueError(f"plate test: n_records must be >= 3, got {self.n_records}")
        if not 0.0 < self.fit_from < 1.0:
            raise ValueError(f"plate test: fit_from must lie in (0, 1), got {self.fit_from}")
        if len(self.plate_widths) < 1:
            raise ValueError("plate test: plate_widths needs at least one width")
        d = 2.0 * self.radius
        for b in self.plate_widths:
            if not (math.isfinite(b) and b >= 2.0 * d):
                raise ValueError(
                    f"plate test: plate width {b} m must be at least two grain diameters "
                    f"({2.0 * d} m)"
                )
            if b > min(self.length, self.width) - 4.0 * d:
                raise ValueError(
                    f"plate test: plate width {b} m leaves less than two grain diameters to the "
                    f"walls of the {self.length} x {self.width} m box"
                )
        if self.plate_friction is not None and not self.plate_friction >= 0.0:
            raise ValueError(f"plate test: plate_friction must be >= 0, got {self.plate_friction}")

    @property
    def particle(self) -> ParticleSpec:
        return ParticleSpec(self.radius, self.radius_spread, self.density)

    @classmethod
    def quick(cls, **changes: Any) -> PlateSettings:
        """A small, fast setting for tests and CI: 900 grains in a 0.4 m box (a bed about
        0.25 m deep), one 0.12 m plate driven 6 cm in. Walls near the plate: trends only."""
        base = cls(
            length=0.4,
            width=0.4,
            n_particles=900,
            plate_widths=(0.12,),
            speed=0.1,
            max_sinkage=0.06,
            n_records=24,
            settle_max_time=1.5,
            settle_rms_speed=0.02,
        )
        return replace(base, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["plate_widths"] = list(self.plate_widths)
        d["solver"] = self.solver.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlateSettings:
        d = dict(d)
        if "solver" in d and not isinstance(d["solver"], SolverSettings):
            d["solver"] = SolverSettings.from_dict(d["solver"])
        if "plate_widths" in d:
            d["plate_widths"] = tuple(float(b) for b in d["plate_widths"])
        return cls(**d)


@dataclass
class PlateResult:
    """One plate driven into the bed: the pressure-sinkage curve."""

    plate_width_m: float
    sinkage_m: np.ndarray  # below the bed's free surface, at the end of each record
    pressure_pa: np.ndarray  # mean F_z / b^2 over each record
    support_force_n: np.ndarray  # the box's (bottom and walls) mean z reaction over each record
    surface_m: float  # the bed's free surface (bed_height)
    first_contact_m: float  # top of the highest grain under the plate (its underside starts
    # 0.05 r above it)
    unit_weight_n_m3: float  # the bed's bulk unit weight: the grains' weight / (L W surface)
    n_particles: int
    dt_s: float
    steps: int
    wall_time_s: float

    def mean_pressure(self, z_lo: float, z_hi: float) -> float:
        """Mean pressure (Pa) of the records with z_lo <= z <= z_hi (m): a dense bed's curve
        is jagged at a few grains across the plate, so compare means over a sinkage range."""
        sel = (self.sinkage_m >= z_lo) & (self.sinkage_m <= z_hi)
        if not sel.any():
            raise ValueError(
                f"no record with sinkage in {z_lo}-{z_hi} m (recorded "
                f"{self.sinkage_m[0]:.4f}-{self.sinkage_m[-1]:.4f} m)"
            )
        return float(self.pressure_pa[sel].mean())

    def pressure_at(self, z: float) -> float:
        """Pressure (Pa) at sinkage z (m), interpolated linearly between records."""
        if not self.sinkage_m[0] <= z <= self.sinkage_m[-1]:
            raise ValueError(
                f"sinkage {z} m outside the recorded {self.sinkage_m[0]:.4f}-"
                f"{self.sinkage_m[-1]:.4f} m"
            )
        return float(np.interp(z, self.sinkage_m, self.pressure_pa))


@dataclass(frozen=True)
class BekkerFit:
    """p = k(b) z^n over the plates; k(b) = kc / b + kphi. SI units: k in N/m^(n+2), kc in
    N/m^(n+1), kphi in N/m^(n+2); r2 of the log-log fit."""

    n: float
    kc: float
    kphi: float
    k: tuple[float, ...]  # k(b_i), one per plate
    widths: tuple[float, ...]
    r2: float

    def pressure(self, width: float, sinkage: Any) -> np.ndarray:
        """Bekker's p = (kc / b + kphi) z^n, Pa."""
        return (self.kc / width + self.kphi) * np.asarray(sinkage, dtype=np.float64) ** self.n


def bekker_fit(curves: Any, z_min: float = 0.0) -> BekkerFit:
    """Fit Bekker's law to pressure-sinkage curves ``(width, z, p)`` (m, m, Pa), one per plate.

    log p = log k_i + n log z by least squares, with one n for all plates and one k_i per
    plate, over the points with z >= ``z_min`` (m) and p > 0. Then
    kc and kphi from k_i = kc / b_i + kphi (least squares; with one plate kc = 0 and
    kphi = k_1, Bekker's single-width modulus).
    """
    rows, rhs, widths = [], [], []
    curves = list(curves)
    if not curves:
        raise ValueError("bekker_fit needs at least one curve")
    m = len(curves)
    for i, (b, z, p) in enumerate(curves):
        z = np.asarray(z, dtype=np.float64)
        p = np.asarray(p, dtype=np.float64)
        if z.shape != p.shape or z.ndim != 1:
            raise ValueError("each curve needs 1-D sinkage and pressure arrays of equal length")
        if not (math.isfinite(b) and b > 0.0):
            raise ValueError(f"plate width must be positive, got {b}")
        keep = (z >= z_min) & (z > 0.0) & (p > 0.0)
        keep &= np.isfinite(z) & np.isfinite(p)
        if keep.sum() < 2:
            raise ValueError(
                f"plate {b} m: fewer than two points with positive sinkage and pressure to fit"
            )
        for zz, pp in zip(z[keep], p[keep], strict=True):
            row = np.zeros(m + 1)
            row[i] = 1.0
            row[m] = math.log(zz)
            rows.append(row)
            rhs.append(math.log(pp))
        widths.append(float(b))
    a = np.asarray(rows)
    y = np.asarray(rhs)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    ss_tot = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float((resid**2).sum()) / ss_tot if ss_tot > 0.0 else 1.0
    k = np.exp(coef[:m])
    n = float(coef[m])
    if m == 1:
        kc, kphi = 0.0, float(k[0])
    else:
        design = np.stack([1.0 / np.asarray(widths), np.ones(m)], axis=1)
        (kc, kphi), *_ = np.linalg.lstsq(design, k, rcond=None)
    return BekkerFit(n, float(kc), float(kphi), tuple(float(v) for v in k), tuple(widths), r2)


def bearing_capacity_factors(phi_deg: float) -> tuple[float, float, float]:
    """Vesic's (1973) bearing capacity factors (N_c, N_q, N_gamma) at friction angle phi:
    N_q = e^(pi tan phi) tan^2(45 deg + phi / 2) (Prandtl, Reissner), N_c = (N_q - 1) cot phi
    (pi + 2 at phi = 0), N_gamma = 2 (N_q + 1) tan phi."""
    if not 0.0 <= phi_deg < 90.0:
        raise ValueError(f"friction angle must lie in [0, 90) degrees, got {phi_deg}")
    t = math.tan(math.radians(phi_deg))
    n_q = math.exp(math.pi * t) * math.tan(math.radians(45.0 + 0.5 * phi_deg)) ** 2
    n_c = (n_q - 1.0) / t if t > 0.0 else math.pi + 2.0
    return n_c, n_q, 2.0 * (n_q + 1.0) * t


def bearing_capacity(
    cohesion: float,
    phi_deg: float,
    width: float,
    length: float,
    unit_weight: float,
    depth: float = 0.0,
) -> float:
    """Ultimate bearing pressure (Pa) of a rigid rectangular footing B x L (B <= L) at depth D
    in a Mohr-Coulomb soil (c Pa, phi deg, gamma N/m^3), Vesic (1973) with De Beer's shape
    factors and no depth factors:

        q_ult = s_c c N_c + s_q gamma D N_q + s_gamma gamma B N_gamma / 2,
        s_c = 1 + (B / L)(N_q / N_c),  s_q = 1 + (B / L) tan phi,  s_gamma = 1 - 0.4 B / L.

    A reference for the plate test's plateau, not a prediction of it: the theory assumes a
    continuum in general shear failure, the DEM plate is a few grains wide."""
    b, ll = sorted((float(width), float(length)))
    if not b > 0.0 or not unit_weight > 0.0 or cohesion < 0.0 or depth < 0.0:
        raise ValueError("bearing_capacity needs B, L, gamma > 0 and c, D >= 0")
    n_c, n_q, n_g = bearing_capacity_factors(phi_deg)
    ratio = b / ll
    s_c = 1.0 + ratio * n_q / n_c
    s_q = 1.0 + ratio * math.tan(math.radians(phi_deg))
    s_g = 1.0 - 0.4 * ratio
    return (
        s_c * cohesion * n_c + s_q * unit_weight * depth * n_q + 0.5 * s_g * unit_weight * b * n_g
    )


class PlateRig:
    """A settled bed in an open box, reusable for several plates."""

    def __init__(
        self,
        micro: MicroParams,
        settings: PlateSettings | None = None,
        seed: int = 0,
        device: str | None = "auto",
    ):
        self.micro = micro
        self.s = s = settings or PlateSettings()
        self.device = resolve_device(device)
        spec = s.particle
        rng = np.random.default_rng(seed)
        x, r = lattice_particles(
            (0.0, 0.0, 0.0), (s.length, s.width, np.inf), spec, s.n_particles, rng
        )
        top = float((x[:, 2] + r).max())
        t = 2.0 * spec.r_max
        self.thickness = t
        wall_h = top + s.max_sinkage + 4.0 * t
        bodies = open_box(s.length, s.width, wall_h, t, mu=0.0)
        bodies[0] = replace(bodies[0], mu=None)  # a rough bottom, frictionless side walls
        half = 0.5 * max(s.plate_widths)
        bodies.append(
            Body(
                "box",
                (0.5 * s.length, 0.5 * s.width, wall_h + 2.0 * t),
                (half, half, 0.5 * t),
                mu=s.plate_friction,
                adhesive=s.plate_adhesive,
                name="plate",
            )
        )
        self.plate = len(bodies) - 1
        prep = micro.replace(mu=s.prep_friction, mu_r=0.0, cohesion=0.0)
        t0 = time.perf_counter()
        self.solver = DemSolver(x, r, spec.density, prep, bodies, s.solver, device)
        self.settle_time = deposit(self.solver, top, s.settle_max_time, s.settle_rms_speed)
        self.settle_wall_time = time.perf_counter() - t0
        self.snapshot = self.solver.snapshot()

    def run(self, plate_width: float, micro: MicroParams | None = None) -> PlateResult:
        """Drive a square plate of side ``plate_width`` (m) into the settled bed."""
        s, sv = self.s, self.solver
        b = float(plate_width)
        if not (math.isfinite(b) and 0.0 < b <= max(s.plate_widths)):
            raise ValueError(
                f"plate width {plate_width} m must be positive and at most the rig's largest, "
                f"{max(s.plate_widths)} m"
            )
        t_wall = time.perf_counter()
        sv.restore(self.snapshot)
        sv.set_micro(self.micro if micro is None else micro)
        x = sv.positions()
        rad = sv.radii
        surface = bed_height(x, rad)
        cx, cy = 0.5 * s.length, 0.5 * s.width
        under = (np.abs(x[:, 0] - cx) < 0.5 * b + rad) & (np.abs(x[:, 1] - cy) < 0.5 * b + rad)
        contact = float((x[under, 2] + rad[under]).max()) if under.any() else surface
        z0 = contact + 0.05 * s.radius  # underside, just clear of the highest grain under it
        t = self.thickness
        g = -float(s.solver.gravity[2])
        sv.set_body_pose(
            self.plate, position=(cx, cy, z0 + 0.5 * t), size=(0.5 * b, 0.5 * b, 0.5 * t)
        )
        sv.set_body_velocity(self.plate, velocity=(0.0, 0.0, -s.speed))
        travel = z0 - (surface - s.max_sinkage)
        step_time = sv.substeps * sv.dt
        steps = max(1, round(travel / s.speed / s.n_records / step_time))
        sv.reset_body_forces()
        z_rec, p_rec, f_box = [], [], []
        n_steps = 0
        for _ in range(s.n_records):
            sv.step(steps, check_interval=steps)
            n_steps += steps
            f, _ = sv.body_forces()
            underside = float(sv.body_positions()[self.plate, 2] - 0.5 * t)
            z_rec.append(surface - underside)
            p_rec.append(f[self.plate, 2] / (b * b))
            f_box.append(float(f[: self.plate, 2].sum()))
        sv.set_body_velocity(self.plate, velocity=(0.0, 0.0, 0.0))
        return PlateResult(
            plate_width_m=b,
            sinkage_m=np.asarray(z_rec),
            pressure_pa=np.asarray(p_rec),
            support_force_n=np.asarray(f_box),
            surface_m=surface,
            first_contact_m=contact,
            unit_weight_n_m3=float(sv.masses.sum()) * g / (s.length * s.width * surface),
            n_particles=sv.n,
            dt_s=sv.dt,
            steps=n_steps,
            wall_time_s=time.perf_counter() - t_wall,
        )


@dataclass
class PlateCampaign:
    """Every plate of the settings on one settled bed, and Bekker's fit over them."""

    fit: BekkerFit
    results: list[PlateResult]
    settle_time_s: float  # simulated
    settle_wall_time_s: float


def plate_sinkage_campaign(
    micro: MicroParams,
    settings: PlateSettings | None = None,
    seed: int = 0,
    device: str | None = "auto",
) -> PlateCampaign:
    """Settle one bed, drive each plate of ``settings.plate_widths`` into it and fit Bekker's
    law (``bekker_fit`` from ``fit_from`` x ``max_sinkage``)."""
    rig = PlateRig(micro, settings, seed, device)
    s = rig.s
    results = [rig.run(b) for b in s.plate_widths]
    curves = [(r.plate_width_m, r.sinkage_m, r.pressure_pa) for r in results]
    fit = bekker_fit(curves, z_min=s.fit_from * s.max_sinkage)
    return PlateCampaign(fit, results, rig.settle_time, rig.settle_wall_time)
