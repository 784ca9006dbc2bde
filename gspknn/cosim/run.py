"""Maximum attainable speed v = J(H, x_soil, theta) (paper eq. 1, section III-C).

Protocol: the HMMWV starts at rest on a plane inclined by theta (gravity rotated, driving
straight uphill along +x), the throttle ramps to full, and the vehicle accelerates until steady
state: the least-squares slope of v(t) over the last ``steady_window`` seconds stays below
``steady_threshold`` with no gear shift (or lock-up change) in the window, and, where
``steady_relative`` is set, below that fraction of the window's mean speed per second too (an
absolute bound alone reads a slow creep at low speed as steady). v_max is the mean speed over
that window.
A vehicle that is not gaining speed while its mean speed is below ``immobile_speed`` (or its
mean slip above ``immobile_slip``) is immobilised and records v_max = 0 with the reason. A run
reaching ``t_max`` without steady state records status ``timeout`` and v_max = NaN; a
non-finite state or a tipped chassis records ``failed`` and v_max = NaN. A vehicle that slides
back off a terrain of finite extent (``RolledBack``: the DEM patches only move forward) cannot
hold its position on the slope and is immobilised at once, with that reason. A wheel that digs
through a terrain of finite depth (``DugIn``: the tyre sinks past the DEM bed's floor) ends the
run at once too: immobilised (dug in) if the vehicle's mean slip over the last second is at
``immobile_slip``, failed (the bed too shallow to decide) otherwise. No other value is ever
substituted.

Warm start (``CosimSettings.initial_speed`` > 0): the vehicle starts rolling without slip at
that speed at full throttle, in a given (or the shift logic's) gear and lock-up state. The DEM
terrain uses it by default to continue the Bekker-Wong launch of the same terrain (a vehicle
driving onto the grains at speed; ``DemTerrainSettings.warm_start``): a launch from rest takes
15-40 simulated seconds, a continuation 3-5 (t_min plus the steady window). A Bekker-Wong speed
above ``DemTerrainSettings.warm_start_cap`` becomes a rolling start at the cap
(``dem_warm_start``), so that the vehicle reaches its DEM steady state from below. The shift
schedule and the lock-up have hysteresis, so a steady state can depend on the state it is
reached from; the record keeps the initial speed.

Stepping: Pinocchio's articulated-body algorithm with the wheel-terrain wrenches as external
forces in each joint's local frame, semi-implicit Euler (v += dt a; q = integrate(q, v dt)).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from gspknn.roots import brentq

if TYPE_CHECKING:  # pandas only for the optional trajectory (the GPU machine lacks it)
    import pandas as pd

from gspknn.cosim.terrains import (
    DugIn,
    RigidParams,
    RolledBack,
    Terrain,
    WheelGeometry,
    WheelKinematics,
    WongReeceParams,
    make_terrain,
    tyre_slip,
)
from gspknn.vehicle.hmmwv import (
    CORNERS,
    G0,
    HMMWVParams,
    VehicleModel,
    build_model,
    centre_coupling,
    initial_configuration,
    step_dynamics,
    step_dynamics_clutched,
    suspension_forces,
    wheel_states,
    zero_forces,
)
from gspknn.vehicle.powertrain import (
    RPM,
    Powertrain,
    ThrottleController,
    TractionControl,
    _interp,
    aero_drag,
    engine_torque,
    reflected_inertia,
    shift_schedule,
    wheel_torque,
)


@dataclass(frozen=True)
class CosimSettings:
    """Co-simulation settings (JSON-serialisable; a workflow passes them as a dict)."""

    dt: float = 3e-3  # s, vehicle and terrain exchange step (4 ms converged, 5 ms unstable)
    t_max: float = 60.0  # s, time cap
    steady_threshold: float = 0.02  # m/s^2, |dv/dt| bound over the window
    # 1/s: where set, |dv/dt| must also stay under this fraction of the window's mean speed per
    # second (None: the absolute bound alone)
    steady_relative: float | None = None
    steady_window: float = 2.0  # s
    t_min: float = 3.0  # s, earliest time for the steady and immobilised tests
    sample_interval: float = 0.02  # s, speed sampling for the tests
    check_interval: float = 0.1  # s
    immobile_speed: float = 0.1  # m/s, mean speed below which the vehicle is immobilised
    immobile_slip: float = 0.95  # mean slip above which the vehicle is immobilised
    throttle_ramp: float = 0.5  # s, throttle 0 -> 1
    # traction control: above this mean wheel slip the throttle is eased off (None: never;
    # gspknn.vehicle.powertrain.TractionControl). A wheel that spins in loose grains digs
    # itself in, which a driver after the highest speed avoids
    slip_limit: float | None = None
    # warm start (module docstring): initial_speed > 0 m/s starts the vehicle rolling at full
    # throttle in initial_gear (0: the shift logic's), with the lock-up initial_locked (None:
    # where it would hold) and the engine at initial_engine_rpm (0: the turbine speed)
    initial_speed: float = 0.0
    initial_gear: int = 0
    initial_locked: bool | None = None
    initial_engine_rpm: float = 0.0
    max_tilt_deg: float = 60.0  # chassis roll or pitch beyond this: failed run
    trajectory: bool = False  # keep a trajectory (t, v, slip, sinkage, ...) in the record
    trajectory_interval: float = 0.05  # s

    def __post_init__(self) -> None:
        if not (math.isfinite(self.initial_speed) and self.initial_speed >= 0.0):
            raise ValueError(
                f"initial_speed must be a finite speed >= 0 m/s, got {self.initial_speed}"
            )
        if self.initial_gear < 0 or self.initial_engine_rpm < 0.0:
            raise ValueError("initial_gear and initial_engine_rpm must be >= 0 (0: automatic)")
        if self.slip_limit is not None and not 0.0 < self.slip_limit < 1.0:
            raise ValueError(f"slip_limit must lie in (0, 1) or be null, got {self.slip_limit}")
        if self.steady_relative is not None and not self.steady_relative > 0.0:
            raise ValueError(
                f"steady_relative must be > 0 (1/s) or null, got {self.steady_relative}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> CosimSettings:
        """Build from a dict (e.g. parsed JSON); unknown keys raise ``TypeError``."""
        d = dict(d or {})
        bad = set(d) - {f.name for f in fields(cls)}
        if bad:
            raise TypeError(f"unknown cosim settings: {sorted(bad)}")
        return cls(**d)

    @classmethod
    def from_json(cls, text: str) -> CosimSettings:
        return cls.from_dict(json.loads(text))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class RunRecord:
    """One co-simulation: inputs, result, diagnostics."""

    terrain: str
    c_kpa: float
    phi_deg: float
    slope_deg: float
    v_max: float  # m/s; 0 if immobilised, NaN if timeout/failed
    status: str  # ok | immobilised | timeout | failed
    reason: str
    mean_slip: float  # the four wheels' mean kinematic slip, over the steady (or last) window
    sinkage: float  # m, mean wheel sinkage over the window
    time_to_steady: float  # s, start of the steady window; NaN if none
    sim_time: float  # s
    wall_time: float  # s
    steps: int
    v_final: float  # m/s, mean speed over the last window whatever the status
    gear: int
    engine_rpm: float
    particles: int = 0
    # m, the DEM bed's settled depth: its floor lies this far below the surface, and a tyre
    # that reaches it ends the run (``DugIn``); NaN off the DEM terrain
    bed_depth: float = math.nan
    device: str = "cpu"
    locked: bool = False  # torque-converter lock-up at the end
    initial_speed: float = 0.0  # m/s, the warm start's (0: from rest)
    # m/s^2, the least-squares dv/dt over the last window, the steady test's own slope: a steady
    # reading whose accel_final / v_final is large is a slow creep under the absolute bound
    accel_final: float = math.nan
    trajectory: pd.DataFrame | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Scalar fields only (the trajectory is left out)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "trajectory"}


def _chassis_tilt(rot: np.ndarray) -> float:
    """Angle between the chassis z axis and the terrain normal, deg."""
    return float(np.degrees(np.arccos(np.clip(rot[2, 2], -1.0, 1.0))))


def _slope_fit(t: np.ndarray, v: np.ndarray) -> float:
    """Least-squares dv/dt over the samples."""
    tc = t - t.mean()
    return float(np.dot(tc, v - v.mean()) / np.dot(tc, tc))


# a trajectory's columns: the state every ``trajectory_interval``, with the exchange step's
# index and the time of the last gear shift or lock-up change (-inf before any), which let
# ``replay_protocol`` rerun the steady test over it, then each wheel's spin (rad/s, forward
# rolling positive; slip is the mean of the four wheels' own, so it hides one wheel spinning
# while another grips, which the open differentials allow)
TRAJECTORY_COLUMNS = ("t", "v", "slip", "sinkage", "gear", "engine_rpm", "throttle", "x", "y",
                      "step", "t_shift")  # fmt: skip
SPIN_COLUMNS = tuple(f"spin_{c}" for c in CORNERS)
# and the centre differential's clutch torque on the front propshaft (N m; 0 when open), then
# each wheel's sinkage (m; the ``sinkage`` column is their mean, which hides one axle digging
# in while the chassis pitches the other out)
DRIVELINE_COLUMNS = ("centre_clutch",)
SINKAGE_COLUMNS = tuple(f"sinkage_{c}" for c in CORNERS)


def _v_max(status: str, v_final: float) -> float:
    """A record's v_max from its status: the window's mean speed if steady, 0 if immobilised,
    NaN otherwise (a timeout or a failure never becomes a number)."""
    return {"ok": v_final, "immobilised": 0.0}.get(status, math.nan)


def window_verdict(
    tw: np.ndarray, vw: np.ndarray, sw: Any, t_last_shift: float, st: CosimSettings
) -> tuple[str, str, float] | None:
    """The protocol's test over one window of speed samples (times ``tw``, speeds ``vw``, mean
    wheel slips ``sw``): ``(status, reason, steady start)`` if the run ends here, else None.

    Immobilised: the window's mean speed is under ``immobile_speed`` (or its mean slip over
    ``immobile_slip``) and the speed is not rising by ``steady_threshold``. Steady: the
    least-squares |dv/dt| is under ``steady_threshold`` (and under ``steady_relative`` times
    the window's mean speed, where set) and no shift or lock-up change (``t_last_shift``) falls
    inside the window.
    """
    mean_v, mean_s = float(vw.mean()), float(np.mean(sw))
    accel = _slope_fit(tw, vw)
    if (mean_v < st.immobile_speed or mean_s > st.immobile_slip) and accel < st.steady_threshold:
        if mean_s > st.immobile_slip:  # not gaining speed: not a launch transient
            why = f"slip -> 1 (mean slip {mean_s:.3f}, mean speed {mean_v:.3f} m/s)"
        else:
            why = f"speed -> 0 (mean speed {mean_v:.3f} m/s, mean slip {mean_s:.3f})"
        return "immobilised", why, math.nan
    bound = st.steady_threshold
    if st.steady_relative is not None:
        bound = min(bound, st.steady_relative * abs(mean_v))
    if tw[0] >= t_last_shift and abs(accel) < bound:
        return "ok", "steady state", float(tw[0])
    return None


def _terrain_verdict(exc: Exception, slips: list[float], st: CosimSettings) -> tuple[str, str]:
    """Status and reason of a run its terrain ended (module docstring). ``RolledBack``:
    immobilised. ``DugIn`` (a wheel through a finite bed): immobilised where the mean slip of
    the last second's samples (``slips``, ``sample_interval`` apart) reaches ``immobile_slip``,
    the wheels spinning in place or the vehicle sliding back; failed otherwise, as the bed was
    too shallow to tell what the vehicle would do. Anything else (one of the terrain's
    ``failure_types``, a blow-up): failed, never a number."""
    if isinstance(exc, RolledBack):
        return "immobilised", f"rolled back: {exc}"
    if not isinstance(exc, DugIn):
        return "failed", f"terrain: {exc}"
    n = max(1, round(1.0 / st.sample_interval))
    recent = slips[-n:]
    mean_s = float(np.mean(recent)) if recent else math.nan
    if mean_s >= st.immobile_slip:
        return "immobilised", f"dug in: {exc} (mean slip {mean_s:.3f} over the last second)"
    return "failed", f"bed too shallow: {exc} at mean slip {mean_s:.3f} (last second)"


def simulate(
    slope_deg: float,
    terrain: Terrain,
    vehicle: HMMWVParams | None = None,
    settings: CosimSettings | None = None,
    *,
    terrain_kind: str = "custom",
    c_kpa: float = float("nan"),
    phi_deg: float = float("nan"),
    progress: Any = None,
) -> RunRecord:
    """Run the v_max protocol for one vehicle on one terrain object (any ``Terrain``).

    Each step of ``settings.dt``: wheel poses and twists from the state (``wheel_states``) ->
    ``terrain.contact`` -> powertrain (throttle, gear, wheel torques) -> suspension forces and
    drag -> ABA with the wrenches as external forces -> ``terrain.step(dt)``. The vehicle starts
    at rest with each wheel at ``terrain.rest_height`` of its static load times cos(theta).
    ``wall_time`` covers the model build and the loop. ``progress(t, v)`` (optional) is called
    once per simulated second. A terrain error of one of ``terrain.failure_types`` (a DEM blow-up)
    ends the run with status ``failed`` and the error as its reason.
    """
    wall0 = time.perf_counter()
    st = settings or CosimSettings()
    p = vehicle or HMMWVParams()
    vm: VehicleModel = build_model(p)
    vm.set_gravity(slope_deg)
    model = vm.model
    data = model.createData()
    pt = Powertrain(p.powertrain)
    vm.set_wheel_armature(reflected_inertia(pt.gear, p.powertrain))
    v0 = float(st.initial_speed)  # validated by CosimSettings
    throttle_of = ThrottleController(ramp_time=0.0 if v0 > 0.0 else st.throttle_ramp)
    traction = None if st.slip_limit is None else TractionControl(st.slip_limit)
    cos_t = math.cos(math.radians(slope_deg))
    heights = np.array([terrain.rest_height(w * cos_t) for w in p.static_wheel_loads()])
    q = initial_configuration(vm, heights)
    v = np.zeros(model.nv)
    if v0 > 0.0:  # rolling without slip, in the gear the shift logic holds at v0
        v[0] = v0
        v[vm.iv_wheel] = v0 / p.tire_radius
        pt.warm_start(v0 / p.tire_radius, st.initial_gear, st.initial_locked, st.initial_engine_rpm)
        vm.set_wheel_armature(reflected_inertia(pt.gear, p.powertrain, pt.locked))
    tau = np.zeros(model.nv)
    fext = zero_forces(model)
    com = np.asarray(p.chassis_com)
    wheels = vm.wheels
    wrench_w = np.empty((len(wheels), 2, 3))  # force and torque on each wheel, terrain frame
    iq_s, iv_s, iv_w = vm.iq_susp, vm.iv_susp, vm.iv_wheel
    chassis = vm.chassis
    drag_k = 0.5 * p.air_density * p.drag_coefficient * p.frontal_area
    lock = p.powertrain.centre_lock_torque
    coupling = centre_coupling(vm) if lock is not None else None
    t_clutch = 0.0
    dt = st.dt
    every = max(1, round(st.sample_interval / dt))
    check_every = max(1, round(st.check_interval / dt))
    traj_every = max(1, round(st.trajectory_interval / dt))
    n_window = max(3, round(st.steady_window / (every * dt)))
    n_steps = round(st.t_max / dt)
    progress_every = max(1, round(1.0 / dt))
    ts, vs, slips, sinks = [], [], [], []
    traj: list[tuple[float, ...]] = []
    state_seen, t_last_shift = pt.state, -math.inf
    status, reason = "timeout", f"no steady state within t_max = {st.t_max} s"
    steady_start = math.nan
    step = 0
    t = 0.0
    vx = 0.0
    rc = np.eye(3)
    # a diverging run is caught by the finiteness check below and recorded as failed
    # the errors by which a terrain ends a run (``_terrain_verdict``): a blow-up of one of its
    # failure types, a vehicle that rolled back off it or dug through it
    ends = (RolledBack, DugIn, *getattr(terrain, "failure_types", ()))
    with np.errstate(invalid="ignore", over="ignore"):
        for step in range(1, n_steps + 1):
            t = (step - 1) * dt
            pos, rot, lin, ang, rc = wheel_states(vm, q, v)
            try:
                wrench = terrain.contact(WheelKinematics(pos, rot, lin, ang))
            except ends as exc:
                status, reason = _terrain_verdict(exc, slips, st)
                break
            vx = float(rc[0] @ v[:3])
            throttle = throttle_of(t, vx)
            if traction is not None:
                rim = float(np.mean(v[iv_w])) * p.tire_radius
                throttle = min(throttle, traction(rim, vx, dt))
            t_wheel = pt.step(t, dt, throttle, v[iv_w])
            if pt.state != state_seen:  # a shift or a lock-up change: new driveline inertia
                vm.set_wheel_armature(reflected_inertia(pt.gear, p.powertrain, pt.locked))
                state_seen, t_last_shift = pt.state, t
            tau[iv_s] = suspension_forces(q[iq_s], v[iv_s], vm)
            tau[iv_w] = t_wheel
            d = drag_k * v[0] * abs(v[0])
            # drag (-D, 0, 0) in the chassis frame at its COM c: moment c x F = (0, -D c_z, D c_y)
            fext[chassis] = pin.Force(
                np.array([-d, 0.0, 0.0]), np.array([0.0, -d * com[2], d * com[1]])
            )
            wrench_w[:, 0], wrench_w[:, 1] = wrench.force, wrench.torque
            local = np.matmul(wrench_w, rot).reshape(-1, 6)  # rows (R_i^T F_i, R_i^T M_i)
            for k, j in enumerate(wheels):
                fext[j] = pin.Force(local[k])
            if coupling is None:
                q, v, _ = step_dynamics(vm, data, q, v, tau, fext, dt)
            else:
                q, v, _, t_clutch = step_dynamics_clutched(
                    vm, data, q, v, tau, fext, dt, coupling, lock
                )
            try:
                terrain.step(dt)
            except ends as exc:
                status, reason = _terrain_verdict(exc, [*slips, float(wrench.slip.mean())], st)
                break
            if progress is not None and step % progress_every == 0:
                progress(t + dt, vx)
            if step % every == 0:
                ts.append(t + dt)
                vs.append(vx)
                slips.append(float(wrench.slip.mean()))
                sinks.append(float(wrench.sinkage.mean()))
            if st.trajectory and step % traj_every == 0:
                slip_now, sink_now = float(wrench.slip.mean()), float(wrench.sinkage.mean())
                traj.append((t + dt, vx, slip_now, sink_now, pt.gear, pt.engine_rpm, throttle,
                             float(q[0]), float(q[1]), step, t_last_shift, *v[iv_w],
                             t_clutch, *wrench.sinkage))  # fmt: skip
            if step % check_every:
                continue
            if not (
                np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and math.isfinite(pt.omega_e)
            ):
                status, reason = "failed", f"non-finite state at t = {t:.3f} s"
                break
            tilt = _chassis_tilt(rc)
            if tilt > st.max_tilt_deg:
                status, reason = "failed", f"chassis tilted {tilt:.0f} deg at t = {t:.3f} s"
                break
            if t + dt < st.t_min or len(vs) < n_window:
                continue
            verdict = window_verdict(
                np.array(ts[-n_window:]), np.array(vs[-n_window:]), slips[-n_window:],
                t_last_shift, st,
            )  # fmt: skip
            if verdict is not None:
                status, reason, steady_start = verdict
                break
    wall = time.perf_counter() - wall0
    win = slice(-n_window, None)
    v_final = float(np.mean(vs[win])) if vs else math.nan
    accel_final = _slope_fit(np.array(ts[win]), np.array(vs[win])) if len(vs) > 1 else math.nan
    v_max = _v_max(status, v_final)
    trajectory = None
    if st.trajectory:
        cols = [*TRAJECTORY_COLUMNS, *SPIN_COLUMNS, *DRIVELINE_COLUMNS, *SINKAGE_COLUMNS]
        import pandas as pd

        trajectory = pd.DataFrame(traj, columns=cols)
    return RunRecord(
        terrain=terrain_kind,
        c_kpa=c_kpa,
        phi_deg=phi_deg,
        slope_deg=slope_deg,
        v_max=v_max,
        status=status,
        reason=reason,
        mean_slip=float(np.mean(slips[win])) if slips else math.nan,
        sinkage=float(np.mean(sinks[win])) if sinks else math.nan,
        time_to_steady=steady_start,
        sim_time=t + dt,
        wall_time=wall,
        steps=step,
        v_final=v_final,
        gear=pt.gear,
        engine_rpm=pt.engine_rpm,
        locked=pt.locked,
        initial_speed=v0,
        accel_final=accel_final,
        trajectory=trajectory,
    )


def replay_protocol(trajectory: pd.DataFrame, settings: CosimSettings) -> dict[str, Any]:
    """The steady and immobilised tests of ``settings`` rerun over a recorded trajectory.

    The trajectory must be one of ``simulate``'s, recorded at the sampling interval
    (``trajectory_interval == sample_interval``) and left running past the time the tests need
    (e.g. ``t_min`` at ``t_max``: they run once, at the end). The replay checks every
    ``check_interval`` as the run does, over the same samples, so that under the run's own
    settings it ends where the run would have (to round-off in the ``t_min`` test; two shifts
    within one sampling interval count as the later one). Other windows and thresholds then
    cost no simulated time: this is how the protocol's sensitivity is measured
    (``benchmarks/bench_steady.py``). Returns the record's fields: status (``timeout`` if no
    test ends it within the trajectory), reason, v_max (m/s), time_to_steady, sim_time (s, the
    time the run would have taken), v_final, accel_final, mean_slip and sinkage over the last
    window.
    """
    missing = set(TRAJECTORY_COLUMNS) - set(trajectory.columns)
    if missing:
        raise ValueError(f"trajectory lacks the columns {sorted(missing)}")
    steps = trajectory["step"].to_numpy(dtype=np.int64)
    t = trajectory["t"].to_numpy(dtype=float)
    if len(steps) < 2:
        raise ValueError("trajectory has fewer than two samples")
    dt = float(t[-1] / steps[-1])
    every = max(1, round(settings.sample_interval / dt))
    if steps[0] != every or np.any(np.diff(steps) != every):
        raise ValueError(
            f"trajectory is not sampled every sample_interval = {settings.sample_interval} s"
            f" ({every} steps of {dt:.3g} s): record it with trajectory_interval ="
            " sample_interval"
        )
    v = trajectory["v"].to_numpy(dtype=float)
    slip = trajectory["slip"].to_numpy(dtype=float)
    sink = trajectory["sinkage"].to_numpy(dtype=float)
    shifts = np.unique(trajectory["t_shift"].to_numpy(dtype=float))  # each shift's time
    check_every = max(1, round(settings.check_interval / dt))
    n_window = max(3, round(settings.steady_window / (every * dt)))
    status, reason = "timeout", f"no steady state within the trajectory ({t[-1]:.2f} s)"
    # the run's checks up to the step before its next sample would have been recorded
    steady_start, s_end = math.nan, int(steps[-1]) + every - 1
    for s in range(check_every, s_end + 1, check_every):
        k = s // every  # the samples the run holds at its check of step s
        if s * dt < settings.t_min or k < n_window:
            continue
        seen = shifts[shifts < (s - 0.5) * dt]  # a shift of step s' is at (s' - 1) dt
        verdict = window_verdict(
            t[k - n_window : k],
            v[k - n_window : k],
            slip[k - n_window : k],
            float(seen[-1]) if len(seen) else -math.inf,
            settings,
        )
        if verdict is not None:
            (status, reason, steady_start), s_end = verdict, s
            break
    else:  # no test ended it: the run lasted at least the trajectory
        k, s_end = len(t), int(steps[-1])
    win = slice(max(0, k - n_window), k)
    v_final = float(np.mean(v[win]))
    return {
        "status": status,
        "reason": reason,
        "v_max": _v_max(status, v_final),
        "time_to_steady": steady_start,
        "sim_time": s_end * dt,
        "v_final": v_final,
        "accel_final": _slope_fit(t[win], v[win]) if win.stop - win.start > 1 else math.nan,
        "mean_slip": float(np.mean(slip[win])),
        "sinkage": float(np.mean(sink[win])),
    }


def simulate_vmax(
    c_kpa: float,
    phi_deg: float,
    slope_deg: float,
    terrain: str = "rigid",
    settings: CosimSettings | dict[str, Any] | None = None,
    *,
    vehicle: HMMWVParams | dict[str, Any] | None = None,
    terrain_params: RigidParams | WongReeceParams | None = None,
    pressure_sinkage: dict[str, float] | None = None,
    micro: Any = None,
    dem: dict[str, Any] | None = None,
    seed: int = 0,
    progress: Any = None,
) -> RunRecord:
    """Maximum attainable speed of the HMMWV on one terrain: the single entry point.

    ``terrain``: ``rigid`` (ignores c and phi) or ``bekker`` (Wong-Reece wheel with
    Janosi-Hanamoto shear on the Mohr-Coulomb strength (c, phi), and Reece's pressure-sinkage
    with the terrain's own cohesion, ``BekkerSoil.from_c_phi``, overridable by
    ``pressure_sinkage``) or ``dem`` (the Warp DEM soil with a moving patch under each wheel,
    ``gspknn.cosim.dem_terrain``: ``micro`` are the terrain's calibrated micro-parameters,
    ``dem`` its fidelity settings, ``seed`` the particle generation's; unless ``dem`` turns
    ``warm_start`` off or ``settings`` give an initial speed, the run continues the steady state
    of the same terrain on Bekker-Wong soil under the default protocol, whose wall time is
    included; without a Bekker-Wong steady state the vehicle starts from rest). ``settings`` and
    ``vehicle`` may be dataclasses or JSON-like dicts.
    """
    st = settings if isinstance(settings, CosimSettings) else CosimSettings.from_dict(settings)
    p = vehicle if isinstance(vehicle, HMMWVParams) else HMMWVParams.from_dict(vehicle or {})
    geom = WheelGeometry(p.tire_radius, p.tire_width)
    pre_wall = 0.0  # s, the Bekker-Wong launch of a warm-started DEM run
    if terrain == "dem":
        from gspknn.cosim.dem_terrain import DemTerrain, DemTerrainSettings

        if micro is None:
            raise ValueError("the dem terrain needs the terrain's micro-parameters (micro=)")
        dem_st = DemTerrainSettings.from_dict(dem)
        if dem_st.warm_start and st.initial_speed == 0.0:
            pre = simulate_vmax(
                c_kpa,
                phi_deg,
                slope_deg,
                "bekker",
                CosimSettings(dt=st.dt),  # the default protocol: a shortened one is for DEM
                vehicle=p,
                pressure_sinkage=pressure_sinkage,
            )
            pre_wall = pre.wall_time
            st = replace(st, **dem_warm_start(pre, dem_st.warm_start_cap))
        st = replace(st, dt=dem_st.exchange_dt)  # the DEM terrain's own exchange step
        terr: Terrain = DemTerrain(geom, micro, slope_deg, dem_st, dt=st.dt, seed=seed)
    else:
        terr = make_terrain(terrain, geom, c_kpa, phi_deg, terrain_params, 4, pressure_sinkage)
    rec = simulate(
        slope_deg,
        terr,
        p,
        st,
        terrain_kind=terrain,
        c_kpa=c_kpa,
        phi_deg=phi_deg,
        progress=progress,
    )
    rec.wall_time += pre_wall
    if terrain == "dem":
        rec.particles = terr.stats.particles  # type: ignore[attr-defined]
        rec.bed_depth = terr.bed_depth  # type: ignore[attr-defined]
        rec.device = terr.solver.device if terr.solver is not None else "n/a"  # type: ignore
    return rec


def dem_warm_start(pre: RunRecord, cap: float | None) -> dict[str, Any]:
    """The initial state a DEM run takes from the Bekker-Wong run ``pre`` of its terrain
    (``CosimSettings`` fields): its steady state (speed, gear, lock-up, engine speed), or, if
    that is faster than ``cap``, a rolling start at ``cap`` in the shift logic's gear, from
    which the vehicle accelerates to its DEM steady state; nothing (a start from rest) if
    ``pre`` has no positive steady speed."""
    if pre.status != "ok" or not pre.v_max > 0.0:
        return {}
    if cap is not None and pre.v_max > cap:
        return {
            "initial_speed": float(cap),
            "initial_gear": 0,
            "initial_locked": None,
            "initial_engine_rpm": 0.0,
        }
    return {
        "initial_speed": pre.v_max,
        "initial_gear": pre.gear,
        "initial_locked": pre.locked,
        "initial_engine_rpm": pre.engine_rpm,
    }


class TractionLimitError(ValueError):
    """No steady state: a wheel would need more than mu N (open differentials)."""


@dataclass(frozen=True)
class SteadyState:
    """Quasi-static steady state of the vehicle on the rigid plane."""

    speed: float  # m/s
    engine_rpm: float
    turbine_rpm: float
    gear: int
    wheel_torque: float  # N m per wheel
    slip: tuple[float, ...]  # per wheel
    loads: tuple[float, ...]  # N per wheel
    locked: bool = False  # torque-converter lock-up engaged


class _RigidBalance:
    """Force, moment and wheel-speed balances of the vehicle on the rigid plane (one slope)."""

    def __init__(self, slope_deg: float, p: HMMWVParams, rp: RigidParams, throttle: float):
        self.p, self.rp, self.pp, self.throttle = p, rp, p.powertrain, throttle
        self.th = math.radians(slope_deg)
        self.slope_deg = slope_deg
        self.m = p.total_mass
        self.xs = p.corner_positions()[:, 0]
        mu_u = p.unsprung_mass
        self.x_c = (p.chassis_mass * p.chassis_com[0] + mu_u * self.xs.sum()) / self.m

    def loads(self, fx_sum: float, drag: float) -> tuple[np.ndarray, np.ndarray]:
        """Wheel loads and loaded radii r_i = R - N_i / k from the pitch-moment balance."""
        p, rp, m, th = self.p, self.rp, self.m, self.th
        big_r, k, mu_u, x_c = p.tire_radius, rp.stiffness, p.unsprung_mass, self.x_c
        nl = np.full(4, m * G0 * math.cos(th) / 4.0)
        for _ in range(4):  # fixed point on the loaded radii
            rl = big_r - nl / k
            h_w = float(rl.mean())
            z_c = (p.chassis_mass * (h_w + p.chassis_com[2]) + 4 * mu_u * h_w) / m
            h_d = h_w + p.chassis_com[2]
            # moment about y at the COM: sum(-z_c F_i - (x_i - x_c) N_i - f N_i r_i)
            #   + (h_d - z_c)(-D) = 0 with N_f + N_r = W cos(theta) (two wheels per axle)
            w_n = m * G0 * math.cos(th)
            xf, xr = self.xs[0], self.xs[2]
            rf, rr = rl[0], rl[2]
            rhs = (
                -z_c * fx_sum
                - (h_d - z_c) * drag
                - (xr - x_c) * w_n
                - rp.rolling_resistance * rr * w_n
            )
            n_f = rhs / ((xf - x_c) - (xr - x_c) + rp.rolling_resistance * (rf - rr))
            nl = np.array([n_f, n_f, w_n - n_f, w_n - n_f]) / 2.0
        return nl, big_r - nl / k

    def force(self, t_w: float, v: float) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Force residual (N) and mean wheel speed implied by wheel torque t_w at speed v."""
        p, rp = self.p, self.rp
        drag = aero_drag(v, p.air_density, p.drag_coefficient, p.frontal_area)
        fx_sum = drag + self.m * G0 * math.sin(self.th)
        nl, rl = self.loads(fx_sum, drag)
        fx = t_w / rl - rp.rolling_resistance * nl
        fx_c = np.clip(fx, -0.999 * rp.friction * nl, 0.999 * rp.friction * nl)
        s = np.array(
            [tyre_slip(f, n, rp.slip_stiffness, rp.friction) for f, n in zip(fx_c, nl, strict=True)]
        )
        return float(fx.sum() - fx_sum), float(np.mean(v / (rl * (1.0 - s)))), fx, nl

    def solve(self, gear: int, mode: str) -> tuple[float, float, float, float]:
        """(w_e, w_mean, v, T_w) of the steady state in ``gear``; raises ``RuntimeError`` if none.

        mode ``converter``: T_e(w_e) = T_in(w_e, w_t), w_t = w_mean/(g b) <= w_e, T_w = T_out/(4gb);
        ``locked``: w_e = w_t, T_w = T_e(w_e)/(4gb); ``coupled`` (no lock-up clutch, Chrono's
        converter at r = 1): T_out = T_in with |T_in| <= (w_e/K(1))^2, the band in which
        Chrono's converter chatters about coupling (its torque jumps from +(w/K(1))^2 to
        -(w/K(1))^2 at r = 1), as the simulation does.
        """
        pp, big_r, thr = self.pp, self.p.tire_radius, self.throttle
        gb = pp.gear_ratios[gear - 1] * pp.bevel_ratio
        w_e0 = 2400.0 * RPM
        if mode == "converter":

            def res(x: np.ndarray) -> np.ndarray:
                w_e, w_mean, v = x
                t_w, t_in = wheel_torque(w_e, w_mean, gear, pp)
                force, w_wheels, _, _ = self.force(t_w, v)
                return np.array([(engine_torque(w_e, thr, pp) - t_in) / 100.0, force / 1000.0,
                                 w_mean - w_wheels])  # fmt: skip

            x0 = [w_e0, 0.9 * w_e0 * gb, 0.9 * w_e0 * gb * big_r]
        elif mode == "locked":

            def res(x: np.ndarray) -> np.ndarray:
                w_mean, v = x
                t_w = engine_torque(w_mean / gb, thr, pp) / (4.0 * gb)
                force, w_wheels, _, _ = self.force(t_w, v)
                return np.array([force / 1000.0, w_mean - w_wheels])

            x0 = [2550.0 * RPM * gb, 2550.0 * RPM * gb * big_r]
        elif mode == "coupled":

            def res(x: np.ndarray) -> np.ndarray:
                w_e, t_in, v = x
                force, w_wheels, _, _ = self.force(t_in / (4.0 * gb), v)
                return np.array([(engine_torque(w_e, thr, pp) - t_in) / 100.0, force / 1000.0,
                                 w_e * gb - w_wheels])  # fmt: skip

            x0 = [w_e0, 50.0, w_e0 * gb * big_r]
        else:
            raise ValueError(f"unknown drive mode {mode!r}")
        from scipy.optimize import fsolve  # here: the co-simulation jobs never need it (roots.py)

        sol, _, ier, msg = fsolve(res, x0, full_output=True)
        if ier != 1 or np.max(np.abs(res(sol))) > 1e-6:
            where = f"gear {gear}, slope {self.slope_deg}"
            raise RuntimeError(f"no {mode} steady state ({where}): {msg}")
        if mode == "converter":
            w_e, w_mean, v = sol
            if w_mean / gb > w_e:
                raise RuntimeError(f"converter would overrun (gear {gear}, slope {self.slope_deg})")
            return float(w_e), float(w_mean), float(v), wheel_torque(w_e, w_mean, gear, pp)[0]
        if mode == "locked":
            w_mean, v = sol
            w_e = w_mean / gb
            return float(w_e), float(w_mean), float(v), engine_torque(w_e, thr, pp) / (4.0 * gb)
        w_e, t_in, v = sol
        if abs(t_in) > (w_e / _interp(1.0, pp.capacity_map)) ** 2:
            raise RuntimeError(f"no coupled steady state (gear {gear}, slope {self.slope_deg})")
        return float(w_e), float(w_e * gb), float(v), float(t_in / (4.0 * gb))


def rigid_steady_state(
    slope_deg: float,
    vehicle: HMMWVParams | None = None,
    rigid: RigidParams | None = None,
    gear: int | None = None,
    throttle: float = 1.0,
    locked: bool | None = None,
) -> SteadyState:
    """Steady speed from the force balance of the same powertrain and resistances.

    Unknowns (w_e, w_mean, v) solve
      T_e(w_e) = T_in(w_e, w_t),  w_t = w_mean / (g b)                      (engine)
      sum_i F_i = D(v) + m g sin(theta),  F_i = T_w / r_i - f N_i            (vehicle)
      w_mean = mean_i v / (r_i (1 - s_i)),  s_i = tyre_slip(F_i, N_i)       (wheels)
    with T_w = T_out / (4 g b), loaded radii r_i = R - N_i / k and the axle loads N_i from
    the pitch-moment balance about the centre of mass (ground forces, rolling-resistance
    moments, drag at the chassis COM height). With the lock-up engaged w_e = w_t and
    T_w = T_e(w_e) / (4 g b); without a lock-up clutch, a load below the converter's coupling
    torque is carried at r = 1 (``_RigidBalance.solve``, mode ``coupled``). ``gear=None`` and
    ``locked=None`` take the gear and clutch state the shift logic settles in
    (``settled_drive``).
    """
    p = vehicle or HMMWVParams()
    rp = rigid or RigidParams()
    pp = p.powertrain
    bal = _RigidBalance(slope_deg, p, rp, throttle)
    if gear is None:
        gear, l_set = settled_drive(slope_deg, p, rp, throttle)
        locked = l_set if locked is None else locked
    elif locked is None:
        locked = _lockup_engaged(bal, gear)
    if locked:
        w_e, w_mean, v, t_w = bal.solve(gear, "locked")
    else:
        try:
            w_e, w_mean, v, t_w = bal.solve(gear, "converter")
        except RuntimeError:
            w_e, w_mean, v, t_w = bal.solve(gear, "coupled")
    _, _, fx, nl = bal.force(t_w, v)
    if np.any(np.abs(fx) >= 0.999 * rp.friction * nl):
        raise TractionLimitError(f"traction limit exceeded on slope {slope_deg} deg (gear {gear})")
    s = tuple(
        float(tyre_slip(f, n, rp.slip_stiffness, rp.friction)) for f, n in zip(fx, nl, strict=True)
    )
    gb = pp.gear_ratios[gear - 1] * pp.bevel_ratio
    return SteadyState(
        speed=float(v),
        engine_rpm=float(w_e / RPM),
        turbine_rpm=float(w_mean / gb / RPM),
        gear=gear,
        wheel_torque=float(t_w),
        slip=s,
        loads=tuple(float(x) for x in nl),
        locked=bool(locked),
    )


def settled_drive(
    slope_deg: float,
    vehicle: HMMWVParams | None = None,
    rigid: RigidParams | None = None,
    throttle: float = 1.0,
) -> tuple[int, bool]:
    """(gear, lock-up) the shift logic settles in when the vehicle launches from rest.

    "traction" schedule: the vehicle stays in gear g if its converter steady state there turns
    the driveshaft below g's upshift speed (``shift_schedule``); otherwise it reaches that speed
    and upshifts (the thrust is continuous at the crossover, so it never drops back).
    "chrono": ``_settled_gear_chrono``. In the top gear the lock-up engages if the converter
    steady state reaches ``lockup_ratio`` (or the converter would run at coupling)."""
    p = vehicle or HMMWVParams()
    rp = rigid or RigidParams()
    pp = p.powertrain
    bal = _RigidBalance(slope_deg, p, rp, throttle)
    if pp.shift_strategy == "chrono":
        gear = _settled_gear_chrono(slope_deg, p, rp, throttle)
    else:
        up = shift_schedule(pp).up
        gear = 1
        while gear < pp.top_gear:
            try:
                _, w_mean, _, _ = bal.solve(gear, "converter")
            except RuntimeError:  # the converter reaches coupling: past the upshift speed
                gear += 1
                continue
            if w_mean / pp.bevel_ratio < up[gear - 1]:
                break
            gear += 1
    return gear, _lockup_engaged(bal, gear)


def _lockup_engaged(bal: _RigidBalance, gear: int) -> bool:
    """Whether the lock-up engages in ``gear``: only in the top gear, once the converter's speed
    ratio reaches ``lockup_ratio`` on the way to its steady state (the ratio rises with speed),
    or if the converter would run at coupling."""
    pp = bal.pp
    if pp.lockup_ratio is None or gear != pp.top_gear:
        return False
    try:
        w_e, w_mean, _, _ = bal.solve(gear, "converter")
    except RuntimeError:
        return True
    gb = pp.gear_ratios[gear - 1] * pp.bevel_ratio
    return w_mean / gb >= pp.lockup_ratio * w_e


def _settled_gear_chrono(slope_deg: float, p: HMMWVParams, rp: RigidParams, throttle: float) -> int:
    """Gear reached under Chrono's turbine-speed rule when upshifting from 1st: stay in gear g
    unless the vehicle still accelerates with the turbine at the upshift speed (engine torque
    balanced at that turbine speed, no slip, resistances f m g cos + m g sin + D)."""
    pp = p.powertrain
    th = math.radians(slope_deg)
    m = p.total_mass
    w_t = pp.upshift_rpm * RPM
    for gear in range(1, len(pp.gear_ratios)):
        g, b = pp.gear_ratios[gear - 1], pp.bevel_ratio
        w_mean = w_t * g * b

        def balance(w_e: float, w_mean: float = w_mean, gear: int = gear) -> float:
            return engine_torque(w_e, throttle, pp) - wheel_torque(w_e, w_mean, gear, pp)[1]

        w_e = brentq(balance, w_t * (1 + 1e-9), pp.torque_map[-1][0] * RPM)
        t_w = wheel_torque(w_e, w_mean, gear, pp)[0]
        v = w_mean * p.tire_radius
        resist = m * G0 * (rp.rolling_resistance * math.cos(th) + math.sin(th))
        resist += aero_drag(v, p.air_density, p.drag_coefficient, p.frontal_area)
        if 4.0 * t_w / p.tire_radius <= resist:
            return gear
    return len(pp.gear_ratios)


def rigid_gradeability(
    vehicle: HMMWVParams | None = None, rigid: RigidParams | None = None, tol: float = 0.01
) -> float:
    """Largest slope (deg) with a steady state of ``rigid_steady_state``, by bisection on the
    traction limit; with open differentials the least-loaded (front) wheels set it."""
    lo, hi = 0.0, 60.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        try:
            rigid_steady_state(mid, vehicle, rigid)
            lo = mid
        except TractionLimitError:
            hi = mid
    return lo
