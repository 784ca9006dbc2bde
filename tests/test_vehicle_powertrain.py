"""Powertrain: Chrono HMMWV engine map, torque converter and lock-up, gearbox and its shift
schedule, driveline, drag, throttle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from gspknn.vehicle import (
    RPM,
    Powertrain,
    PowertrainParams,
    ThrottleController,
    aero_drag,
    centre_clutch_torque,
    converter_torques,
    engine_torque,
    next_gear,
    reflected_inertia,
    stall_engine_speed,
    wheel_torque,
)
from gspknn.vehicle.powertrain import (
    converter_output,
    lockup_release_speed,
    scheduled_gear,
    shift_schedule,
    tractive_torque,
)

P = PowertrainParams()


def test_engine_map_values():
    # full-throttle map points (HMMWV_EngineShafts) plus the loss map at the same speed
    assert engine_torque(1600 * RPM, 1.0, P) == pytest.approx(793 + (-50 - 20 * 0.6))
    assert engine_torque(2500 * RPM, 1.0, P) == pytest.approx(558 - 80)
    assert engine_torque(2600 * RPM, 1.0, P) == pytest.approx(0.5 * (558 - 400) - 82)
    assert engine_torque(1600 * RPM, 0.0, P) == pytest.approx(-62.0)  # closed throttle: losses
    # peak power of the map ~153 kW (hmmwv.md) near 2000 rpm
    rpm = np.linspace(800, 2700, 1901)
    power = [
        (engine_torque(r * RPM, 1.0, P) - engine_torque(r * RPM, 0.0, P)) * r * RPM for r in rpm
    ]
    assert max(power) == pytest.approx(153e3, rel=0.01)


def test_converter_stall_and_coupling():
    w = 2000 * RPM
    t_in, t_out = converter_torques(w, 0.0, P)
    assert t_in == pytest.approx((w / 15.0) ** 2)  # K(0) = 15
    assert t_out == pytest.approx(2.0 * t_in)  # torque ratio 2 at stall
    t_in, t_out = converter_torques(w, 0.9 * w, P)
    assert t_in == pytest.approx((w / 18.0) ** 2)
    assert t_out / t_in == pytest.approx(1.15 - 0.15 * 0.6)  # TR(0.75) = 1.15, TR(1) = 1
    # reverse flow (turbine faster): the turbine drives the impeller, no multiplication
    t_in, t_out = converter_torques(w, 1.1 * w, P)
    assert t_in == pytest.approx(-((w / 18.0) ** 2))
    assert t_out == pytest.approx(t_in)
    assert converter_torques(-1.0, 5.0, P) == (0.0, 0.0)


def test_stall_speed_balances_engine_and_converter():
    w = stall_engine_speed(P)
    assert engine_torque(w, 1.0, P) == pytest.approx((w / 15.0) ** 2, rel=1e-9)
    assert 2500 < w / RPM < 2700  # Chrono's loose converter lets the engine reach its fade


def test_chrono_shift_logic():
    up, down = P.upshift_rpm * RPM, P.downshift_rpm * RPM
    assert next_gear(1, up * 1.01, P) == 2
    assert next_gear(3, up * 1.5, P) == 3  # no 4th gear
    assert next_gear(2, down * 0.99, P) == 1
    assert next_gear(1, 0.0, P) == 1
    assert next_gear(2, 0.5 * (up + down), P) == 2


def test_driveline_conserves_power():
    w_e, w_mean = 2400 * RPM, 9.0
    for gear in (1, 2, 3):
        t_w, t_in = wheel_torque(w_e, w_mean, gear, P)
        g = P.gear_ratios[gear - 1]
        w_t = w_mean / (g * 0.2)
        t_out = converter_torques(w_e, w_t, P)[1]
        assert 4 * t_w * w_mean == pytest.approx(t_out * w_t)
    # overall 1st-gear reduction 1 / (0.2 * 0.2) = 25:1 (hmmwv.md)
    t_w, _ = wheel_torque(w_e, 0.0, 1, P)
    assert 4 * t_w == pytest.approx(25 * converter_torques(w_e, 0.0, P)[1])


def test_reflected_inertia_by_hand():
    # 3rd gear: ingear 0.3 / (0.8 * 0.2)^2 + (0.5 + 0.5) / 0.2^2 + (0.5 + 0.5) / 0.2^2, over 4
    assert reflected_inertia(3, P) == pytest.approx((0.3 / 0.16**2 + 25 + 25) / 4)
    assert reflected_inertia(1, P) > reflected_inertia(2, P) > reflected_inertia(3, P)
    # lock-up: the engine (1.6 kg m^2) turns with the turbine
    extra = reflected_inertia(3, P, locked=True) - reflected_inertia(3, P)
    assert extra == pytest.approx(1.6 / 0.16**2 / 4)


def test_powertrain_runs_up_to_stall_with_wheels_held():
    pt = Powertrain(P)
    assert pt.engine_rpm == pytest.approx(800.0)
    for k in range(3000):
        torques = pt.step(k * 1e-3, 1e-3, 1.0, np.zeros(4))
    assert pt.omega_e == pytest.approx(stall_engine_speed(P), rel=1e-3)
    assert np.allclose(torques, 25 * 2 * (pt.omega_e / 15) ** 2 / 4, rtol=1e-3)
    assert pt.gear == 1


def test_powertrain_upshifts_after_latency():
    pt = Powertrain(P)
    fast = np.full(4, 2600 * RPM * 0.2 * 0.2)  # turbine 2600 rpm in 1st
    pt.step(0.5, 1e-3, 1.0, fast)
    assert pt.gear == 1  # shift latency 1 s not elapsed
    pt.step(1.0, 1e-3, 1.0, fast)
    assert pt.gear == 2
    pt.step(1.5, 1e-3, 1.0, np.full(4, 2600 * RPM * 0.4 * 0.2))
    assert pt.gear == 2  # latency since the last shift
    pt.step(2.0, 1e-3, 1.0, np.full(4, 2600 * RPM * 0.4 * 0.2))
    assert pt.gear == 3


def test_drag_and_throttle():
    assert aero_drag(20.0, 1.2, 0.65, 3.6) == pytest.approx(0.5 * 1.2 * 0.65 * 3.6 * 400)
    assert aero_drag(-20.0, 1.2, 0.65, 3.6) == pytest.approx(-0.5 * 1.2 * 0.65 * 3.6 * 400)
    th = ThrottleController(ramp_time=0.5)
    assert th(0.0, 0.0) == 0.0
    assert th(0.25, 0.0) == pytest.approx(0.5)
    assert th(3.0, 30.0) == 1.0
    cruise = ThrottleController(ramp_time=0.5, target_speed=10.0, gain=0.5)
    assert cruise(3.0, 9.0) == pytest.approx(0.5)
    assert cruise(3.0, 11.0) == 0.0


def test_converter_output_balances_engine_and_impeller():
    for rpm in (0.0, 800.0, 1600.0, 2200.0):
        w_t = rpm * RPM
        w_e, t_out = converter_output(w_t, P)
        t_in, t_out_ref = converter_torques(w_e, w_t, P)
        assert engine_torque(w_e, 1.0, P) == pytest.approx(t_in, rel=1e-8)
        assert t_out == pytest.approx(t_out_ref) and w_e > w_t
    assert converter_output(0.0, P)[0] == pytest.approx(stall_engine_speed(P), rel=1e-8)
    # beyond the fade the engine cannot drive the turbine: no thrust
    assert converter_output(2700 * RPM, P)[1] == 0.0


def test_upshifts_at_the_tractive_effort_crossover():
    """The traction schedule upshifts where the next gear starts to pull harder, which is well
    below Chrono's 2500 rpm turbine speed (a loaded, loose converter never gets there)."""
    s = shift_schedule(P)
    assert len(s.up) == len(s.down) == 2
    for k, w in enumerate(s.up, start=1):
        assert tractive_torque(w, k, P) == pytest.approx(tractive_torque(w, k + 1, P), rel=1e-6)
        assert tractive_torque(0.97 * w, k, P) > tractive_torque(0.97 * w, k + 1, P)
        assert tractive_torque(1.03 * w, k, P) < tractive_torque(1.03 * w, k + 1, P)
        assert w / P.gear_ratios[k - 1] < P.upshift_rpm * RPM
        assert s.down[k - 1] == pytest.approx(0.8 * w)  # 20 % hysteresis


def test_schedule_hysteresis_prevents_hunting():
    s = shift_schedule(P)
    up1, up2 = s.up
    assert scheduled_gear(1, 0.99 * up1, P) == 1
    assert scheduled_gear(1, up1, P) == 2
    assert scheduled_gear(2, up1, P) == 2  # just after the upshift: no way back
    assert scheduled_gear(2, 0.81 * up1, P) == 2
    assert scheduled_gear(2, 0.79 * up1, P) == 1
    assert scheduled_gear(2, up2, P) == 3
    assert scheduled_gear(3, 10 * up2, P) == 3  # no 4th gear
    assert scheduled_gear(3, 0.79 * up2, P) == 2


def _drive(strategy: str, resist: float, t_end: float = 25.0, dt: float = 5e-3):
    """A lumped vehicle (mass m, rigid rolling radius r, no slip) under a constant resistance:
    m dv/dt = 4 T_w / r - R with all wheels at v / r, full throttle."""
    p = PowertrainParams.from_dict({"shift_strategy": strategy})
    pt, m, r, v = Powertrain(p), 2690.0, 0.467, 0.0
    for k in range(round(t_end / dt)):
        t_w = pt.step(k * dt, dt, 1.0, np.full(4, v / r))
        v = max(0.0, v + dt * (4 * t_w[0] / r - resist) / m)
    return pt, v


def test_loaded_vehicle_leaves_first_gear_only_with_the_schedule():
    """R = 10 kN: in 1st the converter settles with the turbine below 2500 rpm, so Chrono's rule
    stays there; the schedule upshifts at the crossover and settles in 2nd where the 2nd-gear
    tractive effort equals R, about 40 % faster."""
    resist, r, b = 10e3, 0.467, P.bevel_ratio

    def speed_in(gear: int) -> float:  # steady speed of the tractive-effort curve in gear
        return brentq(lambda v: tractive_torque(v / (r * b), gear, P) / (b * r) - resist, 0.1, 9)

    chrono, v_chrono = _drive("chrono", resist)
    assert chrono.gear == 1
    assert v_chrono == pytest.approx(speed_in(1), rel=0.01)
    assert v_chrono / (r * P.gear_ratios[0] * b) < P.upshift_rpm * RPM
    traction, v_traction = _drive("traction", resist)
    assert traction.gear == 2
    assert v_traction == pytest.approx(speed_in(2), rel=0.01)
    assert v_traction > 1.3 * v_chrono


def test_lockup_engages_in_top_gear_and_releases_below_its_speed():
    w_rel = lockup_release_speed(P)
    # below the release speed the converter multiplies more torque than direct drive
    assert converter_output(w_rel, P)[1] == pytest.approx(engine_torque(w_rel, 1.0, P), rel=1e-6)
    assert converter_output(0.8 * w_rel, P)[1] > engine_torque(0.8 * w_rel, 1.0, P)
    assert converter_output(1.2 * w_rel, P)[1] < engine_torque(1.2 * w_rel, 1.0, P)
    gb = 0.8 * 0.2
    w_e = 2500 * RPM
    pt = Powertrain(P, omega_e=w_e, gear=3, t_last_shift=-10.0)
    wheels = np.full(4, 0.95 * w_e * gb)  # speed ratio 0.95 >= 0.9
    torques = pt.step(0.0, 1e-3, 1.0, wheels)
    assert pt.locked and pt.omega_e == pytest.approx(0.95 * w_e)
    assert torques == pytest.approx(engine_torque(0.95 * w_e, 1.0, P) / (4 * gb))
    pt.step(1e-3, 1e-3, 1.0, np.full(4, 0.9 * w_rel * gb))
    assert not pt.locked
    # not in a lower gear, not below the ratio, not when disabled
    for params, gear, ratio in (
        (P, 2, 0.95),
        (P, 3, 0.85),
        (replace(P, lockup_ratio=None), 3, 0.95),
    ):
        pt = Powertrain(params, omega_e=w_e, gear=gear, t_last_shift=-10.0)
        pt.step(0.0, 1e-3, 1.0, np.full(4, ratio * w_e * params.gear_ratios[gear - 1] * 0.2))
        assert not pt.locked


def test_unknown_shift_strategy_is_rejected():
    with pytest.raises(ValueError, match="shift_strategy"):
        PowertrainParams.from_dict({"shift_strategy": "manual"})


def test_warm_start_state_follows_the_shift_logic():
    from gspknn.vehicle.powertrain import RPM, Powertrain, PowertrainParams

    p = PowertrainParams()
    gears, locks = [], []
    for w in np.linspace(0.5, 60.0, 40):  # wheel speed, rad/s
        pt = Powertrain(p)
        pt.warm_start(float(w))
        gears.append(pt.gear)
        locks.append(pt.locked)
        assert pt.omega_e >= p.idle_rpm * RPM - 1e-9
        if pt.locked:  # the engine turns with the turbine
            g = p.gear_ratios[pt.gear - 1]
            assert pt.omega_e == pytest.approx(w / (g * p.bevel_ratio))
    assert gears == sorted(gears) and gears[0] == 1 and gears[-1] == p.top_gear
    assert any(locks) and all(g == p.top_gear for g, lk in zip(gears, locks, strict=True) if lk)
    pt = Powertrain(p)
    pt.warm_start(10.0, gear=2, locked=False, engine_rpm=1500.0)
    assert (pt.gear, pt.locked) == (2, False)
    assert pt.engine_rpm == pytest.approx(1500.0)


def test_traction_control_eases_off_above_the_slip_limit():
    from gspknn.vehicle.powertrain import TractionControl

    tc = TractionControl(0.2, band=0.1, tau=0.1)
    assert tc.slip(10.0, 9.0) == pytest.approx(0.1)
    # from rest the floor (2 m/s) keeps a slowly turning wheel from counting as slip 1
    assert tc.slip(0.5, 0.0) == pytest.approx(0.25)
    assert tc(10.0, 9.0, 1e-3) == 1.0  # below the limit: no cap
    # a spinning wheel (slip 0.5, past limit + band): the cap decays as exp(-t / tau)
    caps = [tc(10.0, 5.0, 1e-3) for _ in range(100)]
    assert caps[-1] == pytest.approx((1 - 1e-3 / 0.1) ** 100, rel=1e-9)
    assert np.all(np.diff(caps) < 0)
    # halfway into the band the cap settles at one half, and recovers once the slip is gone
    for _ in range(2000):
        cap = tc(10.0, 7.5, 1e-3)
    assert cap == pytest.approx(0.5, abs=1e-6)
    for _ in range(2000):
        cap = tc(10.0, 10.0, 1e-3)
    assert cap == pytest.approx(1.0, abs=1e-6)
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match="slip_limit"):
            TractionControl(bad)


def test_centre_clutch_sticks_within_its_limit_and_slips_beyond():
    """The velocity-level Coulomb clutch: within the limit it ends the step with the propshafts
    at one speed; beyond it, it transmits the limit against the relative motion, so it never
    reverses the relative speed and its power T s is never positive."""
    dt, m = 1e-3, 0.02  # s; rad/s^2 per N m
    # sticking: s' = s + dt (s_dot + m T) = 0
    t = centre_clutch_torque(0.05, 3.0, m, 1e4, dt)
    assert 0.05 + dt * (3.0 + m * t) == pytest.approx(0.0, abs=1e-12)
    assert t == pytest.approx(-(0.05 / dt + 3.0) / m)
    # slipping: the front propshaft faster by far, the limit acts on it backwards
    assert centre_clutch_torque(50.0, 0.0, m, 100.0, dt) == -100.0
    assert centre_clutch_torque(-50.0, 0.0, m, 100.0, dt) == 100.0
    assert centre_clutch_torque(50.0, 0.0, m, 0.0, dt) == 0.0  # open
    rng = np.random.default_rng(3)
    for s, s_dot, lim in zip(rng.normal(0, 5, 500), rng.normal(0, 500, 500),
                             rng.exponential(200, 500), strict=True):  # fmt: skip
        t = centre_clutch_torque(s, s_dot, m, lim, dt)
        free = s + dt * s_dot
        after = s + dt * (s_dot + m * t)
        assert abs(t) <= lim
        assert after * free >= 0.0 and abs(after) <= abs(free) + 1e-12  # never reversed
        assert t * after <= 1e-12  # power against the (end-of-step) relative motion
    assert centre_clutch_torque(1.0, 0.0, m, math.inf, dt) == pytest.approx(-1.0 / (dt * m))
    with pytest.raises(ValueError, match="mobility"):
        centre_clutch_torque(1.0, 0.0, 0.0, 100.0, dt)


def test_centre_lock_torque_is_validated():
    assert PowertrainParams.from_dict({"centre_lock_torque": 100}).centre_lock_torque == 100
    assert PowertrainParams(centre_lock_torque=math.inf).centre_lock_torque == math.inf
    for bad in (-1.0, "locked"):
        with pytest.raises(ValueError, match="centre_lock_torque"):
            PowertrainParams.from_dict({"centre_lock_torque": bad})
