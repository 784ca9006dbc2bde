"""v_max protocol on the rigid plane against the analytic steady state of the same vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gspknn.cosim import rigid_gradeability, rigid_steady_state, simulate_vmax
from gspknn.cosim.run import TractionLimitError
from gspknn.vehicle import RPM, HMMWVParams

SLOPES = (0.0, 5.0, 10.0, 20.0, 31.0)  # 31 deg = the published 60 % gradeability


@pytest.fixture(scope="module")
def runs():
    return {s: simulate_vmax(0.0, 0.0, s, "rigid") for s in SLOPES}


def test_flat_top_speed_matches_force_balance(runs):
    rec = runs[0.0]
    ss = rigid_steady_state(0.0)
    assert rec.status == "ok", rec.reason
    assert rec.gear == ss.gear == 3
    assert ss.locked and ss.engine_rpm == pytest.approx(ss.turbine_rpm)  # lock-up engaged
    assert rec.v_max == pytest.approx(ss.speed, rel=0.02)
    assert rec.mean_slip == pytest.approx(sum(ss.slip) / 4, rel=0.5, abs=2e-4)
    assert 0 < rec.time_to_steady < rec.sim_time <= 60.0


def test_flat_top_speed_against_published():
    """The Chrono powertrain caps the top speed below the published 105-112 km/h: the engine
    torque fades to zero before 2700 rpm and 3rd gear x bevel is 0.16, so even with no
    converter slip and no resistance v < 2700 rpm x 0.16 x r = 76 km/h. The lock-up removes
    the converter's ~1 % slip at top speed (about 71 km/h either way)."""
    p = HMMWVParams()
    bound = 2700 * RPM * 0.8 * 0.2 * p.tire_radius
    ss = rigid_steady_state(0.0, p)
    assert ss.speed < bound  # 76 km/h, so the published 105-112 km/h is out of reach
    assert ss.engine_rpm == pytest.approx(2586, abs=10)  # in the fade, just under 2700 rpm
    open_tc = rigid_steady_state(0.0, HMMWVParams.from_dict({"powertrain": {"lockup_ratio": None}}))
    assert not open_tc.locked and open_tc.turbine_rpm < open_tc.engine_rpm
    assert 1.0 < ss.speed / open_tc.speed < 1.02
    # a drag-free, lossless check of the balance: less drag -> faster, bounded by the fade
    fast = rigid_steady_state(0.0, HMMWVParams.from_dict({"drag_coefficient": 0.3}))
    assert ss.speed < fast.speed < bound


def test_speed_falls_monotonically_with_slope(runs):
    v = [runs[s].v_max for s in SLOPES]
    assert all(runs[s].status == "ok" for s in SLOPES), [runs[s].reason for s in SLOPES]
    assert all(a > b for a, b in zip(v, v[1:], strict=False)), v
    for s in SLOPES:  # and each steady speed is the analytic one of its settled gear
        ss = rigid_steady_state(s)
        assert runs[s].gear == ss.gear
        assert runs[s].v_max == pytest.approx(ss.speed, rel=0.02)


def test_schedule_beats_chronos_turbine_rule_on_grades():
    """Chrono's 2500 rpm turbine rule leaves the vehicle in 1st gear (4.7 m/s) on a 10 deg grade
    and in 2nd on 5 deg; the traction schedule reaches 3rd with about 2.7 times the speed."""
    chrono = HMMWVParams.from_dict({"powertrain": {"shift_strategy": "chrono"}})
    old, new = rigid_steady_state(10.0, chrono), rigid_steady_state(10.0)
    assert (old.gear, new.gear) == (1, 3)
    assert new.speed > 2.5 * old.speed
    assert rigid_steady_state(5.0, chrono).gear == 2 and rigid_steady_state(5.0).gear == 3


def test_gradeability_against_published_60_percent(runs):
    """The vehicle climbs the published 60 % (31 deg) grade; its limit is the friction of the
    lightly loaded front wheels (open differentials): about 34.5 deg (69 %)."""
    limit = rigid_gradeability()
    assert 31.0 < limit < math.degrees(math.atan(0.9))
    assert runs[31.0].v_max > 0
    above = simulate_vmax(0.0, 0.0, limit + 2.0, "rigid")
    assert above.status == "immobilised"
    assert above.v_max == 0.0
    assert "speed -> 0" in above.reason or "slip -> 1" in above.reason
    with pytest.raises(TractionLimitError):
        rigid_steady_state(limit + 2.0)


def _split_mu_run(lock: float | None, slope: float, t_max: float, uniform: bool = False):
    """The vehicle up ``slope`` with its front wheels on ice (mu 0.1) and its rear on dry
    ground (mu 0.9), or on dry ground throughout (``uniform``)."""
    from gspknn.cosim.run import CosimSettings, simulate
    from gspknn.cosim.terrains import RigidParams, RigidTerrain, WheelGeometry
    from gspknn.vehicle import PowertrainParams

    p = HMMWVParams(powertrain=PowertrainParams(centre_lock_torque=lock))
    mu = 0.9 if uniform else np.array([0.1, 0.1, 0.9, 0.9])
    terrain = RigidTerrain(WheelGeometry(p.tire_radius, p.tire_width), RigidParams(friction=mu))
    return simulate(slope, terrain, p, CosimSettings(t_max=t_max, trajectory=True)).trajectory


def test_centre_lock_carries_the_gripping_axle_where_the_open_one_spins():
    """Split friction up an 8 deg grade. Open (Chrono's default), both axles get the torque the
    front wheels on ice can react, mu N_f r: the front axle spins up while the vehicle crawls.
    Locked, the rear axle takes the rest and both turn at one speed; Chrono's 100 N m clutch
    slips at its limit and lands in between. On even grip the lock changes nothing."""
    at = {}
    for lock in (None, 100.0, math.inf):
        tr = _split_mu_run(lock, 8.0, 6.0)
        late = tr["t"] > 3.0
        at[lock] = tr.iloc[-1]
        front, rear = tr.loc[late, "spin_FL"], tr.loc[late, "spin_RL"]
        if lock is None:
            assert (front > 3.0 * rear).all() and (tr["centre_clutch"] == 0.0).all()
        elif lock == 100.0:
            assert (front > rear).all() and (tr.loc[late, "centre_clutch"] == -100.0).all()
        else:
            assert np.allclose(front, rear, rtol=1e-9)
            assert (tr.loc[late, "centre_clutch"] < -100.0).all()  # more than Chrono's limit
    v = {k: r["v"] for k, r in at.items()}
    assert v[None] < 2.5 and v[100.0] > 1.5 * v[None] and v[math.inf] > 1.5 * v[100.0]
    # the config's finite rigid lock (JSON has no infinity) is the same run, to the bit
    finite = _split_mu_run(1.0e9, 8.0, 6.0).iloc[-1]
    assert (
        finite["v"] == at[math.inf]["v"]
        and finite["centre_clutch"] == at[math.inf]["centre_clutch"]
    )
    even = [_split_mu_run(lock, 0.0, 4.0, uniform=True)["v"].iloc[-1] for lock in (None, math.inf)]
    assert even[1] == pytest.approx(even[0], rel=1e-3)
