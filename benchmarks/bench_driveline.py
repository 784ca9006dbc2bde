"""The driveline's share of a mobility map: v_max with the centre differential open (Chrono's
default) and locked, over the same terrains.

Runs every terrain of a sample twice through the workflow's co-simulation stage
(``gspknn.cosim.stage.cosimulate``, the config's ``cosim`` section with ``--terrain``), once
with ``cosim.vehicle.powertrain.centre_lock_torque`` null and once at ``--lock`` N m (``inf``:
a rigid lock; 100: Chrono's HMMWV clutch), and prints the status counts, the change of v_max
where both move, the terrains whose status changes, and the share that keeps its speed class
(the config's ``evaluation.p_classes`` equal-width bins). With ``--bound B`` the ok runs are
rerun with the steady test's bound at B m/s^2 (t_max ``--bound-t-max``), which shows the
readings that were slow accelerations under the config's bound.

    python benchmarks/bench_driveline.py --terrains results/samples/val_20.parquet \\
        results/samples/gs_660.parquet:40 --jobs 2 --bound 0.005 --out driveline.csv

A terrain file given as PATH:N contributes N rows drawn at random (``--seed``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402

from gspknn.config import validate_config  # noqa: E402
from gspknn.cosim.stage import cosimulate  # noqa: E402
from gspknn.evaluation.metrics import class_edges, speed_classes  # noqa: E402

COLS = ["terrain_id", "c_kpa", "phi_deg", "slope_deg"]


def _terrains(specs: list[str], seed: int) -> pd.DataFrame:
    parts = []
    for spec in specs:
        path, _, n = spec.partition(":")
        read = pd.read_csv if path.endswith(".csv") else pd.read_parquet
        df = read(path)[COLS]
        parts.append(df.sample(int(n), random_state=seed) if n else df)
    return pd.concat(parts).drop_duplicates("terrain_id").reset_index(drop=True)


def _cosim(cosim: dict, terrain: dict, lock: float | None, settings: dict | None = None) -> dict:
    vehicle = dict(cosim.get("vehicle", {}))
    vehicle["powertrain"] = {**vehicle.get("powertrain", {}), "centre_lock_torque": lock}
    params = {**cosim, "vehicle": vehicle}
    if settings:
        params["settings"] = {**cosim.get("settings", {}), **settings}
    t0 = time.perf_counter()
    rec, _ = cosimulate(terrain["c_kpa"], terrain["phi_deg"], terrain["slope_deg"], params)
    keep = ("v_kmh", "status", "mean_slip", "sim_time")
    return {**terrain, "lock": lock, **{k: rec[k] for k in keep},
            "wall_s": time.perf_counter() - t0}  # fmt: skip


def _task(args: tuple) -> dict:
    return _cosim(*args)


def summary(runs: pd.DataFrame, ev: dict) -> str:
    """Status counts by driveline, the change where both move, and the class agreement."""
    runs = runs.assign(drive=np.where(runs["lock"].isna(), "open", "locked"))
    v = runs.pivot(index="terrain_id", columns="drive", values="v_kmh")
    st = runs.pivot(index="terrain_id", columns="drive", values="status")
    lines = []
    for drive in ("open", "locked"):
        counts = st[drive].value_counts().to_dict()
        lines.append(f"{drive:6}: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())))
    ok = (st["open"] == "ok") & (st["locked"] == "ok")
    rel = (v["locked"] - v["open"])[ok] / v["open"][ok]
    if ok.any():
        lines.append(
            f"both ok on {int(ok.sum())}: locked/open - 1 median {rel.median():.4f},"
            f" min {rel.min():.4f}, max {rel.max():.4f}"
        )
    lines.append(f"status changed on {int((st['open'] != st['locked']).sum())} of {len(st)}")
    both = v.dropna()
    if len(both):
        edges = class_edges(*ev["speed_range_kmh"], ev["p_classes"])
        same = speed_classes(both["open"], edges) == speed_classes(both["locked"], edges)
        lines.append(
            f"{ev['p_classes']}-class agreement {np.mean(same):.3f} over the {len(both)} terrains"
            " with a speed both ways"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--terrains", nargs="+", default=["results/samples/val_20.parquet"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", type=Path, default=Path("config/config.yaml"))
    p.add_argument("--terrain", default="bekker", choices=("rigid", "bekker"))
    p.add_argument("--lock", type=float, default=math.inf, help="clutch limit, N m (inf: rigid)")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--bound", type=float, default=None, help="rerun the ok runs at this bound")
    p.add_argument("--bound-t-max", type=float, default=120.0)
    p.add_argument("--out", type=Path, default=None, help="CSV of the runs")
    args = p.parse_args(argv)
    if not args.lock >= 0.0:
        p.error(f"--lock must be a torque >= 0 N m, got {args.lock}")
    cfg = validate_config(yaml.safe_load(args.config.read_text()))
    cosim = {**cfg["cosim"], "terrain": args.terrain}
    terrains = _terrains(args.terrains, args.seed).to_dict("records")
    tasks = [(cosim, t, lock) for t in terrains for lock in (None, args.lock)]
    print(f"{len(terrains)} terrains on {args.terrain}, open and locked at {args.lock} N m")
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = pd.DataFrame(list(pool.map(_task, tasks)))
    print(summary(runs, cfg["evaluation"]))
    print(f"wall s a run (median): {runs['wall_s'].median():.2f}")
    if args.bound is not None:
        again = {"steady_threshold": args.bound, "t_max": args.bound_t_max}
        ok = runs[runs["status"] == "ok"]
        redo = [(cosim, {c: r[c] for c in COLS}, None if pd.isna(r["lock"]) else r["lock"], again)
                for _, r in ok.iterrows()]  # fmt: skip
        with ProcessPoolExecutor(args.jobs) as pool:
            tight = pd.DataFrame(list(pool.map(_task, redo)))
        runs = runs.merge(
            tight[["terrain_id", "lock", "v_kmh", "status"]],
            on=["terrain_id", "lock"],
            how="left",
            suffixes=("", "_tight"),
        )
        moved = (runs["v_kmh_tight"] - runs["v_kmh"]) / runs["v_kmh"]
        lost = runs[(runs["status"] == "ok") & (runs["status_tight"] != "ok")]
        print(
            f"at the bound {args.bound} m/s^2: {len(tight)} ok runs rerun; v_max moved by"
            f" {moved.min():.4f} to {moved.max():.4f} (median {moved.median():.4f}) where still"
            f" ok; {len(lost)} no longer ok (slow accelerations read as steady):"
        )
        for _, r in lost.iterrows():
            drive = "open" if pd.isna(r["lock"]) else "locked"
            print(
                f"  {r['terrain_id']} {drive}: {r['v_kmh']:.2f} km/h at the config's bound,"
                f" {r['status_tight']} at {args.bound}"
            )
    if args.out is not None:
        runs.to_csv(args.out, index=False, float_format="%.6g")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
