"""The co-simulation stage's wiring: CLI records, id checks, failures kept, datasets joined."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gspknn.cli import EXIT_BAD_INPUT, main
from gspknn.config import ConfigError, validate_section
from gspknn.cosim.stage import collect_dataset, cosimulate
from gspknn.dem import MicroParams
from gspknn.sampling import terrain_id

FAST = {"terrain": "rigid", "settings": {"t_max": 20.0}}


def test_cli_writes_record_trajectory_and_plot(tmp_path, capsys) -> None:
    params = validate_section("cosim", json.loads(json.dumps(FAST)))
    tid = terrain_id(7.6, 32.8, 5.0, params)
    args = [
        "cosim",
        "--c",
        "7.6",
        "--phi",
        "32.8",
        "--slope",
        "5",
        "--params",
        json.dumps(FAST),
        "--terrain-id",
        tid,
        "--out",
        str(tmp_path / "r.parquet"),
        "--trajectory",
        str(tmp_path / "t.parquet"),
        "--plot",
        str(tmp_path / "t.png"),
    ]
    assert main(args) == 0
    rec = pd.read_parquet(tmp_path / "r.parquet")
    assert rec["terrain_id"].tolist() == [tid]
    row = rec.iloc[0]
    assert row["status"] in ("ok", "timeout")
    if row["status"] == "ok":
        assert row["v_kmh"] == pytest.approx(3.6 * row["v_max"])
    traj = pd.read_parquet(tmp_path / "t.parquet")
    assert {"t", "v"} <= set(traj.columns) and traj["t"].is_monotonic_increasing
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert tid in capsys.readouterr().out


def test_cli_refuses_a_mismatched_terrain_id(tmp_path, capsys) -> None:
    args = [
        "cosim",
        "--c",
        "7.6",
        "--phi",
        "32.8",
        "--slope",
        "5",
        "--params",
        json.dumps(FAST),
        "--terrain-id",
        "t0000000000000000",
        "--out",
        str(tmp_path / "r.parquet"),
    ]
    assert main(args) == EXIT_BAD_INPUT
    assert "hash to" in capsys.readouterr().err
    assert not (tmp_path / "r.parquet").exists()


LOCK_BAD = {"powertrain": {"centre_lock_torque": -5}}


@pytest.mark.parametrize(
    "c, phi, slope, params, match",
    [
        (7.6, 32.8, 5.0, {"terrain": "rigid", "settings": {"dtt": 1}}, "unknown cosim settings"),
        (7.6, 32.8, 5.0, {"terrain": "rigid", "vehicle": {"mass": 1}}, "unknown vehicle"),
        (7.6, 32.8, 5.0, {"terrain": "rigid", "vehicle": LOCK_BAD}, "centre_lock_torque"),
        (7.6, 32.8, 5.0, {"terrain": "rigid", "settings": {"initial_speed": -2}}, "initial_speed"),
        (7.6, 32.8, 5.0, {"terrain": "bekker", "settings": {"slip_limit": 1.2}}, "slip_limit"),
        (7.6, 32.8, 5.0, {"terrain": "dem", "dem": {"lugs": -3}}, "lugs"),
        (7.6, 32.8, 5.0, {"terrain": "dem", "dem": {"warm_start_cap": 0.0}}, "warm_start_cap"),
        (-1.0, 32.8, 5.0, {"terrain": "rigid"}, "terrain out of range"),
        (7.6, 95.0, 5.0, {"terrain": "rigid"}, "terrain out of range"),
        (7.6, 32.8, float("nan"), {"terrain": "rigid"}, "--slope"),
        (7.6, 32.8, 5.0, {"terrain": "dem", "dem": {"grain": 1}}, "unknown cosim.dem"),
        (7.6, 32.8, 5.0, {"terrain": "dem", "dem": {"lead": 2.0}}, "cosim.dem: lead"),
        (7.6, 32.8, 5.0, {"terrain": "dem"}, "calibration model"),
    ],
)
def test_bad_cosim_inputs(c, phi, slope, params, match) -> None:
    with pytest.raises(ConfigError, match=match):
        cosimulate(c, phi, slope, validate_section("cosim", params))


def test_fixed_micro_parameters_are_for_dem_alone_and_not_beside_a_calibration() -> None:
    micro = MicroParams(mu=0.15, mu_r=0.3, cohesion=2.0e4)
    with pytest.raises(ConfigError, match="for dem only"):
        cosimulate(7.6, 32.8, 5.0, validate_section("cosim", {"terrain": "bekker"}), micro=micro)
    dem = validate_section("cosim", {"terrain": "dem"})
    with pytest.raises(ConfigError, match="not both"):
        cosimulate(7.6, 32.8, 5.0, dem, calibration=object(), micro=micro)


def test_fixed_micro_parameters_drive_the_dem_run_and_are_recorded() -> None:
    """A benchmark's fixed set stands in for the calibration: the run is made with it (a
    stronger soil, in cohesion, carries the resting wheel higher) and records it."""
    params = {
        "terrain": "dem",
        "dem": {"radius": 0.04, "depth": 0.32, "margin": 0.1, "device": "cpu"},
        "settings": {"t_max": 0.3, "t_min": 0.1, "steady_window": 0.1, "initial_speed": 0.0},
    }
    params = validate_section("cosim", params)
    recs = {}
    for coh in (0.0, 1.0e5):
        micro = MicroParams(mu=0.5, mu_r=0.1, cohesion=coh)
        recs[coh], _ = cosimulate(7.6, 32.8, 0.0, params, micro=micro)
        assert recs[coh]["micro_cohesion"] == coh
        assert recs[coh]["micro_mu_r"] == 0.1
        assert recs[coh]["particles"] > 0
        # the settled bed's depth, near the nominal 0.32 m (the grains settle to their own
        # packing), and the resting wheel above its floor
        assert 0.8 * 0.32 < recs[coh]["bed_depth"] < 1.3 * 0.32
        assert recs[coh]["sinkage"] < recs[coh]["bed_depth"]
    print({k: (r["status"], r["sinkage"]) for k, r in recs.items()})
    assert recs[1.0e5]["sinkage"] < recs[0.0]["sinkage"]


def _manifest(n: int) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "terrain_id": [f"t{i:016x}" for i in range(n)],
            "design": "gs_3",
            "method": "gaussian",
            "rank": np.arange(n),
            "c_kpa": np.linspace(5, 9, n),
            "phi_deg": np.linspace(20, 30, n),
            "slope_deg": np.linspace(0, 20, n),
        }
    )


def _run(tid: str, status: str, v: float) -> pd.DataFrame:
    return pd.DataFrame([{"terrain_id": tid, "c_kpa": 0.0, "status": status, "v_kmh": v}])


def test_collect_joins_in_rank_order_and_keeps_failures() -> None:
    m = _manifest(3)
    runs = [
        _run(m.terrain_id[2], "failed", np.nan),
        _run(m.terrain_id[0], "ok", 40.0),
        _run(m.terrain_id[1], "immobilised", 0.0),
    ]
    d = collect_dataset(m, runs)
    assert d["rank"].tolist() == [0, 1, 2]
    assert d["status"].tolist() == ["ok", "immobilised", "failed"]
    np.testing.assert_allclose(d["c_kpa"], m["c_kpa"])  # the manifest's, not the record's
    assert np.isnan(d["v_kmh"].iloc[2])


def test_collect_rejects_missing_and_duplicate_records() -> None:
    m = _manifest(2)
    with pytest.raises(ConfigError, match="no co-simulation record"):
        collect_dataset(m, [_run(m.terrain_id[0], "ok", 1.0)])
    with pytest.raises(ConfigError, match="more than one record"):
        collect_dataset(
            m, [_run(m.terrain_id[0], "ok", 1.0)] * 2 + [_run(m.terrain_id[1], "ok", 1.0)]
        )


def test_trajectory_plot_shows_each_axles_rim_speed() -> None:
    """With the tyre radius, the front and rear axles' rim speeds (spin x radius, km/h) are
    drawn beside the vehicle's speed: a spinning front axle and a stalled rear one part."""
    from gspknn.cosim.stage import plot_trajectory

    t = np.linspace(0.02, 4.0, 200)
    traj = pd.DataFrame(
        {"t": t, "v": 2.0 - 0.4 * t, "slip": 0.5, "sinkage": 0.1,
         "spin_FL": 10.0 + 5 * t, "spin_FR": 10.0 + 5 * t, "spin_RL": 8.0 - 2 * t,
         "spin_RR": 8.0 - 2 * t}
    )  # fmt: skip
    record = {"status": "immobilised", "v_kmh": 0.0, "terrain": "dem", "c_kpa": 6.8,
              "phi_deg": 33.9, "slope_deg": 3.0, "time_to_steady": float("nan")}  # fmt: skip
    lines = {ln.get_label(): ln for ln in plot_trajectory(traj, record, 0.5).axes[0].get_lines()}
    assert set(lines) == {"vehicle", "front rims", "rear rims", "v_max"}
    np.testing.assert_allclose(lines["front rims"].get_ydata(), 3.6 * 0.5 * (10.0 + 5 * t))
    np.testing.assert_allclose(lines["rear rims"].get_ydata(), 3.6 * 0.5 * (8.0 - 2 * t))
    np.testing.assert_allclose(lines["vehicle"].get_ydata(), 3.6 * (2.0 - 0.4 * t))
    bare = plot_trajectory(traj, record).axes[0].get_lines()  # no radius, no rims
    assert [ln.get_label() for ln in bare] == ["vehicle", "v_max"]
    assert [ln.get_label() for ln in plot_trajectory(traj, record).axes[2].get_lines()] == ["mean"]


def test_trajectory_plot_shows_each_axles_sinkage() -> None:
    """With the wheels' sinkage in the trajectory, the front and rear axles' (cm) are drawn
    beside the mean: a rear axle digging in while the front one rises out parts them."""
    from gspknn.cosim.stage import plot_trajectory

    t = np.linspace(0.02, 3.0, 150)
    front, rear = 0.22 - 0.05 * t, 0.22 + 0.03 * t
    traj = pd.DataFrame(
        {"t": t, "v": 0.5 - 0.3 * t, "slip": 0.98, "sinkage": 0.5 * (front + rear),
         "sinkage_FL": front, "sinkage_FR": front, "sinkage_RL": rear, "sinkage_RR": rear}
    )  # fmt: skip
    record = {"status": "immobilised", "v_kmh": 0.0, "terrain": "dem", "c_kpa": 9.6,
              "phi_deg": 18.2, "slope_deg": 9.4, "time_to_steady": float("nan")}  # fmt: skip
    lines = {ln.get_label(): ln for ln in plot_trajectory(traj, record).axes[2].get_lines()}
    assert set(lines) == {"mean", "front", "rear"}
    np.testing.assert_allclose(lines["front"].get_ydata(), 100.0 * front)
    np.testing.assert_allclose(lines["rear"].get_ydata(), 100.0 * rear)
    np.testing.assert_allclose(lines["mean"].get_ydata(), 50.0 * (front + rear))
