"""Sensitivity of v_max to the protocol's steady test (issue 4): the steady window and the
|dv/dt| bound, replayed over recorded trajectories, with what each costs in simulated seconds.

A slow deceleration is where v_max depends on the test: the run ends at the first window whose
least-squares |dv/dt| falls under the bound, and a vehicle still slowing down by less is read
at that speed. ``gspknn.cosim.run.replay_protocol`` reruns the test over a trajectory that was
left running past it, so that every (window, bound) pair is read off the same runs:

    python benchmarks/bench_convergence.py ... --settings '{"t_max": 12}' --full-length \\
        --trajectories results/steady
    python benchmarks/bench_steady.py results/steady --windows 1 2 3 --bounds 0.04 0.02 0.01

Prints, per run, v_max (km/h) and the simulated time the run would take under each pair
(``timeout``: no steady state within the trajectory, ``imm``: immobilised), then per pair the
share of runs it ends, the median and longest simulated time, and, where the trajectories hold
both fidelities of a terrain (``{terrain_id}_default.csv`` and ``_hifi.csv``), the convergence
figures of ``bench_convergence.py`` (mean |dv| / v and class agreement) under that test.
Everything but the window and the bound (and ``--relative``, the bound relative to the speed)
is the config's ``cosim.settings``. CPU seconds only.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402
from bench_convergence import paired  # noqa: E402

from gspknn.config import validate_config  # noqa: E402
from gspknn.cosim.run import CosimSettings, _slope_fit, replay_protocol  # noqa: E402

MS_TO_KMH = 3.6


def replay_grid(
    runs: dict[tuple[str, str], pd.DataFrame],
    base: dict,
    windows: list[float],
    bounds: list[float],
) -> pd.DataFrame:
    """One row per run and (window, bound): the replayed record's status, v (km/h) and the
    simulated time it ends at."""
    rows = []
    for (terrain_id, leg), traj in runs.items():
        for w in windows:
            for b in bounds:
                st = CosimSettings.from_dict({**base, "steady_window": w, "steady_threshold": b})
                got = replay_protocol(traj, st)
                rows.append(
                    {
                        "terrain_id": terrain_id,
                        "leg": leg,
                        "window": w,
                        "bound": b,
                        "status": got["status"],
                        "v_kmh": MS_TO_KMH * got["v_max"],
                        "sim_time": got["sim_time"],
                        "t_end": float(traj["t"].iloc[-1]),
                    }
                )
    return pd.DataFrame(rows)


def _tail(traj: pd.DataFrame, seconds: float) -> tuple[float, float]:
    """Mean speed (km/h) and least-squares dv/dt (m/s^2) over a trajectory's last seconds:
    where the run stood at its end, whatever any test says."""
    w = traj[traj["t"] > traj["t"].iloc[-1] - seconds]
    t, v = w["t"].to_numpy(dtype=float), w["v"].to_numpy(dtype=float)
    slope = _slope_fit(t, v) if len(w) > 1 else float("nan")  # the steady test's own fit
    return MS_TO_KMH * float(v.mean()), slope


def _cell(row: pd.Series) -> str:
    if row["status"] == "ok":
        return f"{row['v_kmh']:5.2f} @{row['sim_time']:4.1f}"
    return {"immobilised": f"  imm @{row['sim_time']:4.1f}"}.get(row["status"], "   timeout ")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("dir", type=Path, help="trajectories {terrain_id}_{leg}.csv")
    p.add_argument("--windows", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0])
    p.add_argument("--bounds", type=float, nargs="+", default=[0.04, 0.02, 0.01, 0.005])
    p.add_argument(
        "--relative",
        type=float,
        default=None,
        help="steady_relative (1/s) for every replay: |dv/dt| also under this fraction of the"
        " window's mean speed (default: the config's)",
    )
    p.add_argument("--config", type=Path, default=Path("config/config.yaml"))
    p.add_argument("--out", type=Path, default=None, help="CSV of the replayed grid")
    args = p.parse_args(argv)

    cfg = validate_config(yaml.safe_load(args.config.read_text()))
    base = dict(cfg["cosim"].get("settings", {}))
    if args.relative is not None:
        base["steady_relative"] = args.relative
    runs = {}
    for f in sorted(args.dir.glob("*.csv")):
        terrain_id, _, leg = f.stem.rpartition("_")
        if not terrain_id or leg not in ("default", "hifi"):
            p.error(f"{f}: expected a name {{terrain_id}}_default.csv or _hifi.csv")
        runs[terrain_id, leg] = pd.read_csv(f)
    if not runs:
        p.error(f"{args.dir}: no trajectories (*.csv)")
    try:
        grid = replay_grid(runs, base, args.windows, args.bounds)
    except ValueError as exc:
        p.error(str(exc))
    if args.out:
        grid.to_csv(args.out, index=False, float_format="%.6g")
    pairs = [(w, b) for w in args.windows for b in args.bounds]
    print(f"{len(runs)} runs from {args.dir}; v_max km/h @ simulated s, per window s / bound m/s^2")
    print("  (last 2 s: the trajectory's mean speed over its last 2 s, km/h, and its dv/dt, m/s^2)")
    head = "".join(f" {f'{w:g}/{b:g}':>11}" for w, b in pairs)
    print(f"  {'terrain':24} {'leg':7} {'end s':>5} {'last 2 s':>14} |{head}")
    for (terrain_id, leg), g in grid.groupby(["terrain_id", "leg"], sort=False):
        v_end, a_end = _tail(runs[terrain_id, leg], 2.0)
        cells = "".join(f" {_cell(r):>11}" for _, r in g.iterrows())
        tail = f"{v_end:6.2f} {a_end:+.3f}"
        print(f"  {terrain_id:24} {leg:7} {g['t_end'].iloc[0]:5.1f} {tail:>14} |{cells}")
    print("\n  window bound | ended  median_s  max_s | pairs  mean|dv|/v  class_agreement")
    for (w, b), g in grid.groupby(["window", "bound"], sort=False):
        ended = g["status"] != "timeout"
        times = g.loc[ended, "sim_time"]
        f = paired(g, cfg["evaluation"])
        conv = (
            f"{f['positive']:5d}  {f['mean_rel']:10.3f}  {f['agreement']:15.3f}"
            if f is not None
            else "    -           -                -"
        )
        med = np.median(times) if len(times) else float("nan")
        mx = times.max() if len(times) else float("nan")
        print(f"  {w:6g} {b:5g} | {ended.mean():5.2f} {med:9.1f} {mx:6.1f} | {conv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
