"""Split-box direct shear test and the Mohr-Coulomb fit (paper section III-B, Fig. 3).

Protocol (one micro-parameter set, pressures sigma in e.g. {25, 50, 100} kPa):

1. Generate ``n_particles`` spheres on a jittered lattice inside an L x W box and settle them
   under gravity without cohesion and with a low preparation friction (``prep_friction`` = 0.1,
   no rolling resistance), which gives every set the same dense initial state (solid fraction
   about 0.6); ``prep_friction=None`` deposits with the set's own friction instead (looser for
   rough grains). The set's parameters, adhesion included, are switched on at consolidation.
   The settled sample is kept as a snapshot and every pressure starts from it.
2. Consolidate: a rigid platen, free along z with mass M_p (one grain layer,
   rho_s 0.6 A 2 r) and a near-critical dashpot, is loaded by a force ramped to
   F = sigma A - W_up (W_up: weight of the grains above the shear plane, so that the normal
   stress on the shear plane is sigma) until the platen force is within tolerance and the rms
   grain speed is low.
3. Shear: the shear plane is put at mid-height of the consolidated sample, and the upper frame
   and the platen move along +x at v = 10 I sqrt(sigma / rho_s), which gives the inertial
   number I = gamma_dot d / sqrt(sigma / rho_s) with gamma_dot = v / (10 d) (a shear band of ten
   mean diameters). The shear stress is tau = (F_x(lower frame) - F_x(upper frame)) / (2 A),
   the mean of the two frames' reactions; sigma_n = (F_z(platen) + W_up) / A; A = L W
   (nominal area). The peak is the maximum of the curve after a centred moving average over
   ``peak_window`` records; the ultimate strength is the mean of tau and sigma_n over the
   last ``ultimate_fraction`` of the travel (``ultimate_strength``).

Side walls are frictionless; the bottom and the platen are rough (particle friction).

Measured with the default settings of their time (2500 grains, 15 x 15 x ~11 d box, I = 2e-3,
seed 1; kn = 5e6 N/m, ks = 2.5e6 N/m, bn = 150 N s/m, bs = 50 N s/m; CPU):

====  =====  ===========  =========  =========
mu    mu_r   sigma_a kPa  c kPa      phi deg
====  =====  ===========  =========  =========
0.0   0.0    0            -0.1       14.9
0.1   0.0    0            0.1        23.8
0.3   0.05   0            1.4        33.9
0.5   0.1    0            2.0        40.9
0.6   0.15   0            0.3        46.1
0.9   0.3    0            9.3        52.8
0.5   0.1    50           12.3       44.3
0.0   0.0    100          19.1       21.5
0.05  0.0    100          17.8       26.3
0.6   0.15   100          22.2       48.7
====  =====  ===========  =========  =========

All fits have R^2 >= 0.987. Dry samples show |c| <= 2 kPa except at very high friction, where
the dilatancy falls with pressure and bends the envelope (apparent c = 9 kPa at mu = 0.9,
mu_r = 0.3). Seed-to-seed scatter of one set (mu 0.5, mu_r 0.1, sigma_a 50 kPa, seeds 0-2):
c = 10.6 +- 0.5 kPa, phi = 42.0 +- 1.1 deg (1 sd). The quick setting's
7.5 d box inflates phi by 5-9 deg and the c of cohesive sets by up to a factor of two: use it
for trends only.

The default inertial number is 4e-3 since 2026-12-15 (2e-3 before): the shear phase takes most
of a test, and the strength does not move beyond the packings' scatter between the two (seed 1,
``benchmarks/bench_shear.py --inertial-number``, CPU):

============================  =============  =============  =============  =============
set (mu, mu_r, sigma_a kPa)   I = 2e-3       I = 4e-3       I = 6e-3       I = 8e-3
============================  =============  =============  =============  =============
0.5, 0.1, 50                  12.3, 44.3     11.7, 43.8     14.3, 42.4     12.5, 43.1
0.25, 0.05, 30                9.3, 33.4      9.1, 33.7      9.7, 33.4      10.0, 33.6
wall s (three pressures)      105            68             52-55          46-49
============================  =============  =============  =============  =============

(c kPa, phi deg.) At I = 0.03 the same first set gives 28.4 kPa, 52.9 deg: the grains are
rate-strengthening well above these rates.

The DEM step (``solver.dt_fraction`` of the critical step, 0.5 by default): over 5-10 seeds of
the set (0.5, 0.1, 20 kPa) the steps 0.125, 0.5 and 1.0 give the same (c, phi) within the
packings' scatter (7.4 +- 0.9 kPa, 42.0 +- 2.2 deg; 7.3 +- 2.3, 42.3 +- 1.6; 6.6 +- 1.1,
42.1 +- 1.5), 0.25 gives 5.7 +- 1.1 kPa and 44.3 +- 1.1 deg, and that shift follows the step
of the deposition, not of the shear phase (``bench_shear.py --dt-fraction``,
``--prep-dt-fraction``). Over the calibration's 80 sets the step 1.0 raises phi by 1.6 deg
on those of 25-32 deg, so the solver's default stays 0.5 (docs/dem_soil.md, "The time
step"). With the deposit at 0.5, consolidating and shearing at 1.0 (``shear_dt_fraction``)
gives the 0.5 run's strength: over the 80 sets dc -0.10 +- 1.20 kPa, dphi +0.04 +- 0.86
deg, in 0.67 of a job's time (the deposit keeps its cost). The workflow's config does so
since 2026-12-18; the field's own default (None) keeps the solver's step throughout.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from .packing import bed_height, deposit, lattice_particles, packing_fraction
from .params import MicroParams, ParticleSpec
from .solver import Body, DemSolver, SolverSettings, resolve_device

# body order inside the split box
_BOTTOM, _LX0, _LX1, _LY0, _LY1, _UX0, _UX1, _UY0, _UY1, _PLATEN = range(10)
_LOWER = (_BOTTOM, _LX0, _LX1, _LY0, _LY1)
_UPPER = (_UX0, _UX1, _UY0, _UY1, _PLATEN)


@dataclass(frozen=True)
class ShearSettings:
    """Geometry, sample and loading of the direct shear test (JSON-friendly via to_dict)."""

    length: float = 0.6  # m, inner box length along the shear direction x
    width: float = 0.6  # m, inner box width
    n_particles: int = 2500
    radius: float = 0.02  # m, mean particle radius
    radius_spread: float = 0.2  # radii uniform in r (1 +- spread)
    density: float = 2500.0  # kg/m^3
    inertial_number: float = 4.0e-3  # sets the shear velocity (module docstring)
    shear_strain: float = 0.1  # shear displacement / length
    accel_strain: float = 0.005  # the frame speed ramps up linearly over this displacement / L
    platen_damping_ratio: float = 0.1  # platen dashpot, fraction of critical on the bed estimate
    n_records: int = 100  # points on the tau-displacement curve
    peak_window: int = 5  # records in the moving average used for the peak
    ultimate_fraction: float = 0.2  # last part of the travel averaged for the ultimate strength
    side_wall_friction: float = 0.0
    boundary_friction: float | None = None  # bottom and platen; None: particle mu
    prep_friction: float | None = 0.1  # mu while depositing (mu_r = 0); None: the set's own
    settle_max_time: float = 2.0  # s
    settle_rms_speed: float = 0.01  # m/s
    # DEM step of consolidation and shear, as a fraction of the critical step; None: the
    # solver's (dt_fraction) throughout. The deposit keeps the solver's step (module docstring)
    shear_dt_fraction: float | None = None
    load_ramp_time: float = 0.05  # s
    consolidation_min_time: float = 0.05  # s after the ramp
    consolidation_max_time: float = 0.6  # s after the ramp
    consolidation_tol: float = 0.02  # relative platen-force error
    consolidation_rms_speed: float = 0.01  # m/s
    solver: SolverSettings = field(default_factory=SolverSettings)

    def __post_init__(self) -> None:
        ParticleSpec(self.radius, self.radius_spread, self.density)  # validates
        for name in ("length", "width", "inertial_number", "shear_strain", "load_ramp_time"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.n_particles < 1 or self.n_records < 3 or self.peak_window < 1:
            raise ValueError("n_particles >= 1, n_records >= 3 and peak_window >= 1 required")
        if not 0.0 < self.ultimate_fraction <= 1.0:
            raise ValueError(f"ultimate_fraction must lie in (0, 1], got {self.ultimate_fraction}")
        if min(self.length, self.width) < 6.0 * self.radius:
            raise ValueError("the box must be at least three particle diameters wide")
        f = self.shear_dt_fraction
        if f is not None and not (math.isfinite(f) and 0.0 < f <= 1.0):
            raise ValueError(f"shear_dt_fraction must lie in (0, 1], got {f}")

    @property
    def particle(self) -> ParticleSpec:
        return ParticleSpec(self.radius, self.radius_spread, self.density)

    @classmethod
    def quick(cls, **changes: Any) -> ShearSettings:
        """A small, fast setting for tests and CI: 500 grains in a 7.5 d box, I = 5e-3. Its
        (c, phi) carry box-size effects of several kPa and degrees; use it for trends only."""
        base = cls(
            length=0.3,
            width=0.3,
            n_particles=500,
            inertial_number=5.0e-3,
            shear_strain=0.08,
            n_records=40,
            peak_window=5,
            settle_max_time=1.5,
            settle_rms_speed=0.02,
            load_ramp_time=0.03,
            consolidation_min_time=0.02,
            consolidation_max_time=0.3,
            consolidation_tol=0.03,
            consolidation_rms_speed=0.02,
        )
        return replace(base, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["solver"] = self.solver.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ShearSettings:
        d = dict(d)
        if "solver" in d and not isinstance(d["solver"], SolverSettings):
            d["solver"] = SolverSettings.from_dict(d["solver"])
        return cls(**d)


@dataclass
class ShearResult:
    """One direct shear test: the curve and its summary."""

    normal_stress_target_pa: float
    tau_peak_pa: float
    sigma_at_peak_pa: float
    displacement_at_peak_m: float
    tau_ultimate_pa: float  # mean over the last ultimate_fraction of the travel
    sigma_ultimate_pa: float
    inertial_number: float
    shear_velocity_m_s: float
    packing_fraction: float
    sample_height_m: float
    n_particles: int
    dt_s: float
    wall_time_s: float
    curve: dict[str, np.ndarray]

    def to_frame(self) -> Any:
        """The curve as a pandas DataFrame (pandas imported lazily)."""
        import pandas as pd

        df = pd.DataFrame(self.curve)
        df["normal_stress_target_pa"] = self.normal_stress_target_pa
        return df

    def summary(self) -> dict[str, float]:
        return {k: v for k, v in asdict(self).items() if k != "curve"}


class CampaignResult(NamedTuple):
    """(c in kPa, phi in degrees, R^2 of the fit, one ShearResult per pressure)."""

    c_kpa: float
    phi_deg: float
    r2: float
    results: list[ShearResult]

    def ultimate(self) -> tuple[float, float, float]:
        """The Mohr-Coulomb fit of the ultimate (end-of-travel) strength: (c kPa, phi deg,
        R^2). The stresses are on the nominal area, as the peak's are. At the end of the
        travel the halves overlap on (L - travel) / L of it: on the overlap phi is the same
        and c larger by the inverse ratio (1.11 at the default 0.1 of travel)."""
        c, phi, r2 = mohr_coulomb_fit(
            [r.sigma_ultimate_pa for r in self.results], [r.tau_ultimate_pa for r in self.results]
        )
        return c / 1.0e3, phi, r2


def mohr_coulomb_fit(sigma: Any, tau_peak: Any) -> tuple[float, float, float]:
    """Least-squares tau = c + sigma tan(phi); returns (c in the units of tau, phi in degrees,
    R^2). Needs at least two distinct normal stresses."""
    s = np.asarray(sigma, dtype=np.float64)
    t = np.asarray(tau_peak, dtype=np.float64)
    if s.shape != t.shape or s.ndim != 1 or s.size < 2:
        raise ValueError("sigma and tau_peak must be 1-D arrays of equal length >= 2")
    if not (np.isfinite(s).all() and np.isfinite(t).all()):
        raise ValueError("sigma and tau_peak must be finite")
    if np.ptp(s) == 0.0:
        raise ValueError("at least two distinct normal stresses are needed")
    slope, intercept = np.polyfit(s, t, 1)
    resid = t - (intercept + slope * s)
    ss_tot = float(((t - t.mean()) ** 2).sum())
    r2 = 1.0 - float((resid**2).sum()) / ss_tot if ss_tot > 0.0 else 1.0
    return float(intercept), float(math.degrees(math.atan(slope))), r2


def ultimate_strength(
    displacement: Any, tau: Any, sigma: Any, fraction: float
) -> tuple[float, float]:
    """(tau, sigma_n) averaged over the records of the last ``fraction`` of the travel: the
    ultimate strength of the test, which is the critical state's where the curve has levelled
    off (a dense sample past its peak, sheared far enough)."""
    d = np.asarray(displacement, dtype=np.float64)
    if d.size == 0 or not 0.0 < fraction <= 1.0:
        raise ValueError("a non-empty curve and a fraction in (0, 1] are needed")
    tail = d >= (1.0 - fraction) * d[-1]
    return float(np.mean(np.asarray(tau)[tail])), float(np.mean(np.asarray(sigma)[tail]))


def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average; the window shrinks at the ends."""
    y = np.asarray(y, dtype=np.float64)
    if window <= 1 or y.size == 0:
        return y.copy()
    h = window // 2
    c = np.concatenate([[0.0], np.cumsum(y)])
    idx = np.arange(y.size)
    lo = np.maximum(idx - h, 0)
    hi = np.minimum(idx + h + 1, y.size)
    return (c[hi] - c[lo]) / (hi - lo)


class SplitBox:
    """The ten plates of the split box: bottom, lower frame (4), upper frame (4), platen."""

    def __init__(self, s: ShearSettings, z_split: float, z_top: float, boundary_mu: float | None):
        self.L, self.W = s.length, s.width
        self.t = 2.0 * s.particle.r_max
        # Beyond one wall thickness of travel the upper frame's grains overhang an open gap at
        # the lower frame's far wall; once it is a grain wide they fall out, so there the wall
        # becomes a frictionless ledge as long as the travel (larger boxes at the default
        # strain). Short of that the wall's edge carries them (default and quick boxes).
        travel = s.shear_strain * s.length
        self.ledge = travel if travel - self.t >= 2.0 * s.particle.r_min else 0.0
        self.clear = 0.1 * s.particle.r_min
        self.z_split, self.z_top = z_split, z_top
        self.offset = 0.0
        wall_mu = s.side_wall_friction
        L, W, t = self.L, self.W, self.t
        bodies = [
            Body(
                "box",
                (0.5 * L, 0.5 * W, -0.5 * t),
                (0.5 * L + t, 0.5 * W + t, 0.5 * t),
                mu=boundary_mu,
                name="bottom",
            ),
        ]
        names = ("lower_x0", "lower_x1", "lower_y0", "lower_y1")
        names += ("upper_x0", "upper_x1", "upper_y0", "upper_y1")
        for name, (pos, size) in zip(names, self._frames(), strict=True):
            bodies.append(Body("box", pos, size, mu=wall_mu, name=name))
        bodies.append(
            Body(
                "box",
                (0.5 * L, 0.5 * W, z_top + 10.0 * t),
                (0.5 * L - self.clear, 0.5 * W - self.clear, 0.5 * t),
                mu=boundary_mu,
                name="platen",
            )
        )
        self.bodies = bodies

    def _frames(self) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        L, W, t, o = self.L, self.W, self.t, self.offset
        zl0, zl1 = -t, self.z_split
        zu0, zu1 = self.z_split, self.z_top
        cl, hl = 0.5 * (zl0 + zl1), 0.5 * (zl1 - zl0)
        cu, hu = 0.5 * (zu0 + zu1), 0.5 * (zu1 - zu0)
        out = []
        for c, h, dx, e in ((cl, hl, 0.0, self.ledge), (cu, hu, o, 0.0)):
            out += [
                ((-0.5 * t + dx, 0.5 * W, c), (0.5 * t, 0.5 * W + t, h)),
                ((L + 0.5 * (t + e) + dx, 0.5 * W, c), (0.5 * (t + e), 0.5 * W + t, h)),
                ((0.5 * L + dx, -0.5 * t, c), (0.5 * L + t, 0.5 * t, h)),
                ((0.5 * L + dx, W + 0.5 * t, c), (0.5 * L + t, 0.5 * t, h)),
            ]
        return out

    def apply_split(self, solver: DemSolver, z_split: float) -> None:
        """Move the split between the frames (they are coplanar while the offset is zero)."""
        self.z_split = z_split
        for b, (pos, size) in zip(range(_LX0, _PLATEN), self._frames(), strict=True):
            solver.set_body_pose(b, position=pos, size=size)


def _platen_stiffness(micro: MicroParams, s: ShearSettings, height: float) -> float:
    """Bed stiffness estimate k = M A / H with constrained modulus M ~ 0.2 kn / r (linear
    contacts, coordination ~6, solid fraction ~0.6): used only to tune the platen dashpot."""
    return 0.2 * micro.kn / s.radius * s.length * s.width / max(height, s.radius)


class ShearRig:
    """A settled sample in a split box, reusable for several normal stresses."""

    def __init__(
        self,
        micro: MicroParams,
        settings: ShearSettings | None = None,
        seed: int = 0,
        device: str | None = "auto",
    ):
        self.micro = micro
        self.s = s = settings or ShearSettings()
        self.device = resolve_device(device)
        spec = s.particle
        rng = np.random.default_rng(seed)
        x, r = lattice_particles(
            (0.0, 0.0, 0.0), (s.length, s.width, np.inf), spec, s.n_particles, rng
        )
        top = float((x[:, 2] + r).max())
        z_top = top + 2.0 * spec.r_max
        self.area = s.length * s.width
        boundary_mu = s.boundary_friction
        self.box = SplitBox(s, z_split=0.5 * top, z_top=z_top, boundary_mu=boundary_mu)
        t0 = time.perf_counter()
        prep = micro.replace(cohesion=0.0)
        if s.prep_friction is not None:
            prep = prep.replace(mu=s.prep_friction, mu_r=0.0)
        self.solver = DemSolver(x, r, spec.density, prep, self.box.bodies, s.solver, device)
        self.settle_time = deposit(self.solver, top, s.settle_max_time, s.settle_rms_speed)
        self.settle_wall_time = time.perf_counter() - t0
        if s.shear_dt_fraction is not None:
            self.solver.set_time_step(s.shear_dt_fraction * self.solver.dt_crit)
        self.snapshot = self.solver.snapshot()

    def _weight_above(self, z: float) -> float:
        """Weight (N) of the grains whose centres lie above height z."""
        x = self.solver.positions()
        g = -float(self.s.solver.gravity[2])
        return float(self.solver.masses[x[:, 2] > z].sum() * g)

    def run(self, normal_stress_pa: float, micro: MicroParams | None = None) -> ShearResult:
        """Consolidate at ``normal_stress_pa`` and shear; returns the curve and its peak.

        ``micro`` replaces the rig's parameter set for this test (the settled sample is reused:
        with ``prep_friction`` set it depends only on kn, ks, bn and bs).
        """
        micro = self.micro if micro is None else micro
        sigma = float(normal_stress_pa)
        if not (math.isfinite(sigma) and sigma > 0.0):
            raise ValueError(f"normal stress must be positive, got {normal_stress_pa}")
        s, sv, box = self.s, self.solver, self.box
        t_wall = time.perf_counter()
        sv.restore(self.snapshot)
        box.offset = 0.0
        sv.set_micro(micro)
        x = sv.positions()
        top = float((x[:, 2] + sv.radii).max())
        height0 = bed_height(x, sv.radii)
        t = box.t
        m_p = s.density * 0.6 * self.area * 2.0 * s.radius
        c_p = 2.0 * s.platen_damping_ratio * math.sqrt(_platen_stiffness(micro, s, height0) * m_p)
        sv.set_body_dynamics(_PLATEN, mass=m_p, damping=c_p)
        sv.set_body_pose(
            _PLATEN, position=(0.5 * s.length, 0.5 * s.width, top + 0.5 * t + 0.05 * s.radius)
        )
        sv.set_body_velocity(_PLATEN, velocity=(0.0, 0.0, 0.0))
        sv.set_body_load(_PLATEN, 0.0, reset_velocity=True)

        # --- consolidation
        w_up = self._weight_above(0.5 * height0)
        f_target = max(sigma * self.area - w_up, 0.05 * sigma * self.area)
        t0 = sv.time
        check_dt = max(0.005, 0.1 * s.load_ramp_time)
        sv.reset_body_forces()
        while True:
            el = sv.time - t0
            ramp = min(1.0, el / s.load_ramp_time)
            sv.set_body_load(_PLATEN, -f_target * ramp)
            steps = max(1, round(check_dt / (sv.substeps * sv.dt)))
            sv.step(steps, check_interval=steps)
            f, _ = sv.body_forces()
            el = sv.time - t0
            if el < s.load_ramp_time + s.consolidation_min_time:
                continue
            v = sv.velocities()
            rms = math.sqrt(float((v * v).sum(1).mean()))
            err = abs(f[_PLATEN, 2] - f_target) / f_target
            if (err < s.consolidation_tol and rms < s.consolidation_rms_speed) or (
                el > s.load_ramp_time + s.consolidation_max_time
            ):
                break
        self.consolidation_time = sv.time - t0

        # --- shear plane at mid-height, load corrected for the grains above it
        z_platen = float(sv.body_positions()[_PLATEN, 2] - 0.5 * t)
        z_split = 0.5 * z_platen
        box.apply_split(sv, z_split)
        w_up = self._weight_above(z_split)
        f_target = max(sigma * self.area - w_up, 0.05 * sigma * self.area)
        sv.set_body_load(_PLATEN, -f_target)
        x = sv.positions()
        margin = 2.0 * s.radius * 2.0
        phi = packing_fraction(
            x,
            sv.radii,
            (margin, margin, margin),
            (s.length - margin, s.width - margin, z_platen - margin),
        )
        vel = 10.0 * s.inertial_number * math.sqrt(sigma / s.density)
        travel = s.shear_strain * s.length
        t_acc = 2.0 * s.accel_strain * s.length / vel
        rec_time = (travel / vel + 0.5 * t_acc) / s.n_records
        steps = max(1, round(rec_time / (sv.substeps * sv.dt)))
        step_time = sv.substeps * sv.dt
        t_start = sv.time
        sv.reset_body_forces()
        rows = []
        disp = 0.0
        for _ in range(s.n_records):
            left = steps
            while left > 0 and sv.time - t_start < t_acc + step_time:  # the frames accelerate
                v_now = vel * min(1.0, (sv.time - t_start + 0.5 * step_time) / t_acc)
                for b in _UPPER:
                    sv.set_body_velocity(b, velocity=(v_now, 0.0, 0.0))
                sv.step(1)
                disp += v_now * step_time
                left -= 1
            if left > 0:  # then run at vel: the rest of the record with one read-back
                sv.step(left, check_interval=left)
                disp += vel * step_time * left
            f, _ = sv.body_forces()
            tau_low = f[list(_LOWER), 0].sum() / self.area
            tau_up = -f[list(_UPPER), 0].sum() / self.area
            sig = (f[_PLATEN, 2] + w_up) / self.area
            zp = float(sv.body_positions()[_PLATEN, 2] - 0.5 * t)
            rows.append(
                (sv.time - t_start, disp, 0.5 * (tau_low + tau_up), tau_low, tau_up, sig, zp)
            )
        for b in _UPPER:
            sv.set_body_velocity(b, velocity=(0.0, 0.0, 0.0))
        arr = np.asarray(rows, dtype=np.float64)
        keys = (
            "time_s",
            "displacement_m",
            "shear_stress_pa",
            "tau_lower_pa",
            "tau_upper_pa",
            "normal_stress_pa",
            "platen_z_m",
        )
        curve = {k: arr[:, i] for i, k in enumerate(keys)}
        tau_s = moving_average(curve["shear_stress_pa"], s.peak_window)
        sig_s = moving_average(curve["normal_stress_pa"], s.peak_window)
        k = int(np.argmax(tau_s))
        tau_u, sigma_u = ultimate_strength(
            curve["displacement_m"],
            curve["shear_stress_pa"],
            curve["normal_stress_pa"],
            s.ultimate_fraction,
        )
        sigma_mean = float(curve["normal_stress_pa"].mean())
        inertial = vel / (10.0 * math.sqrt(max(sigma_mean, 1e-9) / s.density))
        return ShearResult(
            normal_stress_target_pa=sigma,
            tau_peak_pa=float(tau_s[k]),
            sigma_at_peak_pa=float(sig_s[k]),
            displacement_at_peak_m=float(curve["displacement_m"][k]),
            tau_ultimate_pa=tau_u,
            sigma_ultimate_pa=sigma_u,
            inertial_number=float(inertial),
            shear_velocity_m_s=float(vel),
            packing_fraction=phi,
            sample_height_m=z_platen,
            n_particles=sv.n,
            dt_s=sv.dt,
            wall_time_s=time.perf_counter() - t_wall,
            curve=curve,
        )


def run_shear_test(
    micro: MicroParams,
    settings: ShearSettings | None = None,
    normal_stress_pa: float = 50.0e3,
    seed: int = 0,
    device: str | None = "auto",
) -> ShearResult:
    """Generate, settle, consolidate at ``normal_stress_pa`` and shear one sample."""
    return ShearRig(micro, settings, seed, device).run(normal_stress_pa)


def shear_campaign(
    micro: MicroParams,
    settings: ShearSettings | None = None,
    pressures: Any = (25.0e3, 50.0e3, 100.0e3),
    seed: int = 0,
    device: str | None = "auto",
) -> CampaignResult:
    """Shear tests of one settled sample at each pressure (Pa) and their Mohr-Coulomb fit on
    (sigma_n at peak, tau_peak); returns (c_kpa, phi_deg, r2, results)."""
    p = [float(v) for v in pressures]
    if len(p) < 2:
        raise ValueError("a Mohr-Coulomb fit needs at least two pressures")
    rig = ShearRig(micro, settings, seed, device)
    results = [rig.run(v) for v in p]
    c, phi, r2 = mohr_coulomb_fit(
        [r.sigma_at_peak_pa for r in results], [r.tau_peak_pa for r in results]
    )
    return CampaignResult(c / 1.0e3, phi, r2, results)
