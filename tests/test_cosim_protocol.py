"""Protocol bookkeeping: settings as JSON, records, trajectory, timeout, failure, the interface."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from gspknn.cosim import (
    CosimSettings,
    RigidTerrain,
    Terrain,
    WheelGeometry,
    WheelKinematics,
    WheelWrench,
    simulate,
    simulate_vmax,
)
from gspknn.cosim.run import dem_warm_start, replay_protocol, rigid_steady_state
from gspknn.vehicle import HMMWVParams


def test_settings_round_trip_through_json():
    st = CosimSettings(dt=1e-3, t_max=30.0, steady_threshold=0.01, steady_window=3.0)
    text = json.dumps(st.to_dict())
    assert CosimSettings.from_json(text) == st
    assert CosimSettings.from_dict(None) == CosimSettings()
    with pytest.raises(TypeError):
        CosimSettings.from_dict({"time_cap": 10})


def test_timeout_records_nan_not_a_number_made_up():
    rec = simulate_vmax(0.0, 0.0, 0.0, "rigid", {"t_max": 5.0, "trajectory": True})
    assert rec.status == "timeout"
    assert math.isnan(rec.v_max) and math.isnan(rec.time_to_steady)
    assert 5.0 < rec.v_final < 19.0  # still accelerating
    dt = CosimSettings().dt
    assert rec.steps == round(5.0 / dt) and rec.sim_time == pytest.approx(5.0, abs=dt)
    tr = rec.trajectory
    cols = ["t", "v", "slip", "sinkage", "gear", "engine_rpm", "throttle", "x", "y", "step"]
    spins = ["spin_FL", "spin_FR", "spin_RL", "spin_RR"]
    sinks = ["sinkage_FL", "sinkage_FR", "sinkage_RL", "sinkage_RR"]
    assert list(tr.columns) == [*cols, "t_shift", *spins, "centre_clutch", *sinks]
    assert (tr["centre_clutch"] == 0.0).all()  # open centre differential by default
    # on dry rigid ground the driven wheels roll at the vehicle's speed plus a little slip,
    # all four alike (straight line, equal torques)
    rim = tr[["spin_FL", "spin_FR", "spin_RL", "spin_RR"]].to_numpy() * HMMWVParams().tire_radius
    late = tr["t"].to_numpy() > 2.0
    v_late = tr["v"].to_numpy()[late, None]
    assert (rim[late] > v_late).all() and (rim[late] < 1.1 * v_late).all()
    assert np.ptp(rim[late], axis=1).max() < 0.01 * v_late.max()
    assert (np.diff(tr["step"]) == round(CosimSettings().trajectory_interval / dt)).all()
    shifts = tr["t_shift"].unique()  # the 1-2 and 2-3 shifts, their times as the steps' own
    assert shifts[0] == -math.inf and len(shifts) == 3 and tr["gear"].iloc[-1] == 3
    assert tr["t"].iloc[-1] == pytest.approx(5.0, abs=0.05)
    assert tr["v"].iloc[-1] == pytest.approx(rec.v_final, rel=0.2)
    assert tr["gear"].is_monotonic_increasing  # 1 -> 2 -> 3 while accelerating on the flat
    assert tr["x"].iloc[-1] > 20.0 and tr["y"].abs().max() < 1e-6  # straight line, no drift
    d = rec.to_dict()
    assert "trajectory" not in d and d["status"] == "timeout"
    json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()})


def test_unstable_integration_is_a_failed_run():
    rec = simulate_vmax(0.0, 0.0, 0.0, "rigid", {"dt": 0.02, "t_max": 5.0})
    assert rec.status == "failed"
    assert math.isnan(rec.v_max)
    assert rec.reason


def test_unknown_terrain_is_rejected():
    with pytest.raises(ValueError, match="unknown terrain"):
        simulate_vmax(5.0, 30.0, 0.0, "sand")


class _Recording:
    """A terrain wrapper checking the co-simulation honours the interface contract."""

    def __init__(self, inner: Terrain) -> None:
        self.inner, self.geometry = inner, inner.geometry
        self.calls: list[str] = []

    def rest_height(self, load: float) -> float:
        self.calls.append("rest")
        return self.inner.rest_height(load)

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        assert wheels.position.shape == (4, 3) and wheels.rotation.shape == (4, 3, 3)
        assert np.allclose(np.einsum("nij,nkj->nik", wheels.rotation, wheels.rotation), np.eye(3))
        self.calls.append("contact")
        return self.inner.contact(wheels)

    def step(self, dt: float) -> None:
        self.calls.append("step")
        self.inner.step(dt)


def test_any_terrain_object_plugs_in():
    p = HMMWVParams()
    terr = _Recording(RigidTerrain(WheelGeometry(p.tire_radius, p.tire_width)))
    assert isinstance(terr, Terrain)
    rec = simulate(4.0, terr, p, CosimSettings(t_max=1.0), terrain_kind="recording")
    assert terr.calls[:4] == ["rest"] * 4
    body = terr.calls[4:]
    assert body == ["contact", "step"] * rec.steps  # one exchange per step, contact first
    assert rec.terrain == "recording" and rec.status == "timeout"


@pytest.mark.parametrize(("c", "phi", "slope"), [(7.6, 32.8, 12.0), (15.0, 40.0, 25.0)])
def test_warm_start_continues_a_steady_state(c, phi, slope):
    """A run started in the final state (speed, gear, lock-up, engine speed) of a launch from
    rest reaches the same v_max (within the steady test's creep) in a fraction of the time."""
    cold = simulate_vmax(c, phi, slope, "bekker")
    assert cold.status == "ok" and cold.initial_speed == 0.0
    warm = simulate_vmax(
        c,
        phi,
        slope,
        "bekker",
        {
            "initial_speed": cold.v_max,
            "initial_gear": cold.gear,
            "initial_locked": cold.locked,
            "initial_engine_rpm": cold.engine_rpm,
        },
    )
    assert warm.status == "ok" and warm.initial_speed == cold.v_max
    assert warm.v_max == pytest.approx(cold.v_max, rel=0.01)
    assert warm.gear == cold.gear
    assert warm.sim_time < 0.5 * cold.sim_time and warm.sim_time < 5.0


def test_warm_start_from_below_and_above_converges():
    """Started 15 % slower or faster in the same gear, the vehicle speeds up or slows down to
    the same steady state on Bekker-Wong soil (up to the steady test's tolerance)."""
    cold = simulate_vmax(7.6, 32.8, 12.0, "bekker")
    for f in (0.85, 1.15):
        rec = simulate_vmax(
            7.6, 32.8, 12.0, "bekker", {"initial_speed": f * cold.v_max, "initial_gear": cold.gear}
        )
        assert rec.status == "ok"
        assert rec.v_max == pytest.approx(cold.v_max, rel=0.03)


def test_dem_warm_start_caps_the_bekker_wong_state():
    """A DEM run continues a Bekker-Wong steady state slower than the cap as it is, starts a
    faster one at the cap in the shift logic's gear (to accelerate from below), and starts
    from rest after a Bekker-Wong run without a steady speed."""
    slow = simulate_vmax(15.0, 40.0, 25.0, "bekker")
    fast = simulate_vmax(15.0, 40.0, 0.0, "bekker")
    assert slow.status == fast.status == "ok" and 0.0 < slow.v_max < 4.0 < fast.v_max
    kept = dem_warm_start(slow, cap=4.0)
    assert kept == {
        "initial_speed": slow.v_max,
        "initial_gear": slow.gear,
        "initial_locked": slow.locked,
        "initial_engine_rpm": slow.engine_rpm,
    }
    capped = dem_warm_start(fast, cap=4.0)
    assert capped["initial_speed"] == 4.0 and capped["initial_gear"] == 0
    assert capped["initial_locked"] is None and capped["initial_engine_rpm"] == 0.0
    assert dem_warm_start(fast, cap=None)["initial_speed"] == fast.v_max
    stuck = dataclasses.replace(fast, status="immobilised", v_max=0.0)
    assert dem_warm_start(stuck, cap=4.0) == {}
    # the capped state is one a run can start from, and it speeds up from there
    rec = simulate_vmax(15.0, 40.0, 0.0, "bekker", {**capped, "t_max": 3.0})
    assert rec.initial_speed == 4.0 and rec.v_final > 4.0


def test_warm_start_rejects_a_bad_state():
    with pytest.raises(ValueError, match="initial_speed"):
        simulate_vmax(0.0, 0.0, 0.0, "rigid", {"initial_speed": -1.0})
    with pytest.raises(ValueError, match="gear"):
        simulate_vmax(0.0, 0.0, 0.0, "rigid", {"initial_speed": 5.0, "initial_gear": 7})


def test_traction_control_keeps_the_steady_state_and_caps_spin():
    # uphill at 15 deg on Bekker-Wong soil the steady slip is about 6 %: a 15 % limit shapes
    # only the launch, while a limit below the steady slip costs speed, the more the lower
    free = simulate_vmax(7.6, 32.8, 15.0, "bekker")
    loose = simulate_vmax(7.6, 32.8, 15.0, "bekker", {"slip_limit": 0.15})
    tight = simulate_vmax(7.6, 32.8, 15.0, "bekker", {"slip_limit": 0.05})
    tighter = simulate_vmax(7.6, 32.8, 15.0, "bekker", {"slip_limit": 0.03})
    assert {r.status for r in (free, loose, tight, tighter)} == {"ok"}
    assert loose.v_max == pytest.approx(free.v_max, rel=5e-3)
    assert tighter.v_max < tight.v_max < free.v_max
    with pytest.raises(ValueError, match="slip_limit"):
        simulate_vmax(7.6, 32.8, 15.0, "bekker", {"slip_limit": 1.5})


def test_trajectory_keeps_each_wheels_sinkage():
    """On Bekker-Wong soil the trajectory's per-wheel sinkage averages to its ``sinkage``
    column, the two wheels of an axle sink alike on the straight run, and while the vehicle
    accelerates the load it transfers to the rear axle sinks the rear wheels deeper."""
    rec = simulate_vmax(7.6, 32.8, 0.0, "bekker", {"t_max": 2.0, "trajectory": True})
    tr = rec.trajectory
    sinks = ["sinkage_FL", "sinkage_FR", "sinkage_RL", "sinkage_RR"]
    assert np.allclose(tr[sinks].mean(axis=1), tr["sinkage"], rtol=1e-12, atol=0.0)
    assert (tr["sinkage"] > 0.01).all()
    assert np.allclose(tr["sinkage_FL"], tr["sinkage_FR"]) and np.allclose(
        tr["sinkage_RL"], tr["sinkage_RR"]
    )
    late = tr["t"] > 1.0  # past the launch: accelerating at full throttle
    assert (tr.loc[late, "v"].diff().dropna() > 0).all()
    assert (tr.loc[late, "sinkage_RL"] > tr.loc[late, "sinkage_FL"] + 0.005).all()


@pytest.fixture(scope="module")
def slope_runs() -> tuple:
    """The HMMWV on a 20 deg rigid slope (steady in about 12 s): the protocol's run, and the
    same run left going to 16 s with its tests put off (t_min = t_max), both recording the
    trajectory at the sampling interval."""
    rec = {"trajectory": True, "trajectory_interval": CosimSettings().sample_interval}
    run = simulate_vmax(0.0, 0.0, 20.0, "rigid", rec)
    full = simulate_vmax(0.0, 0.0, 20.0, "rigid", {**rec, "t_min": 16.0, "t_max": 16.0})
    return run, full


def test_replay_of_the_protocol_ends_where_the_run_did(slope_runs):
    run, full = slope_runs
    assert run.status == "ok" and full.sim_time > run.sim_time + 3.0
    st = CosimSettings()
    for traj in (run.trajectory, full.trajectory):  # its own, and one that ran on past it
        got = replay_protocol(traj, st)
        assert got["status"] == "ok" and got["reason"] == run.reason
        assert got["time_to_steady"] == run.time_to_steady
        assert got["sim_time"] == pytest.approx(run.sim_time, abs=1e-9)
        assert got["v_max"] == run.v_max and got["mean_slip"] == run.mean_slip
        assert got["accel_final"] == pytest.approx(run.accel_final, abs=1e-12)
    # the steady window's own slope: under the bound, rising to the limit from below
    assert 0.0 < run.accel_final < st.steady_threshold
    half = full.trajectory.iloc[: len(full.trajectory) // 2]
    cut = replay_protocol(half, st)
    assert cut["status"] == "timeout" and math.isnan(cut["v_max"])  # 8 s: still accelerating
    assert cut["accel_final"] > 5 * st.steady_threshold
    assert cut["sim_time"] == pytest.approx(half["t"].iloc[-1])  # as long as it was recorded


def test_tighter_steady_bound_costs_time_and_nears_the_force_balance(slope_runs):
    """Over one trajectory, a smaller |dv/dt| bound can only end the run later, and on a speed
    rising to its limit it reads a speed nearer the quasi-static steady state."""
    _, full = slope_runs
    exact = rigid_steady_state(20.0).speed
    ends, errs = [], []
    for bound in (0.08, 0.04, 0.02, 0.01):
        got = replay_protocol(full.trajectory, CosimSettings(steady_threshold=bound))
        assert got["status"] == "ok", (bound, got["reason"])
        ends.append(got["sim_time"])
        errs.append(abs(got["v_max"] - exact) / exact)
    assert np.all(np.diff(ends) > 0) and np.all(np.diff(errs) < 0)
    assert errs[-1] < 0.005 < errs[0]  # 0.3 % and 2.3 % below it


def test_replay_rejects_a_trajectory_it_cannot_rerun(slope_runs):
    run, _ = slope_runs
    coarse = run.trajectory.iloc[::2]
    with pytest.raises(ValueError, match="trajectory_interval = sample_interval"):
        replay_protocol(coarse, CosimSettings())
    with pytest.raises(ValueError, match="t_shift"):
        replay_protocol(run.trajectory.drop(columns="t_shift"), CosimSettings())
