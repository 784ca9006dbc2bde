"""v_max on the Bekker-Wong terrain: falls with slope, rises with cohesion and friction angle,
spreads from immobilised to tens of km/h; the gearbox leaves 1st gear on soft soil."""

from __future__ import annotations

import math

import pytest

from gspknn.cosim import BekkerSoil, simulate_vmax, static_sinkage
from gspknn.vehicle import G0, RPM, HMMWVParams

C_KPA = (4.0, 16.0)
PHI = (35.0, 45.0)
SLOPE = 10.0
SLOPES = (0.0, 10.0, 20.0, 30.0)  # at the firm corner (16 kPa, 45 deg)


@pytest.fixture(scope="module")
def grid():
    runs = {(c, phi, SLOPE): simulate_vmax(c, phi, SLOPE, "bekker") for c in C_KPA for phi in PHI}
    for s in SLOPES:
        runs.setdefault((16.0, 45.0, s), simulate_vmax(16.0, 45.0, s, "bekker"))
    return runs


def test_all_grid_runs_reach_steady_state(grid):
    p = HMMWVParams()
    for (c, phi, s), rec in grid.items():
        assert rec.status == "ok", ((c, phi, s), rec.reason)
        assert math.isfinite(rec.v_max) and rec.v_max > 0
        # rolling sinkage: the static Reece/Bekker sinkage of the mean wheel load, deepened a
        # little by slip (the shifted stress peak and the shear's vertical share)
        load = p.total_mass * G0 * math.cos(math.radians(s)) / 4
        z0 = static_sinkage(load, p.tire_radius, p.tire_width, BekkerSoil.from_c_phi(c, phi))
        assert 0.9 < rec.sinkage / z0 < 1.4, ((c, phi, s), rec.sinkage, z0)


def test_vmax_rises_with_cohesion_and_friction(grid):
    for phi in PHI:
        assert grid[(C_KPA[1], phi, SLOPE)].v_max > grid[(C_KPA[0], phi, SLOPE)].v_max
    for c in C_KPA:
        assert grid[(c, PHI[1], SLOPE)].v_max > grid[(c, PHI[0], SLOPE)].v_max
    # stronger soil of the class: Reece's law sinks it less (phi: about the same sinkage)
    for phi in PHI:
        assert grid[(C_KPA[1], phi, SLOPE)].sinkage < 0.6 * grid[(C_KPA[0], phi, SLOPE)].sinkage


def test_vmax_falls_with_slope_from_tens_of_km_h(grid):
    v = [grid[(16.0, 45.0, s)].v_max for s in SLOPES]
    assert all(a > b for a, b in zip(v, v[1:], strict=False)), v
    assert 3.6 * v[0] > 40.0  # firm flat soil: tens of km/h, in top gear
    assert grid[(16.0, 45.0, 0.0)].gear == 3


def test_soft_soil_no_longer_stuck_in_first_gear(grid):
    """The 1st-gear engine-speed cap (2700 rpm x 0.2 x 0.2 x r = 5.3 m/s) no longer bounds v_max:
    on a 10 deg slope every grid soil runs in 2nd gear, well above it."""
    p = HMMWVParams()
    pp = p.powertrain
    cap = pp.torque_map[-1][0] * RPM * pp.gear_ratios[0] * pp.bevel_ratio * p.tire_radius
    for c in C_KPA:
        for phi in PHI:
            rec = grid[(c, phi, SLOPE)]
            assert rec.gear >= 2 and rec.v_max > 1.2 * cap, ((c, phi), rec.v_max, rec.gear)


def test_weak_soil_on_steep_slope_is_immobilised():
    rec = simulate_vmax(4.0, 15.0, 20.0, "bekker")
    assert rec.status == "immobilised"
    assert rec.v_max == 0.0
    assert rec.reason.startswith(("slip -> 1", "speed -> 0"))
    assert rec.v_final < 0.1  # what it actually did: no speed gained (it slid back)


def test_a_slow_creep_is_steady_under_the_absolute_bound_alone():
    """Up 12 deg on a weak soil (8.1 kPa, 22.7 deg) the open-driveline vehicle's front axle
    spins while it creeps, gaining about 0.02 m/s^2 for tens of seconds: the absolute bound
    alone reads that as steady at 0.3 m/s. Bounding dv/dt by 1 % of the speed per second as well
    (``steady_relative``) lets no such reading through, and leaves a steady run of a gentle
    slope as it was (the absolute bound binds there)."""
    creep = (8.085203, 22.658733, 12.055337)
    rec = simulate_vmax(*creep, "bekker", {"t_max": 20.0})
    assert rec.status == "ok" and rec.v_final < 0.5
    assert rec.accel_final / rec.v_final > 0.05  # 6 % of its speed a second: not steady
    rel = simulate_vmax(*creep, "bekker", {"t_max": 20.0, "steady_relative": 0.01})
    assert rel.status == "timeout" and rel.v_final > 1.4 * rec.v_final  # gained 58 % in 13 s
    assert rel.accel_final > 0.0  # and still gaining
    gentle = [
        simulate_vmax(6.73, 29.74, 1.4, "bekker", {"steady_relative": r}) for r in (None, 0.01)
    ]
    assert gentle[0].status == gentle[1].status == "ok"
    assert gentle[1].v_max == gentle[0].v_max and gentle[0].accel_final / gentle[0].v_max < 0.002
    with pytest.raises(ValueError, match="steady_relative"):
        simulate_vmax(*creep, "bekker", {"steady_relative": 0.0})
