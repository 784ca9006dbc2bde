"""HMMWV powertrain: engine map, torque converter with lock-up, automatic gearbox, 4WD driveline,
drag, throttle.

The model follows Project Chrono's "Shafts" HMMWV powertrain (projectchrono/chrono,
src/chrono_models/vehicle/hmmwv/powertrain/HMMWV_EngineShafts.cpp,
HMMWV_AutomaticTransmissionShafts.cpp and driveline/HMMWV_Driveline4WD.cpp), reduced to
lumped equations:

- engine:     J_e dw_e/dt = throttle * T_map(w_e) + T_loss(w_e) - T_in
- converter:  T_in = (w_e / K(r))^2,  T_out = TR(r) T_in,  r = w_t / w_e   (ChShaftsTorqueConverter)
- lock-up:    w_e = w_t,  T_out = T_in = T_e(w_e)   (clutch engaged; engine inertia on the wheels)
- gearbox:    w_t = w_ds / g_k,  T_ds = T_out / g_k        (g_k = output/input speed ratio)
- driveline:  w_ds = mean(w_wheel) / b,  T_wheel = T_ds / (4 b)   (open differentials, bevel b)

Gear selection. Chrono's own rule (``shift_strategy="chrono"``, ChAutomaticTransmissionShafts::
Synchronize) upshifts when the turbine ("in-gear shaft") passes 2500 rpm and downshifts below
1200 rpm. Chrono's converter is loose (it stalls at ~2530 rpm engine speed), so under load the
turbine never reaches 2500 rpm and the vehicle stays in 1st gear while 2nd would pull harder.
The default ``"traction"`` strategy is a speed-based schedule on the output (driveshaft) speed,
as automatic transmissions shift: each full-throttle upshift point is where the quasi-steady
tractive-effort curves of adjacent gears (engine map + converter maps, ``tractive_torque``)
intersect, the traction-optimal shift point, so an upshift never lowers the available thrust;
downshift points sit ``downshift_hysteresis`` below the upshift speeds, and Chrono's
1 s latency is the minimum time in gear. With these points a constant load cannot make the
gearbox hunt: a vehicle that reaches an upshift speed has more thrust than load there, and keeps
it in the next gear (equal thrust at the crossover). Both strategies use only Chrono's maps and
ratios; the crossover speeds are computed from them (``shift_schedule``).

Lock-up clutch (not in Chrono's HMMWV model; assumed, ``lockup_ratio=None`` disables it): in the
top gear, once the converter speed ratio reaches ``lockup_ratio`` (0.9, where Chrono's
capacity-factor map enters its coupling range and TR is within 6 % of 1) the clutch locks the
turbine to the engine; it releases on a shift or when the turbine falls below the speed at which
the converter's full-throttle output torque exceeds the engine's own (``lockup_release_speed``).
Locking in the top gear only means a locked gear never meets an upshift.

The driveline shaft inertias are reflected to the wheels (``reflected_inertia``), exact when the
four wheels turn at one speed.

Centre differential lock (``centre_lock_torque``). Chrono's ChShaftsDriveline4WD joins the front
and rear propshafts by a locking clutch (ChShaftsClutch) whose torque limit is 100 N m for the
HMMWV (HMMWV_Driveline4WD.cpp) and whose modulation is 0 (open) unless the differential is
locked. The vehicle's own transfer case (New Process 218) locks its centre differential in its
"H/L" and "L" ranges, which the Army's HMMWV course material names for mud, sand, snow and
off-road driving (armyordnance.tpub.com, OD1615/OD1616). ``None`` (the default) is the open
differential: front and rear axles get equal torque, so one spinning axle sets the torque of
both. A number is the clutch engaged with that torque limit at the propshafts (100: Chrono's
clutch locked; ``inf``: a rigid lock). The clutch torque T_c on the front propshaft (-T_c on the
rear) adds T_c / (2 b) to each front wheel and takes it from each rear one, the driveshaft
torque still splitting equally through the planetary; it is solved once per step
(``centre_clutch_torque``). The axle differentials stay open (the HMMWV's are torque-biasing
Torsen units; a straight run on the mirrored terrain turns both wheels of an axle alike).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
from typing import Any

import numpy as np

from gspknn.roots import brentq

RPM = np.pi / 30.0  # rad/s per rpm

SHIFT_STRATEGIES = ("traction", "chrono")


@dataclass(frozen=True)
class PowertrainParams:
    """Chrono HMMWV shafts-powertrain data (maps as (x, y) point tuples) and the shift logic."""

    # HMMWV_EngineShafts.cpp: full-throttle torque map, (rpm, N m); 153 kW peak near 2000 rpm.
    torque_map: tuple[tuple[float, float], ...] = (
        (-100, 300), (800, 382), (900, 490), (1000, 579), (1100, 650), (1200, 706),
        (1300, 746), (1400, 774), (1500, 789), (1600, 793), (1700, 788), (1800, 774),
        (1900, 754), (2000, 728), (2100, 697), (2200, 664), (2300, 628), (2400, 593),
        (2500, 558), (2700, -400),
    )  # fmt: skip
    # HMMWV_EngineShafts.cpp: engine losses map, (rpm, N m), applied at any throttle.
    loss_map: tuple[tuple[float, float], ...] = (
        (-50, 30), (0, 0), (50, -30), (1000, -50), (2000, -70), (3000, -90),
    )  # fmt: skip
    # HMMWV_EngineShafts (motorshaft 1.1) + HMMWV_AutomaticTransmissionShafts (motorshaft 0.5).
    engine_inertia: float = 1.6  # kg m^2
    idle_rpm: float = 800.0  # initial engine speed, rpm (first point of the torque map)
    # HMMWV_AutomaticTransmissionShafts.cpp
    gear_ratios: tuple[float, ...] = (0.2, 0.4, 0.8)  # output/input speed, 1st..3rd
    upshift_rpm: float = 2500.0  # turbine (in-gear shaft) speed, "chrono" strategy
    downshift_rpm: float = 1200.0  # "chrono" strategy
    shift_latency: float = 1.0  # s, SetGearShiftLatency(1.0): minimum time in gear
    capacity_map: tuple[tuple[float, float], ...] = (
        (0.0, 15), (0.25, 15), (0.50, 15), (0.75, 16), (0.90, 18), (1.00, 35),
    )  # fmt: skip  # K(r), rad/s / sqrt(N m)
    torque_ratio_map: tuple[tuple[float, float], ...] = (
        (0.0, 2.00), (0.25, 1.80), (0.50, 1.50), (0.75, 1.15), (1.00, 1.00),
    )  # fmt: skip
    ingear_inertia: float = 0.3  # kg m^2, turbine side of the converter
    # HMMWV_Driveline4WD.cpp: front/rear conical gear ratio (wheel/shaft speed)
    bevel_ratio: float = 0.2
    # transmission driveshaft 0.5 + driveline driveshaft 0.5 + front 0.5 + rear shaft 0.5, kg m^2
    shaft_inertias: tuple[float, ...] = (0.5, 0.5)  # at driveshaft speed
    axle_shaft_inertias: tuple[float, ...] = (0.5, 0.5)  # front, rear shafts (at w_axle / b)
    # Shift logic (module docstring): "traction" (speed schedule) or "chrono" (turbine rpm).
    shift_strategy: str = "traction"
    downshift_hysteresis: float = 0.2  # downshift at (1 - h) x the upshift speed (assumed)
    lockup_ratio: float | None = 0.9  # top-gear lock-up at this speed ratio (assumed); None: off
    # centre differential lock (module docstring): None open (Chrono's default); else the locking
    # clutch's torque limit at the propshafts, N m (Chrono's HMMWV: 100; inf: rigid lock)
    centre_lock_torque: float | None = None

    def __post_init__(self) -> None:
        t = self.centre_lock_torque
        if t is not None and not (isinstance(t, int | float) and t >= 0.0):
            raise ValueError(
                f"powertrain.centre_lock_torque must be null or a torque >= 0 N m, got {t!r}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PowertrainParams:
        """Build from a JSON-like dict; unknown keys raise ``TypeError``."""
        names = {f.name for f in fields(cls)}
        bad = set(d) - names
        if bad:
            raise TypeError(f"unknown powertrain parameters: {sorted(bad)}")
        conv = {k: _tuplify(v) for k, v in d.items()}
        out = replace(cls(), **conv)
        if out.shift_strategy not in SHIFT_STRATEGIES:
            raise ValueError(f"shift_strategy must be one of {SHIFT_STRATEGIES}")
        return out

    @property
    def top_gear(self) -> int:
        return len(self.gear_ratios)


def _tuplify(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return tuple(_tuplify(x) for x in v)
    return v


@lru_cache(maxsize=64)
def _columns(table: tuple[tuple[float, float], ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(float(a) for a, _ in table), tuple(float(b) for _, b in table)


def _interp(x: float, table: tuple[tuple[float, float], ...]) -> float:
    """Piecewise-linear map with constant extrapolation (Chrono ChFunctionInterp)."""
    xs, ys = _columns(table)
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect_right(xs, x)
    w = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + w * (ys[i] - ys[i - 1])


def engine_torque(omega: float, throttle: float, p: PowertrainParams) -> float:
    """Net engine torque T = throttle * T_map(w) + T_loss(w) (ChShaftsThermalEngine), N m."""
    return throttle * _interp(omega / RPM, p.torque_map) + _interp(omega / RPM, p.loss_map)


def converter_torques(
    omega_in: float, omega_out: float, p: PowertrainParams
) -> tuple[float, float]:
    """Torque-converter (impeller load, turbine drive) torques, N m.

    ChShaftsTorqueConverter::Update: r = w_out/w_in; T_in = (w_in/K(r))^2, T_out = TR(r) T_in.
    Reverse flow (r > 1) reflects r about 1, reverses T_in and sets TR = 1; an impeller turning
    backwards transmits nothing.
    """
    if omega_in <= 0.0:
        return 0.0, 0.0
    r = omega_out / omega_in if abs(omega_out) > 1e-8 else 0.0
    reverse = r > 1.0
    if reverse:
        r = 2.0 - r
    r = max(r, 0.0)
    t_in = (omega_in / _interp(r, p.capacity_map)) ** 2
    if reverse:
        return -t_in, -t_in
    return t_in, _interp(r, p.torque_ratio_map) * t_in


def converter_output(
    omega_turbine: float, p: PowertrainParams, throttle: float = 1.0
) -> tuple[float, float]:
    """Quasi-steady engine + converter at a turbine speed: (w_e, T_out).

    w_e solves T_e(w_e) = T_in(w_e, w_t) on w_t < w_e < w_max (the end of the torque map);
    T_out = TR T_in. Where the engine cannot drive the turbine (T_e(w_t) <= T_in(w_t, w_t),
    the fade near 2600 rpm), T_out = 0 and w_e = w_t.
    """
    w_max = p.torque_map[-1][0] * RPM
    lo = max(omega_turbine, 0.0) * (1.0 + 1e-9) + 1e-9

    def balance(w_e: float) -> float:
        return engine_torque(w_e, throttle, p) - converter_torques(w_e, omega_turbine, p)[0]

    if lo >= w_max or balance(lo) <= 0.0:
        return omega_turbine, 0.0
    w_e = brentq(balance, lo, w_max, xtol=1e-10)
    return w_e, converter_torques(w_e, omega_turbine, p)[1]


def tractive_torque(
    omega_ds: float, gear: int, p: PowertrainParams, throttle: float = 1.0
) -> float:
    """Quasi-steady driveshaft torque in ``gear`` at driveshaft speed w_ds through the converter:
    T_ds = T_out(w_ds / g) / g (N m); times 1/(b r) it is the tractive effort."""
    g = p.gear_ratios[gear - 1]
    return converter_output(omega_ds / g, p, throttle)[1] / g


@dataclass(frozen=True)
class ShiftSchedule:
    """Full-throttle shift points on the driveshaft speed (rad/s): ``up[k-1]`` upshifts gear k to
    k + 1, ``down[k-1]`` downshifts gear k + 1 to k."""

    up: tuple[float, ...]
    down: tuple[float, ...]


@lru_cache(maxsize=16)
def shift_schedule(p: PowertrainParams) -> ShiftSchedule:
    """Traction-optimal schedule: the upshift k -> k+1 is at the driveshaft speed where
    T_ds,k(w) = T_ds,k+1(w) (``tractive_torque``, full throttle); the downshift is at
    (1 - downshift_hysteresis) of it. T_ds,k - T_ds,k+1 > 0 at standstill (more reduction) and
    < 0 where gear k fades out, so the root is bracketed."""
    up = []
    for k in range(1, p.top_gear):
        g = p.gear_ratios[k - 1]
        w_fade = p.torque_map[-1][0] * RPM * g  # gear k's turbine at the end of the map

        def gap(w: float, k: int = k) -> float:
            return tractive_torque(w, k, p) - tractive_torque(w, k + 1, p)

        up.append(brentq(gap, 1e-6 * w_fade, w_fade, xtol=1e-8))
    down = tuple((1.0 - p.downshift_hysteresis) * w for w in up)
    return ShiftSchedule(tuple(up), down)


def scheduled_gear(gear: int, omega_ds: float, p: PowertrainParams) -> int:
    """Gear after one decision of the "traction" schedule at driveshaft speed w_ds (1-based)."""
    s = shift_schedule(p)
    if gear < p.top_gear and omega_ds >= s.up[gear - 1]:
        return gear + 1
    if gear > 1 and omega_ds < s.down[gear - 2]:
        return gear - 1
    return gear


def next_gear(gear: int, omega_turbine: float, p: PowertrainParams) -> int:
    """Chrono's automatic shift rule on the turbine speed (gear is 1-based)."""
    if omega_turbine > p.upshift_rpm * RPM and gear < len(p.gear_ratios):
        return gear + 1
    if omega_turbine < p.downshift_rpm * RPM and gear > 1:
        return gear - 1
    return gear


@lru_cache(maxsize=16)
def lockup_release_speed(p: PowertrainParams) -> float:
    """Turbine speed (rad/s) below which the converter's full-throttle output torque beats direct
    drive: T_out(w) = T_e(w) (``converter_output``); the lock-up releases below it."""
    w_peak = max(p.torque_map, key=lambda xy: xy[1])[0] * RPM
    return brentq(lambda w: converter_output(w, p)[1] - engine_torque(w, 1.0, p), 1e-3, w_peak)


def reflected_inertia(gear: int, p: PowertrainParams, locked: bool = False) -> float:
    """Driveline inertia seen by each of the four wheels in ``gear``, kg m^2.

    J = [J_ingear / (g b)^2 + sum(J_driveshaft) / b^2 + sum(J_axle_shaft) / b^2] / 4,
    from the kinetic energy when all wheels turn at one speed; with the lock-up engaged the
    engine turns with the turbine and adds J_e / (g b)^2 / 4.
    """
    g, b = p.gear_ratios[gear - 1], p.bevel_ratio
    turbine_side = p.ingear_inertia + (p.engine_inertia if locked else 0.0)
    total = turbine_side / (g * b) ** 2 + sum(p.shaft_inertias) / b**2
    total += sum(p.axle_shaft_inertias) / b**2
    return total / 4.0


def wheel_torque(omega_e: float, omega_wheel_mean: float, gear: int, p: PowertrainParams) -> float:
    """Drive torque on each wheel, T_w = T_out / (4 g b), and the impeller load T_in (N m)."""
    g, b = p.gear_ratios[gear - 1], p.bevel_ratio
    omega_t = omega_wheel_mean / (b * g)
    t_in, t_out = converter_torques(omega_e, omega_t, p)
    return t_out / (4.0 * g * b), t_in


@dataclass
class Powertrain:
    """Stateful engine + gearbox + lock-up clutch; ``step`` returns the four wheel torques."""

    p: PowertrainParams = field(default_factory=PowertrainParams)
    omega_e: float = 0.0
    gear: int = 1
    t_last_shift: float = 0.0
    locked: bool = False

    def __post_init__(self) -> None:
        if self.omega_e == 0.0:
            self.omega_e = self.p.idle_rpm * RPM
        if self.p.shift_strategy not in SHIFT_STRATEGIES:
            raise ValueError(f"shift_strategy must be one of {SHIFT_STRATEGIES}")
        self._release = lockup_release_speed(self.p) if self.p.lockup_ratio is not None else 0.0

    @property
    def engine_rpm(self) -> float:
        return self.omega_e / RPM

    @property
    def state(self) -> tuple[int, bool]:
        """(gear, lock-up engaged): what sets the reflected inertia."""
        return self.gear, self.locked

    def turbine_speed(self, wheel_speeds: np.ndarray) -> float:
        g, b = self.p.gear_ratios[self.gear - 1], self.p.bevel_ratio
        return float(np.mean(wheel_speeds)) / (g * b)

    def _decide_gear(self, gear: int, w_mean: float) -> int:
        """One decision of the shift strategy in ``gear`` at mean wheel speed w_mean (rad/s)."""
        p = self.p
        if p.shift_strategy == "traction":
            return scheduled_gear(gear, w_mean / p.bevel_ratio, p)
        g = p.gear_ratios[gear - 1]
        return next_gear(gear, w_mean / (g * p.bevel_ratio), p)

    def _select_gear(self, t: float, w_mean: float) -> None:
        """Shift decision (Chrono ChAutomaticTransmissionShafts::Synchronize order: before the
        torques), at most one shift per ``shift_latency``; a shift releases the lock-up."""
        p = self.p
        if t - self.t_last_shift < p.shift_latency:
            return
        new = self._decide_gear(self.gear, w_mean)
        if new != self.gear:
            self.gear, self.t_last_shift, self.locked = new, t, False

    def warm_start(
        self,
        wheel_speed: float,
        gear: int = 0,
        locked: bool | None = None,
        engine_rpm: float = 0.0,
    ) -> None:
        """Set the state of a vehicle already rolling with its wheels at ``wheel_speed`` (rad/s).

        ``gear`` 0: the gear the shift logic settles on at that speed; ``locked`` None: the
        lock-up engaged where it would hold at full throttle; ``engine_rpm`` 0: the turbine
        speed (at least idle). No shift latency is pending. The shift schedule and the lock-up
        have hysteresis, so the steady state reached can depend on this state: to continue a
        run, pass its final gear, lock-up and engine speed.
        """
        p = self.p
        if gear == 0:
            gear = 1
            for _ in range(p.top_gear):
                new = self._decide_gear(gear, wheel_speed)
                if new == gear:
                    break
                gear = new
        if not 1 <= gear <= p.top_gear:
            raise ValueError(f"gear must lie in 1..{p.top_gear}, got {gear}")
        self.gear, self.t_last_shift = int(gear), -math.inf
        w_t = wheel_speed / (p.gear_ratios[gear - 1] * p.bevel_ratio)
        if locked is None:
            locked = p.lockup_ratio is not None and gear == p.top_gear and w_t >= self._release
        self.locked = bool(locked)
        if self.locked:
            self.omega_e = w_t
        elif engine_rpm > 0.0:
            self.omega_e = engine_rpm * RPM
        else:
            self.omega_e = max(w_t, p.idle_rpm * RPM)

    def step(self, t: float, dt: float, throttle: float, wheel_speeds: np.ndarray) -> np.ndarray:
        """Wheel torques at time t, then advance the engine speed (explicit Euler).

        Locked: w_e = w_t and T_w = T_e(w_t) / (4 g b), the engine inertia being on the wheels
        (``reflected_inertia(locked=True)``). The clutch engages at once: the engine speed is set
        to the turbine speed, its excess kinetic energy lost in the clutch (steady states do not
        depend on it).
        """
        p = self.p
        w_mean = float(wheel_speeds.sum()) / len(wheel_speeds)
        self._select_gear(t, w_mean)
        g, b = p.gear_ratios[self.gear - 1], p.bevel_ratio
        w_t = w_mean / (g * b)
        if p.lockup_ratio is not None:
            if self.locked and w_t < self._release:
                self.locked = False
            elif (
                not self.locked
                and self.gear == p.top_gear
                and t - self.t_last_shift >= p.shift_latency
                and w_t >= max(p.lockup_ratio * self.omega_e, self._release)
            ):
                self.locked = True
        if self.locked:
            self.omega_e = w_t
            t_w = engine_torque(w_t, throttle, p) / (4.0 * g * b)
            return np.full(len(wheel_speeds), t_w)
        t_w, t_in = wheel_torque(self.omega_e, w_mean, self.gear, p)
        t_e = engine_torque(self.omega_e, throttle, p)
        self.omega_e += dt * (t_e - t_in) / p.engine_inertia
        return np.full(len(wheel_speeds), t_w)


def centre_clutch_torque(
    rel_speed: float, rel_accel: float, mobility: float, limit: float, dt: float
) -> float:
    """Torque of the centre differential's locking clutch on the front propshaft, N m (the rear
    propshaft takes -T): a Coulomb clutch solved at the velocity level over one step, as
    Chrono's ChShaftsClutch is (a speed constraint between the shafts whose reaction is bounded
    by the torque limit).

    s = w_f - w_r is the propshafts' relative speed (rad/s), s_dot the relative acceleration
    the step would have without the clutch, and m = d(s_dot)/dT > 0 the mobility, the relative
    acceleration per newton metre of clutch torque. The clutch sticks if the torque that ends
    the step with s = 0, T* = -(s / dt + s_dot) / m, lies within the limit; otherwise it slips
    and transmits the limit against the relative motion: T = clip(T*, -limit, limit). So the
    clutch never reverses the relative speed, and its power T s is never positive.
    """
    if not mobility > 0.0:
        raise ValueError(f"the clutch's mobility must be > 0, got {mobility}")
    if limit <= 0.0:
        return 0.0
    t_stick = -(rel_speed / dt + rel_accel) / mobility
    return float(min(limit, max(-limit, t_stick)))


def aero_drag(v: float, rho: float, cd: float, area: float) -> float:
    """Aerodynamic drag D = 0.5 rho Cd A v |v| (N), opposing v."""
    return 0.5 * rho * cd * area * v * abs(v)


@dataclass(frozen=True)
class ThrottleController:
    """Driver model: throttle ramped from 0 to 1 over ``ramp_time`` (full throttle for v_max);
    with ``target_speed`` set, a proportional speed controller caps it."""

    ramp_time: float = 0.5
    target_speed: float | None = None
    gain: float = 0.5  # 1/(m/s)

    def __call__(self, t: float, v: float) -> float:
        ramp = min(1.0, t / self.ramp_time) if self.ramp_time > 0 else 1.0
        if self.target_speed is None:
            return ramp
        return float(np.clip(self.gain * (self.target_speed - v), 0.0, ramp))


@dataclass
class TractionControl:
    """Wheel-slip limiter: the driver (or a traction-control unit) eases off the throttle when
    the wheels spin faster than the vehicle moves.

    The controlled slip is s = (w R - v) / max(w R, ``speed_floor``) from the mean rim speed
    w R of the driven wheels and the vehicle speed v; the floor keeps a launch from rest
    (where any wheel turn is slip 1 by the kinematic definition) from being cut off. The
    throttle cap falls linearly from 1 at s = ``slip_limit`` to 0 at ``slip_limit + band`` and
    follows that target through a first-order lag of time constant ``tau`` (s), so the wheel
    torque is not chopped from one step to the next."""

    slip_limit: float
    band: float = 0.1
    tau: float = 0.1  # s
    speed_floor: float = 2.0  # m/s
    cap: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.slip_limit < 1.0:
            raise ValueError(f"slip_limit must lie in (0, 1), got {self.slip_limit}")
        if not (self.band > 0.0 and self.tau > 0.0 and self.speed_floor > 0.0):
            raise ValueError("band, tau and speed_floor must be positive")

    def slip(self, rim_speed: float, v: float) -> float:
        """The controlled slip of a mean rim speed ``rim_speed`` at vehicle speed ``v``."""
        return (rim_speed - v) / max(rim_speed, self.speed_floor)

    def __call__(self, rim_speed: float, v: float, dt: float) -> float:
        """Advance the cap by ``dt`` seconds; returns the new cap."""
        target = 1.0 - (self.slip(rim_speed, v) - self.slip_limit) / self.band
        self.cap += min(1.0, dt / self.tau) * (min(1.0, max(0.0, target)) - self.cap)
        return self.cap


def stall_engine_speed(p: PowertrainParams, throttle: float = 1.0) -> float:
    """Engine speed at converter stall (turbine at rest): T_e(w) = (w/K(0))^2, rad/s."""
    return brentq(
        lambda w: engine_torque(w, throttle, p) - converter_torques(w, 0.0, p)[0],
        1.0,
        p.torque_map[-1][0] * RPM,
    )
