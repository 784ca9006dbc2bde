"""Powertrain: Chrono HMMWV engine map, torque converter, gearbox, driveline, drag, throttle."""

from __future__ import annotations

import numpy as np
import pytest

from gspknn.vehicle import (
    RPM,
    Powertrain,
    PowertrainParams,
    ThrottleController,
    aero_drag,
    converter_torques,
    engine_torque,
    next_gear,
    reflected_inertia,
    stall_engine_speed,
    wheel_torque,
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


def test_shift_logic():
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
