"""Wheel-terrain interaction behind one interface: wheel pose and twist in, wrench on the wheel out.

A terrain is a stateful object with

- ``contact(wheels) -> WheelWrench``: the force and torque the terrain applies on each wheel,
  given the wheels' current pose and twist (world = terrain frame: plane z = 0, +x uphill);
- ``step(dt)``: advance the terrain's own state over the step in which the wheels move with the
  twist last passed to ``contact`` (slip relaxation here; particles for a DEM patch);
- ``rest_height(load)``: the wheel-centre height at which a wheel carrying ``load`` rests, used
  only to place the vehicle at t = 0.

The co-simulation calls ``contact`` then ``step`` once per exchange step (explicit coupling, as in
Chrono's terrain nodes). A DEM wheel-soil patch fits the same contract: ``contact`` stores the wheel
kinematics and returns the force summed over the particle contacts, ``step`` advances the
particles with the wheel moving as a kinematic body and shifts the soil patch.

Implemented here: ``RigidTerrain`` (plane with Coulomb-limited tyre force and rolling resistance)
and ``BekkerWongTerrain`` (Bekker's or Reece's pressure-sinkage, Janosi-Hanamoto shear, Wong-Reece
rigid-wheel integration over the contact angle). A terrain known only by (c, phi) gets Reece's
law with its own cohesion (``BekkerSoil.from_c_phi``), so a stronger soil also sinks less.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Protocol, runtime_checkable

import numpy as np

from gspknn.roots import brentq

NORMAL = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class WheelGeometry:
    """Rigid wheel (tyre) radius and width, m."""

    radius: float
    width: float


@dataclass
class WheelKinematics:
    """Pose and twist of n wheels in the terrain frame.

    position (n, 3) wheel centre; rotation (n, 3, 3) wheel frame to terrain frame, its column 1
    the spin axis; velocity (n, 3) centre velocity; angular_velocity (n, 3).
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def axle(self) -> np.ndarray:
        return self.rotation[:, :, 1]


@dataclass
class WheelWrench:
    """Terrain action on n wheels: force (n, 3) at the wheel centre and torque (n, 3) about it,
    both in the terrain frame; diagnostics: normal load (N), sinkage (m), slip (-)."""

    force: np.ndarray
    torque: np.ndarray
    normal_load: np.ndarray
    sinkage: np.ndarray
    slip: np.ndarray


class RolledBack(Exception):
    """A terrain of finite extent (the DEM patches) has lost the vehicle off its rear: the
    vehicle slid back down the slope under full throttle, so it cannot hold its position, let
    alone climb. The protocol records it as immobilised (v_max = 0) with this reason."""


class DugIn(Exception):
    """A terrain of finite depth (the DEM bed) has lost a wheel through its floor: the tyre,
    spinning, has thrown the grains out from under it and sunk past the floor, which holds the
    grains but not the tyre. From here on the bed no longer stands for the soil below it. The
    protocol records the run as immobilised (dug in) where the vehicle's mean slip over the
    last second was at the immobilised test's ``immobile_slip``, and as failed (the bed too
    shallow to decide the run) otherwise."""


@runtime_checkable
class Terrain(Protocol):
    """The co-simulation's terrain contract (see the module docstring)."""

    geometry: WheelGeometry

    def contact(self, wheels: WheelKinematics) -> WheelWrench: ...

    def step(self, dt: float) -> None: ...

    def rest_height(self, load: float) -> float: ...


@dataclass
class _Frames:
    """Contact frame per wheel: e_x forward (axle x normal), e_y lateral, normal n = +z."""

    ex: np.ndarray
    ey: np.ndarray
    axle: np.ndarray
    lever: np.ndarray  # centre-to-ground distance in the wheel plane, m
    down: np.ndarray  # unit vector in the wheel plane pointing to the ground
    vx: np.ndarray
    vy: np.ndarray
    vn: np.ndarray
    spin: np.ndarray  # rad/s about the axle


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is slow on small arrays)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def _frames(w: WheelKinematics) -> _Frames:
    """Contact frames on the plane z = 0: e_x = a x n / |a x n|, e_y = n x e_x, and the lever
    h / |n_perp| from the centre (height h) to the ground along n_perp = n - (a.n) a."""
    a = w.axle
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    inv = 1.0 / np.sqrt(ax * ax + ay * ay)
    exx, exy = ay * inv, -ax * inv
    ex = np.zeros((len(ax), 3))
    ex[:, 0], ex[:, 1] = exx, exy
    ey = np.zeros_like(ex)
    ey[:, 0], ey[:, 1] = -exy, exx
    inv_s = 1.0 / np.sqrt(1.0 - az * az)
    down = (az * inv_s)[:, None] * a  # -n_perp / |n_perp|
    down[:, 2] -= inv_s
    v = w.velocity
    vx0, vy0 = v[:, 0], v[:, 1]
    om = w.angular_velocity
    return _Frames(
        ex=ex,
        ey=ey,
        axle=a,
        lever=w.position[:, 2] * inv_s,
        down=down,
        vx=vx0 * exx + vy0 * exy,
        vy=exx * vy0 - exy * vx0,
        vn=v[:, 2],
        spin=om[:, 0] * ax + om[:, 1] * ay + om[:, 2] * az,
    )


def kinematic_slip(spin: np.ndarray, radius, vx: np.ndarray, floor: float) -> np.ndarray:
    """Longitudinal slip s = (w r - v) / max(|w r|, |v|, v_floor): s = 1 - v/(w r) when driving
    (Wong's definition), |s| <= 1 while w r and v share a sign (up to 2 when a spinning wheel
    slides back); the floor regularises standstill."""
    vc = spin * radius
    return (vc - vx) / np.maximum(np.maximum(np.abs(vc), np.abs(vx)), floor)


class _SlipRelaxation:
    """First-order slip relaxation, sigma ds/dt = (|v| + v_floor) (s_kin - s), after the
    relaxation-length transient slip of Pacejka (Tire and Vehicle Dynamics): the same steady
    state as the kinematic slip, without the stiffness of dF/dw ~ 1/v at low speed. Integrated
    exactly over each step (s_kin held)."""

    def __init__(self, n: int, length: float, floor: float) -> None:
        self.length, self.floor = length, floor
        self.s = np.zeros(n)  # longitudinal
        self.alpha = np.zeros(n)  # lateral slip, v_y / max(|v_x|, floor)
        self._target = (np.zeros(n), np.zeros(n))
        self._rate = np.zeros(n)

    def set_target(self, s_kin: np.ndarray, alpha_kin: np.ndarray, vx: np.ndarray) -> None:
        self._target = (s_kin, alpha_kin)
        self._rate = (np.abs(vx) + self.floor) / self.length

    def step(self, dt: float) -> None:
        decay = np.exp(-self._rate * dt)
        s_kin, a_kin = self._target
        self.s = s_kin + (self.s - s_kin) * decay
        self.alpha = a_kin + (self.alpha - a_kin) * decay


# --------------------------------------------------------------------------------------------
# Rigid terrain
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RigidParams:
    """Rigid plane with a compliant tyre: friction from Chrono's HMMWV_RigidTire.cpp, the tyre
    data from one release of HMMWV_FialaTire.cpp (the one "converted from TMeasy", with
    m_rolling_resistance = 0.015 as in hmmwv.md; other releases differ)."""

    friction: float = 0.9  # HMMWV_RigidTire contact material mu
    rolling_resistance: float = 0.015  # HMMWV_FialaTire m_rolling_resistance
    stiffness: float = 580e3  # N/m, HMMWV_FialaTire vertical map (29 kN at 50 mm)
    damping: float = 75.0  # N s/m, HMMWV_FialaTire m_normalDamping
    slip_stiffness: float = 193929.0  # N per unit slip, HMMWV_FialaTire m_c_slip
    cornering_stiffness: float = 50000.0  # N/rad, HMMWV_FialaTire m_c_alpha
    relaxation_length: float = 0.25  # m (assumed; Chrono's Fiala data use 0.12 m or 2 m)
    speed_floor: float = 0.5  # m/s, slip regularisation at standstill
    rolling_speed: float = 0.05  # m/s, smoothing of sign(w) in the rolling-resistance moment


def tyre_force(slip: np.ndarray, load: np.ndarray, stiffness: float, mu: float) -> np.ndarray:
    """Saturating tyre force F = mu N tanh(C s / (mu N)): slope C at s = 0, limit mu N."""
    lim = mu * load
    return lim * np.tanh(stiffness * slip / np.maximum(lim, 1e-9))


def tyre_slip(force: float, load: float, stiffness: float, mu: float) -> float:
    """Inverse of ``tyre_force`` for |F| < mu N."""
    lim = mu * load
    return lim / stiffness * float(np.arctanh(force / lim))


class RigidTerrain:
    """Rigid plane z = 0 with a compliant tyre.

    Normal force N = (k d - c dd/dt)_+ for penetration d = r |n_perp| - h > 0; longitudinal and
    lateral forces from ``tyre_force`` with relaxed slip, limited by the friction ellipse mu N,
    acting at the ground point below the centre; rolling resistance as a moment
    M = -f N r_l tanh(w r_l / v_r) about the axle (r_l = loaded radius), equivalent in steady
    state to a resisting force f N at the ground.
    """

    def __init__(
        self, geometry: WheelGeometry, params: RigidParams | None = None, n_wheels: int = 4
    ) -> None:
        self.geometry = geometry
        self.params = params or RigidParams()
        self.relax = _SlipRelaxation(
            n_wheels, self.params.relaxation_length, self.params.speed_floor
        )

    def rest_height(self, load: float) -> float:
        return self.geometry.radius - load / self.params.stiffness

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        p, r = self.params, self.geometry.radius
        f = _frames(wheels)
        depth = r - f.lever
        touching = depth > 0.0
        load = np.where(touching, np.maximum(p.stiffness * depth - p.damping * f.vn, 0.0), 0.0)
        lever = np.minimum(f.lever, r)
        s_kin = kinematic_slip(f.spin, lever, f.vx, p.speed_floor)
        a_kin = f.vy / np.maximum(np.abs(f.vx), p.speed_floor)
        self.relax.set_target(s_kin, a_kin, f.vx)
        fx = tyre_force(self.relax.s, load, p.slip_stiffness, p.friction)
        fy = -tyre_force(self.relax.alpha, load, p.cornering_stiffness, p.friction)
        mag = np.hypot(fx, fy)
        scale = np.minimum(1.0, p.friction * load / np.maximum(mag, 1e-12))
        fx, fy = fx * scale, fy * scale
        force = fx[:, None] * f.ex + fy[:, None] * f.ey + load[:, None] * NORMAL
        m_rr = -p.rolling_resistance * load * lever * np.tanh(f.spin * lever / p.rolling_speed)
        torque = _cross(lever[:, None] * f.down, force) + m_rr[:, None] * f.axle
        return WheelWrench(force, torque, load, np.zeros_like(load), self.relax.s.copy())

    def step(self, dt: float) -> None:
        self.relax.step(dt)


# --------------------------------------------------------------------------------------------
# Bekker-Wong terrain
# --------------------------------------------------------------------------------------------


#: Wong, Theory of Ground Vehicles, Table 2.3: clayey soil (Thailand, 38 % moisture), SI units.
WONG_CLAYEY_SOIL: dict[str, float] = {
    "n": 0.5,
    "kc": 13.19e3,  # N/m^(n+1)
    "kphi": 692.15e3,  # N/m^(n+2)
    "cohesion": 4.14e3,  # Pa
    "phi_deg": 13.0,
    "shear_modulus": 0.006,  # m, Table 2.3's K = 6 mm
}
#: Width at which the Reece moduli are matched to Wong's clayey soil: the HMMWV tyre width (m),
#: the only width at which the vehicle samples the law.
REECE_MATCH_WIDTH = 0.254
#: Bulk unit weight of the reference clayey soil, N/m^3 (assumed: 1.8 Mg/m^3, a wet clay). Only
#: the product gamma k'phi is matched, so this choice does not change the reference soil.
REECE_UNIT_WEIGHT = 1.8e3 * 9.81


def reece_moduli(
    n: float, kc: float, kphi: float, cohesion: float, width: float, unit_weight: float
) -> tuple[float, float]:
    """Dimensionless Reece moduli (k'c, k'phi) equivalent to a Bekker soil at plate width b.

    Reece: k_R(b) = c k'c b^-n + gamma k'phi b^(1-n); Bekker: k_B(b) = kc/b + kphi. Matching
    value and slope (d/db) at b gives, with A = c k'c and B = gamma k'phi, the linear system
      A b^-n + B b^(1-n) = kc/b + kphi,   -n A b^(-n-1) + (1-n) B b^-n = -kc/b^2.
    """
    m = np.array(
        [[width**-n, width ** (1.0 - n)], [-n * width ** (-n - 1.0), (1.0 - n) * width**-n]]
    )
    a, b = np.linalg.solve(m, np.array([kc / width + kphi, -kc / width**2]))
    return float(a / cohesion), float(b / unit_weight)


_KC_REECE, _KPHI_REECE = reece_moduli(
    WONG_CLAYEY_SOIL["n"],
    WONG_CLAYEY_SOIL["kc"],
    WONG_CLAYEY_SOIL["kphi"],
    WONG_CLAYEY_SOIL["cohesion"],
    REECE_MATCH_WIDTH,
    REECE_UNIT_WEIGHT,
)

#: Pressure-sinkage law of ``BekkerSoil.from_c_phi``: Reece's equation with the moduli of Wong's
#: clayey soil (``reece_moduli`` at ``REECE_MATCH_WIDTH``: k'c = 51.6, k'phi = 36.0 with
#: gamma = 17.7 kN/m^3), its n = 0.5 and K = 6 mm.
REPRESENTATIVE_PRESSURE_SINKAGE: dict[str, float] = {
    "n": WONG_CLAYEY_SOIL["n"],
    "reece_kc": _KC_REECE,
    "reece_kphi": _KPHI_REECE,
    "unit_weight": REECE_UNIT_WEIGHT,
    "shear_modulus": WONG_CLAYEY_SOIL["shear_modulus"],
}
_BEKKER_KEYS = {"n", "kc", "kphi", "shear_modulus"}
_REECE_KEYS = {"n", "reece_kc", "reece_kphi", "unit_weight", "shear_modulus"}


@dataclass(frozen=True)
class BekkerSoil:
    """Soil for the Wong-Reece wheel: pressure-sinkage p = k(b) z^n, shear strength
    tau_max = c + sigma tan(phi) mobilised over the shear modulus K (Janosi-Hanamoto).

    k(b) is Bekker's kc/b + kphi, or, with ``reece_kc`` and ``reece_kphi`` set, Reece's
    (c k'c + gamma b k'phi) / b^n (p = (c k'c + gamma b k'phi)(z/b)^n; Reece 1965, Proc. IMechE
    180(2A); Wong, Theory of Ground Vehicles, ch. 2), in which the sinkage modulus grows with the
    cohesion c of the same soil. SI units: kc in N/m^(n+1), kphi in N/m^(n+2), c in Pa, K in m,
    gamma (``unit_weight``) in N/m^3; k'c, k'phi dimensionless (a Reece soil from
    ``from_c_phi`` has kc = kphi = NaN; ``k`` is its modulus). Defaults: Wong's dry sand
    (Table 2.3): n = 1.1, kc = 0.99 kN/m^(n+1), kphi = 1528.43 kN/m^(n+2), c = 1.04 kPa,
    phi = 28 deg, K = 1-2.5 cm (midpoint 1.75 cm); Bekker's law.
    """

    n: float = 1.1
    kc: float = 0.99e3
    kphi: float = 1528.43e3
    cohesion: float = 1.04e3
    phi_deg: float = 28.0
    shear_modulus: float = 0.0175
    reece_kc: float | None = None
    reece_kphi: float | None = None
    unit_weight: float = REECE_UNIT_WEIGHT

    @classmethod
    def from_c_phi(cls, c_kpa: float, phi_deg: float, **pressure_sinkage: float) -> BekkerSoil:
        """Soil for a terrain given only its Mohr-Coulomb strength (c, phi).

        Default: Reece's pressure-sinkage with the terrain's own cohesion and the dimensionless
        moduli of one soil class, ``REPRESENTATIVE_PRESSURE_SINKAGE``: Wong's clayey soil
        (Table 2.3; c = 4.14 kPa, the Table 2.3 cohesion nearest the paper's 6.8-11.2 kPa)
        converted by ``reece_moduli``, so at c = 4.14 kPa it is that soil at the tyre width.
        A stronger soil of the class sinks less: k(b) = (c k'c + gamma b k'phi) / b^n. Shear
        uses the terrain's own c and phi (Janosi-Hanamoto).

        Limits: Reece's k'c, k'phi are constants of a soil class (clayey soil here), so phi
        acts through shear only; the class moduli are derived from one Table 2.3 soil, not
        measured (Wong's Table 2.4 of Reece moduli was not available to check), and Table 2.3
        itself shows no clear trend of (kc, kphi) with (c, phi) across soil classes.

        Overrides (``pressure_sinkage``): n, shear_modulus, reece_kc, reece_kphi, unit_weight
        (Reece), or kc and/or kphi for Bekker's law (the missing one from Wong's clayey soil).
        """
        if pressure_sinkage.keys() & {"kc", "kphi"}:
            bad = set(pressure_sinkage) - _BEKKER_KEYS
            if bad:
                raise ValueError(f"Bekker pressure-sinkage overrides cannot include {sorted(bad)}")
            base = {k: WONG_CLAYEY_SOIL[k] for k in _BEKKER_KEYS}
        else:
            bad = set(pressure_sinkage) - _REECE_KEYS
            if bad:
                raise ValueError(f"unknown pressure-sinkage parameters {sorted(bad)}")
            base = {**REPRESENTATIVE_PRESSURE_SINKAGE, "kc": math.nan, "kphi": math.nan}
        return cls(cohesion=c_kpa * 1e3, phi_deg=phi_deg, **{**base, **pressure_sinkage})

    @property
    def reece(self) -> bool:
        """Whether the pressure-sinkage law is Reece's (else Bekker's)."""
        return self.reece_kc is not None or self.reece_kphi is not None

    def k(self, width: float) -> float:
        """Sinkage modulus k(b) of p = k(b) z^n for a contact of width b, N/m^(n+2)."""
        if not self.reece:
            return self.kc / width + self.kphi
        if self.reece_kc is None or self.reece_kphi is None:
            raise ValueError("Reece's law needs both reece_kc and reece_kphi")
        frictional = self.unit_weight * width * self.reece_kphi
        return (self.cohesion * self.reece_kc + frictional) / width**self.n


@dataclass(frozen=True)
class WongReeceParams:
    """Rigid-wheel model settings.

    theta_m = (c1 + c2 s) theta_1 is the angle of maximum normal stress; c1 = 0.4, c2 = 0.15
    are the values commonly used with Wong & Reece (1967) (assumed). rebound: rear contact
    angle / entry angle (0: no rebound). nodes: Gauss-Legendre points per region.
    """

    c1: float = 0.4
    c2: float = 0.15
    rebound: float = 0.0
    nodes: int = 12
    damping: float = 3.0e3  # N s/m on the sinkage rate, soil damping for the wheel hop (assumed)
    relaxation_length: float = 0.25  # m, about the contact length at the static sinkage
    speed_floor: float = 0.5  # m/s


def wong_reece(
    sinkage: np.ndarray,
    slip: np.ndarray,
    radius: float,
    width: float,
    soil: BekkerSoil,
    c1: float = 0.4,
    c2: float = 0.15,
    rebound: float = 0.0,
    nodes: int = 12,
) -> dict[str, np.ndarray]:
    """Wong-Reece rigid wheel: loads from the stresses integrated over the contact angle.

    theta_1 = acos(1 - z/r) (entry), theta_2 = -rebound theta_1 (exit),
    theta_m = (c1 + c2 s) theta_1 (maximum normal stress)
    sigma(theta) = k r^n (cos theta - cos theta_1)^n                   front, theta_m..theta_1
    sigma(theta) = k r^n (cos(theta_1 - (theta - theta_2)/(theta_m - theta_2) (theta_1 - theta_m))
                          - cos theta_1)^n                            rear, theta_2..theta_m
    j(theta) = r [(theta_1 - theta) - (1 - s)(sin theta_1 - sin theta)]  (shear displacement)
    tau = (c + sigma tan phi)(1 - exp(-|j|/K)) sign(j)                (Janosi-Hanamoto)
    W  = r b int(sigma cos + tau sin),  DP = r b int(tau cos - sigma sin),  T = r^2 b int(tau),
    Rc = r b int(sigma sin) (compaction resistance), k = k(b) of the soil's law.
    Gauss-Legendre with ``nodes`` points per region; every angle is theta_1 times a fraction
    linear in q = theta_m/theta_1 (``_wong_reece_nodes``), and cos theta_1 = 1 - z/r, which keeps
    the call cheap (it runs at every vehicle step).
    Returns W (N), DP (N, on the wheel, forward), T (N m, resisting the spin), Rc, theta_1.
    """
    z = np.minimum(np.maximum(np.asarray(sinkage, float), 0.0), radius).reshape(-1)
    s = np.asarray(slip, float) + np.zeros_like(z)
    fa, fb = _wong_reece_nodes(nodes, rebound)
    ct1 = 1.0 - z / radius  # cos theta_1
    t1 = np.arccos(ct1)
    st1 = np.sqrt(1.0 - ct1 * ct1)  # sin theta_1 (theta_1 in [0, pi/2])
    q = np.minimum(np.maximum(c1 + c2 * s, 0.0), 1.0)
    # (n, 3, 2 nodes): node angle, its equivalent front angle and its weight, each theta_1 (a q + b)
    ang = t1[:, None, None] * (q[:, None, None] * fa + fb)
    th, wt = ang[:, 0], ang[:, 2]
    cs = np.cos(ang[:, :2])
    c, sn = cs[:, 0], np.sin(th)
    sigma = (soil.k(width) * radius**soil.n) * np.maximum(cs[:, 1] - ct1[:, None], 0.0) ** soil.n
    j = radius * ((t1[:, None] - th) - (1.0 - s)[:, None] * (st1[:, None] - sn))
    tau_max = soil.cohesion + sigma * math.tan(math.radians(soil.phi_deg))
    tau = tau_max * np.copysign(-np.expm1(np.abs(j) * (-1.0 / soil.shear_modulus)), j)
    rb = radius * width
    sw, tw = sigma * wt, tau * wt
    ssn = (sw * sn).sum(1)
    return {
        "W": rb * (sw * c + tw * sn).sum(1),
        "DP": rb * ((tw * c).sum(1) - ssn),
        "T": radius * rb * tw.sum(1),
        "Rc": rb * ssn,
        "theta1": t1,
    }


@lru_cache(maxsize=8)
def _wong_reece_nodes(nodes: int, rebound: float) -> tuple[np.ndarray, np.ndarray]:
    """Node fractions for ``wong_reece``: with u = 1 - x/2 (x the Gauss-Legendre nodes on [0, 2])
    and theta_2 = -rebound theta_1, the front nodes theta_m + (theta_1 - theta_m) x/2 are
    theta_1 (q u + 1 - u), the rear nodes theta_2 + (theta_m - theta_2) x/2 are
    theta_1 (q (1 - u) - rebound u); a rear node's equivalent front angle
    theta_1 - (theta - theta_2)(theta_1 - theta_m)/(theta_m - theta_2) is theta_1 (q (1 - u) + u)
    (no division: a zero-length rear region is harmless), and the weights are
    theta_1 (1 - q) w/2 (front), theta_1 (q + rebound) w/2 (rear). Returns the (3, 2 nodes)
    arrays a and b of the fractions a q + b, rows (angle, equivalent angle, weight)."""
    x, w = _gauss(nodes)
    u = 1.0 - 0.5 * x
    a_th = np.concatenate([u, 1.0 - u])
    b_th = np.concatenate([1.0 - u, -rebound * u])
    a_eq = np.concatenate([u, 1.0 - u])
    b_eq = np.concatenate([1.0 - u, u])
    a_w = np.concatenate([-0.5 * w, 0.5 * w])
    b_w = np.concatenate([0.5 * w, rebound * 0.5 * w])
    return np.stack([a_th, a_eq, a_w]), np.stack([b_th, b_eq, b_w])


@lru_cache(maxsize=8)
def _gauss(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes shifted to [0, 2] and weights (integrate over h * [0, 2])."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    return x + 1.0, w


def bekker_normal(
    sinkage: float, radius: float, width: float, soil: BekkerSoil, nodes: int = 24
) -> tuple[float, float]:
    """Bekker's towed rigid wheel: normal stress k z^n on the front arc only, no shear.

    The Wong-Reece integrals with theta_m = 0 (c1 = c2 = 0) and tau = 0; returns the vertical
    load W and the compaction resistance Rc = b k z^(n+1)/(n+1).
    """
    # the same normal stress k(b) z^n as a plain Bekker law at this width, without shear
    bare = BekkerSoil(soil.n, 0.0, soil.k(width), 0.0, 0.0, soil.shear_modulus)
    r = wong_reece(np.array([sinkage]), np.array([0.0]), radius, width, bare, 0.0, 0.0, 0.0, nodes)
    return float(r["W"][0]), float(r["Rc"][0])


def static_sinkage(load: float, radius: float, width: float, soil: BekkerSoil) -> float:
    """Sinkage z at which Bekker's towed wheel carries ``load``: W(z) = load (root of a
    monotone function)."""
    return brentq(lambda z: bekker_normal(z, radius, width, soil)[0] - load, 1e-9, radius)


def wong_reece_at_load(
    load: float, slip: float, radius: float, width: float, soil: BekkerSoil
) -> tuple[float, dict[str, np.ndarray]]:
    """The Wong-Reece wheel at ``slip`` carrying ``load``: the sinkage z where W(z) = load
    and the loads there (``wong_reece``)."""
    s = np.array([float(slip)])

    def wr(z: float) -> dict[str, np.ndarray]:
        return wong_reece(np.array([z]), s, radius, width, soil)

    z = brentq(lambda zz: wr(zz)["W"][0] - load, 1e-9, 0.9 * radius)
    return z, wr(z)


def driven_torque(load: float, slip: float, radius: float, width: float, soil: BekkerSoil) -> float:
    """Driving torque (N m) of the Wong-Reece wheel at ``slip`` and at the sinkage where it
    carries ``load`` (``wong_reece_at_load``)."""
    return float(wong_reece_at_load(load, slip, radius, width, soil)[1]["T"][0])


def equivalent_shear_modulus(
    torque: float, load: float, slip: float, radius: float, width: float, soil: BekkerSoil
) -> float:
    """The Janosi-Hanamoto shear modulus K (m) with which the Wong-Reece wheel on ``soil``
    drives with ``torque`` at this load and slip: how fast a measured wheel (a DEM one)
    mobilises the soil's strength, in Wong-Reece's terms. The torque falls as K grows (the
    shear displacement j(theta) is fixed by the slip, tau by j / K), so the root is unique;
    NaN where no K in 0.1 mm-1 m gives the torque, or at slip <= 0."""
    lo, hi = 1e-4, 1.0

    def gap(k: float) -> float:
        soil_k = replace(soil, shear_modulus=k)
        return driven_torque(load, slip, radius, width, soil_k) - torque

    if not slip > 0.0:
        return math.nan
    g_lo, g_hi = gap(lo), gap(hi)
    if g_lo * g_hi > 0.0:
        return math.nan
    return brentq(gap, lo, hi, xtol=1e-6)


class BekkerWongTerrain:
    """Deformable plane z = 0 under a rigid wheel, loads from ``wong_reece``.

    The sinkage is the penetration of the rigid wheel below the undisturbed surface (each wheel
    meets virgin soil; no multi-pass or bulldozing effects). The terrain applies
    F = DP e_x + (W + c_z dz/dt)_+ n + F_y e_y at the wheel centre (c_z: soil damping) and the
    shear moment -T about the axle; normal stresses pass through the axle and add no moment.
    The lateral force only stabilises straight running:
    F_y = -(c A + W tan phi) tanh(l alpha / K), with l = r sin theta_1 and A = b l.
    """

    def __init__(
        self,
        geometry: WheelGeometry,
        soil: BekkerSoil | None = None,
        params: WongReeceParams | None = None,
        n_wheels: int = 4,
    ) -> None:
        self.geometry = geometry
        self.soil = soil or BekkerSoil()
        self.params = params or WongReeceParams()
        self.relax = _SlipRelaxation(
            n_wheels, self.params.relaxation_length, self.params.speed_floor
        )
        self._tan_phi = float(np.tan(np.radians(self.soil.phi_deg)))
        self._cb = self.soil.cohesion * geometry.width  # c b, lateral cohesive force per length

    def loads(self, sinkage: np.ndarray, slip: np.ndarray) -> dict[str, np.ndarray]:
        p, g = self.params, self.geometry
        return wong_reece(
            sinkage, slip, g.radius, g.width, self.soil, p.c1, p.c2, p.rebound, p.nodes
        )

    def rest_height(self, load: float) -> float:
        """Centre height where W(z, s = 0) = load for this terrain's stress distribution."""
        r = self.geometry.radius
        z = brentq(lambda z: self.loads(np.array([z]), np.array([0.0]))["W"][0] - load, 1e-9, r)
        return r - z

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        p, r = self.params, self.geometry.radius
        f = _frames(wheels)
        z = np.maximum(r - f.lever, 0.0)
        s_kin = kinematic_slip(f.spin, r, f.vx, p.speed_floor)
        a_kin = f.vy / np.maximum(np.abs(f.vx), p.speed_floor)
        self.relax.set_target(s_kin, a_kin, f.vx)
        out = self.loads(z, self.relax.s)  # all zero for a wheel off the ground (z = 0)
        load = np.where(z > 0.0, np.maximum(out["W"] - p.damping * f.vn, 0.0), 0.0)
        length = r * np.sin(out["theta1"])
        fy_max = self._cb * length + load * self._tan_phi
        fy = -fy_max * np.tanh(length * self.relax.alpha / self.soil.shear_modulus)
        force = out["DP"][:, None] * f.ex + fy[:, None] * f.ey
        force[:, 2] += load
        torque = -out["T"][:, None] * f.axle
        return WheelWrench(force, torque, load, z, self.relax.s.copy())

    def step(self, dt: float) -> None:
        self.relax.step(dt)


def make_terrain(
    kind: str,
    geometry: WheelGeometry,
    c_kpa: float = 0.0,
    phi_deg: float = 0.0,
    params: RigidParams | WongReeceParams | None = None,
    n_wheels: int = 4,
    pressure_sinkage: dict[str, float] | None = None,
) -> Terrain:
    """Terrain factory: ``rigid`` ignores (c, phi); ``bekker`` uses ``BekkerSoil.from_c_phi``
    (``pressure_sinkage``: its overrides, Reece's or Bekker's)."""
    if kind == "rigid":
        return RigidTerrain(geometry, params, n_wheels)  # type: ignore[arg-type]
    if kind == "bekker":
        return BekkerWongTerrain(
            geometry,
            BekkerSoil.from_c_phi(c_kpa, phi_deg, **(pressure_sinkage or {})),
            params,
            n_wheels,  # type: ignore[arg-type]
        )
    raise ValueError(
        f"unknown terrain {kind!r}; expected 'rigid' or 'bekker' ('dem' plugs in later)"
    )
