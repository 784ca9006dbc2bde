"""Angle of repose test (a lifted column, as in DEM calibration practice) and the heap's angle.

The direct shear test fixes a set's strength (c, phi) under confinement, the plate test how it
sinks. This test shows how the same grains behave at a free surface with almost no
confinement, where a wheel's rut and bow wave form: a column of grains is released onto a
rough floor and the slope of the heap it leaves is measured. For a cohesionless granular
material the angle of repose lies near its critical-state friction angle; frictionless
spheres spread into a layer a grain or two thick, and rolling resistance (the stand-in for
angular grains) steepens the heap of frictional spheres (Zhou et al., Powder Technol. 2002;
Ai et al., Powder Technol. 2011).

Protocol (one micro-parameter set):

1. Generate ``n_particles`` spheres inside a square column of side ``column`` standing at the
   centre of a square floor of side ``floor``, and settle them as every bed here is settled
   (no cohesion, preparation friction 0.1, no rolling resistance).
2. Switch the set's own parameters on and lift the column's four frictionless walls at
   ``lift_speed`` until their lower edges are two grain diameters above the highest grain.
   The floor is rough (the grains' own mu and mu_r); a low frictionless rim at its edge keeps
   grains that run out on the floor.
3. Run until the rms grain speed falls below ``rest_rms_speed`` or ``rest_max_time`` passes,
   then measure the heap (``heap_profile``).

``heap_profile`` bins the grains by their horizontal distance rho from the heap's axis into
rings one mean diameter wide, takes each ring's surface as the highest grain top in it, and
fits a straight line h(rho) to the rings whose surface lies between ``band`` fractions of the
heap's height (the flank, without the rounded summit and the toe). The angle of repose is
atan(-dh/drho). Two outcomes have no flank to fit, and the result says which:

- ``layer``: the grains spread into a layer at most ``LAYER_DIAMETERS`` mean diameters high
  (frictionless spheres, or spheres that roll freely): angle 0;
- ``standing``: the released column stands as it was (at least ``STANDING_FRACTION`` of its
  height, no flank), its cohesion holding a vertical face, as a cohesive soil does below
  Rankine's critical height H_c = (4 c / gamma) tan(45 deg + phi / 2) (several metres for the
  Table I soils): no angle of repose at this scale (NaN).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from .packing import deposit, lattice_particles, open_box, settle
from .params import MicroParams, ParticleSpec
from .solver import Body, DemSolver, SolverSettings, resolve_device

LAYER_DIAMETERS = 2.5  # a heap no taller than this (mean diameters) is a layer: angle 0
STANDING_FRACTION = 0.9  # a released column this tall or taller, without a flank, stands


@dataclass(frozen=True)
class ReposeSettings:
    """Column, floor and release of the angle of repose test (JSON-friendly via to_dict)."""

    n_particles: int = 2000
    radius: float = 0.02  # m, mean particle radius
    radius_spread: float = 0.2  # radii uniform in r (1 +- spread)
    density: float = 2500.0  # kg/m^3
    column: float = 0.6  # m, inner side of the square column (about as wide as the grains stand)
    floor: float = 2.0  # m, side of the square floor
    rim_height: float = 0.1  # m, the frictionless rim at the floor's edge
    lift_speed: float = 0.1  # m/s, the column walls' upward speed (slow: a static heap)
    prep_friction: float = 0.1  # mu while depositing (mu_r = 0, no cohesion)
    settle_max_time: float = 2.0  # s, the column's deposition
    settle_rms_speed: float = 0.01  # m/s
    rest_max_time: float = 3.0  # s after the walls are clear
    rest_rms_speed: float = 0.005  # m/s
    band: tuple[float, float] = (0.15, 0.85)  # the flank: fractions of the heap's height
    solver: SolverSettings = field(default_factory=SolverSettings)

    def __post_init__(self) -> None:
        ParticleSpec(self.radius, self.radius_spread, self.density)  # validates
        for name in (
            "column",
            "floor",
            "rim_height",
            "lift_speed",
            "prep_friction",
            "settle_max_time",
            "settle_rms_speed",
            "rest_max_time",
            "rest_rms_speed",
        ):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"repose test: {name} must be positive, got {val}")
        if self.n_particles < 10:
            raise ValueError(f"repose test: n_particles must be >= 10, got {self.n_particles}")
        d = 2.0 * self.radius
        if self.column < 2.0 * d:
            raise ValueError(
                f"repose test: column {self.column} m must be at least two grain diameters "
                f"({2.0 * d} m) wide"
            )
        if self.floor < self.column + 8.0 * d:
            raise ValueError(
                f"repose test: floor {self.floor} m must exceed the column {self.column} m by "
                f"at least eight grain diameters ({8.0 * d} m)"
            )
        lo, hi = self.band
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError(f"repose test: band must satisfy 0 <= lo < hi <= 1, got {self.band}")

    @property
    def particle(self) -> ParticleSpec:
        return ParticleSpec(self.radius, self.radius_spread, self.density)

    @classmethod
    def quick(cls, **changes: Any) -> ReposeSettings:
        """A small, fast setting for tests and CI: 500 grains in a 0.4 m column (about 0.2 m
        tall) on a 1.4 m floor, lifted at 0.25 m/s (0.1 m/s gives a heap about 2 degrees
        steeper: 20.6 against 18.9 deg for mu 0.5, mu_r 0.3, seed 1)."""
        base = cls(n_particles=500, column=0.4, floor=1.4, lift_speed=0.25, rest_max_time=2.5)
        return replace(base, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["band"] = list(self.band)
        d["solver"] = self.solver.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ReposeSettings:
        d = dict(d)
        if "solver" in d and not isinstance(d["solver"], SolverSettings):
            d["solver"] = SolverSettings.from_dict(d["solver"])
        if "band" in d:
            d["band"] = tuple(float(b) for b in d["band"])
        return cls(**d)


@dataclass(frozen=True)
class HeapProfile:
    """A heap's surface by rings about its axis and the straight-line fit of its flank.

    status: ``heap`` (the flank fit), ``layer`` (no taller than ``LAYER_DIAMETERS`` mean
    diameters: angle 0) or ``no flank`` (fewer than three rings between the band's fractions
    of the height, as a standing column has: angle NaN)."""

    status: str
    angle_deg: float  # atan(-slope) of the flank fit (signed)
    height_m: float  # the highest grain top above the floor
    radius_m: float  # the ring holding the outermost grain's top (its outer edge)
    rho_m: np.ndarray  # ring centres
    surface_m: np.ndarray  # each ring's highest grain top above the floor (NaN: empty ring)
    flank: np.ndarray  # bool: the rings of the fit
    r2: float  # of the flank fit


def heap_profile(
    positions: np.ndarray,
    radii: np.ndarray,
    axis: tuple[float, float],
    floor_z: float = 0.0,
    ring: float | None = None,
    band: tuple[float, float] = (0.15, 0.85),
) -> HeapProfile:
    """The surface h(rho) of a heap of spheres about the vertical ``axis`` (x, y) and the angle
    of repose from a least-squares line over its flank (the rings whose surface lies between
    ``band`` fractions of the heap's height; module docstring). ``ring`` defaults to one mean
    diameter. A heap no taller than ``LAYER_DIAMETERS`` mean diameters is a ``layer`` (angle
    0); one with fewer than three rings on its flank has ``no flank`` (angle NaN)."""
    x = np.asarray(positions, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    if x.ndim != 2 or x.shape != (r.size, 3) or r.size == 0:
        raise ValueError(f"positions must be an ({r.size}, 3) array, got {x.shape}")
    w = 2.0 * float(r.mean()) if ring is None else float(ring)
    if not w > 0.0:
        raise ValueError(f"ring width must be positive, got {w}")
    rho = np.hypot(x[:, 0] - axis[0], x[:, 1] - axis[1])
    top = x[:, 2] + r - floor_z
    k = np.floor(rho / w).astype(np.int64)
    n_rings = int(k.max()) + 1
    surface = np.full(n_rings, np.nan)
    np.fmax.at(surface, k, top)
    centres = (np.arange(n_rings) + 0.5) * w
    height = float(np.nanmax(surface))
    lo, hi = band
    flank = np.isfinite(surface) & (surface >= lo * height) & (surface <= hi * height)
    radius = float(n_rings * w)
    if height <= LAYER_DIAMETERS * 2.0 * float(r.mean()):
        return HeapProfile("layer", 0.0, height, radius, centres, surface, flank, math.nan)
    if flank.sum() < 3:
        return HeapProfile("no flank", math.nan, height, radius, centres, surface, flank, math.nan)
    slope, intercept = np.polyfit(centres[flank], surface[flank], 1)
    fit = slope * centres[flank] + intercept
    resid = surface[flank] - fit
    ss_tot = float(((surface[flank] - surface[flank].mean()) ** 2).sum())
    r2 = 1.0 - float((resid**2).sum()) / ss_tot if ss_tot > 0.0 else 1.0
    return HeapProfile(
        status="heap",
        angle_deg=math.degrees(math.atan(-float(slope))),  # negative: the flank rises outward
        height_m=height,
        radius_m=radius,
        rho_m=centres,
        surface_m=surface,
        flank=flank,
        r2=r2,
    )


@dataclass
class ReposeResult:
    """One released column: its heap and the run's figures. ``status``: the heap's, or
    ``standing`` where a column without a flank kept ``STANDING_FRACTION`` of its height."""

    status: str
    heap: HeapProfile
    micro: MicroParams
    column_height_m: float  # the settled column's top above the floor
    at_rest: bool  # the rms speed fell below rest_rms_speed within rest_max_time
    rms_speed: float  # m/s at the end
    sim_time_s: float  # after the deposition: the lift and the rest
    settle_time_s: float  # simulated, the deposition
    n_particles: int
    n_outside: int  # grains beyond the floor's edge (0 unless the rim failed)
    dt_s: float
    steps: int
    wall_time_s: float

    @property
    def angle_deg(self) -> float:
        return self.heap.angle_deg


class ReposeRig:
    """A settled column of grains on its floor, reusable for several releases (the column is
    deposited once, with ``micro``'s stiffness and damping, and each release starts from it)."""

    WALLS = ("col_x0", "col_x1", "col_y0", "col_y1")

    def __init__(
        self,
        micro: MicroParams,
        settings: ReposeSettings | None = None,
        seed: int = 0,
        device: str | None = "auto",
    ):
        self.micro = micro
        self.s = s = settings or ReposeSettings()
        self.device = resolve_device(device)
        spec = s.particle
        rng = np.random.default_rng(seed)
        self.axis = (0.5 * s.floor, 0.5 * s.floor)
        c, a = self.axis[0], 0.5 * s.column
        x, r = lattice_particles(
            (c - a, c - a, 0.0), (c + a, c + a, np.inf), spec, s.n_particles, rng
        )
        top = float((x[:, 2] + r).max())
        self.thickness = t = 2.0 * spec.r_max
        bodies = open_box(s.floor, s.floor, s.rim_height, t, mu=0.0)
        bodies[0] = replace(bodies[0], mu=None, mu_r=None)  # rough floor: the grains' own values
        hz = 0.5 * (top + 2.0 * t)
        half = a + t
        bodies += [
            Body("box", (c - a - 0.5 * t, c, hz), (0.5 * t, half, hz), mu=0.0, name="col_x0"),
            Body("box", (c + a + 0.5 * t, c, hz), (0.5 * t, half, hz), mu=0.0, name="col_x1"),
            Body("box", (c, c - a - 0.5 * t, hz), (half, 0.5 * t, hz), mu=0.0, name="col_y0"),
            Body("box", (c, c + a + 0.5 * t, hz), (half, 0.5 * t, hz), mu=0.0, name="col_y1"),
        ]
        prep = micro.replace(mu=s.prep_friction, mu_r=0.0, cohesion=0.0)
        domain = ((0.0, 0.0, 0.0), (s.floor, s.floor, top))
        t0 = time.perf_counter()
        self.solver = DemSolver(
            x, r, spec.density, prep, bodies, s.solver, self.device, domain=domain
        )
        self.settle_time = deposit(self.solver, top, s.settle_max_time, s.settle_rms_speed)
        self.settle_wall_time = time.perf_counter() - t0
        xs = self.solver.positions()
        self.column_height = float((xs[:, 2] + self.solver.radii).max())
        self.snapshot = self.solver.snapshot()

    def release(
        self, micro: MicroParams | None = None, rest_max_time: float | None = None
    ) -> ReposeResult:
        """Lift the column's walls with the grains at ``micro`` (default: the rig's) and
        measure the heap once they are at rest, or ``rest_max_time`` (default: the settings')
        after the walls are clear (module docstring)."""
        s, sv = self.s, self.solver
        micro = self.micro if micro is None else micro
        rest = s.rest_max_time if rest_max_time is None else float(rest_max_time)
        if not (math.isfinite(rest) and rest > 0.0):
            raise ValueError(f"repose test: rest_max_time must be positive, got {rest}")
        t_wall = time.perf_counter()
        sv.restore(self.snapshot)
        sv.set_micro(micro)
        steps0, time0 = sv.n_steps, sv.time
        for w in self.WALLS:
            sv.set_body_velocity(w, velocity=(0.0, 0.0, s.lift_speed))
        sv.advance((self.column_height + 2.0 * self.thickness) / s.lift_speed)
        for w in self.WALLS:
            sv.set_body_velocity(w, velocity=(0.0, 0.0, 0.0))
        settle(sv, rest, rms_speed_tol=s.rest_rms_speed)
        v = sv.velocities()
        rms = math.sqrt(float((v * v).sum(1).mean()))
        xe = sv.positions()
        off = (xe[:, 0] < 0.0) | (xe[:, 0] > s.floor) | (xe[:, 1] < 0.0) | (xe[:, 1] > s.floor)
        heap = heap_profile(xe, sv.radii, self.axis, floor_z=0.0, band=s.band)
        status = heap.status
        if status == "no flank" and heap.height_m >= STANDING_FRACTION * self.column_height:
            status = "standing"
        return ReposeResult(
            status=status,
            heap=heap,
            micro=micro,
            column_height_m=self.column_height,
            at_rest=rms < s.rest_rms_speed,
            rms_speed=rms,
            sim_time_s=sv.time - time0,
            settle_time_s=self.settle_time,
            n_particles=sv.n,
            n_outside=int(off.sum()),
            dt_s=sv.dt,
            steps=sv.n_steps - steps0,
            wall_time_s=time.perf_counter() - t_wall,
        )


def repose_test(
    micro: MicroParams,
    settings: ReposeSettings | None = None,
    seed: int = 0,
    device: str | None = "auto",
) -> ReposeResult:
    """Settle a column of grains, release it with the micro-parameters ``micro`` onto a rough
    floor and measure the heap's angle of repose (module docstring); ``wall_time_s`` includes
    the column's deposition."""
    rig = ReposeRig(micro, settings, seed, device)
    res = rig.release()
    res.wall_time_s += rig.settle_wall_time
    return res
