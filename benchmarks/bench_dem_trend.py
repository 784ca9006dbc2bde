"""Trend of the DEM mobility oracle on a small grid (issue 4): v_max against slope, and against
(c, phi) through the calibration's micro-parameters, with the wall time of each run.

Each terrain of the grid (slopes x soils) is one co-simulation through the workflow's own entry
point (``gspknn.cosim.stage.cosimulate``) with ``terrain: dem``; the runs go to a process pool.
The protocol is the workflow's default DEM protocol (default fidelity; the Bekker-Wong warm
start, capped at ``warm_start_cap``) with a shortened steady test, and the ``--dem`` and
``--settings`` overrides, e.g. a launch from rest with traction control on coarse grains:

    python benchmarks/bench_dem_trend.py --model results/calibration/svm.joblib \\
        --slopes 0 8 --soils 6:28 14:42 --jobs 2 --out results/dem_trend.csv
    python benchmarks/bench_dem_trend.py --model quick/results/calibration/svm.joblib \\
        --dem '{"radius": 0.04, "depth": 0.32, "warm_start": false}' \\
        --settings '{"t_max": 10, "t_min": 4, "steady_window": 2, "slip_limit": 0.3}'

Prints one row per terrain and whether v falls with slope (each soil) and rises from the
weaker soil to the stronger (each slope). The calibration's grains should be the run's: with
another ``radius`` the micro-parameters are used as they are (a trend, not a calibrated soil),
or, with ``--similar-from R0``, scaled from the calibration's grains of radius R0 to the run's
(``gspknn.calibration.similar_calibration``): the same soil in finer
grains, to within the size effect that ``bench_shear.py --radius R --similar`` measures.

    python benchmarks/bench_dem_trend.py --model results/calibration/svm.joblib --device cuda:0 \
        --soils 14:42 --slopes 0 4 --dem '{"radius": 0.015}' --similar-from 0.02
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402

DEM: dict = {}
SETTINGS = {"t_max": 6.0, "t_min": 3.0, "steady_window": 1.5}


def _one(args: tuple) -> dict:
    c, phi, slope, params, model, similar_from = args
    from gspknn.calibration import load_calibration, similar_calibration
    from gspknn.cosim.dem_terrain import DemTerrainSettings
    from gspknn.cosim.stage import cosimulate

    cal = load_calibration(model)
    if similar_from is not None:
        radius = DemTerrainSettings.from_dict(params["dem"]).radius
        cal = similar_calibration(cal, similar_from, radius)

    t0 = time.perf_counter()
    rec, _ = cosimulate(c, phi, slope, params, calibration=cal)
    keep = ("status", "v_max", "v_kmh", "mean_slip", "sinkage", "sim_time", "wall_time", "micro_kn")
    out = {"c_kpa": c, "phi_deg": phi, "slope_deg": slope}
    out.update({k: rec.get(k) for k in keep})
    out["reason"] = rec.get("reason", "")
    out["particles"] = rec.get("particles")
    out["job_wall_s"] = time.perf_counter() - t0
    return out


def _soil(text: str) -> tuple[float, float]:
    c, phi = text.split(":")
    return float(c), float(phi)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--model", required=True, help="calibration SVM (joblib)")
    p.add_argument("--slopes", type=float, nargs="+", default=[0.0, 8.0])
    p.add_argument("--soils", type=_soil, nargs="+", default=[(6.0, 28.0), (14.0, 42.0)])
    p.add_argument("--dem", type=json.loads, default={}, help="cosim.dem overrides (JSON)")
    p.add_argument("--settings", type=json.loads, default={}, help="cosim.settings (JSON)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="CSV of the rows")
    p.add_argument("--similar-from", type=float, default=None, help="m, the calibration's grains")
    args = p.parse_args(argv)
    params = {
        "terrain": "dem",
        "dem": {**DEM, "device": args.device, **args.dem},
        "settings": {**SETTINGS, **args.settings},
        "vehicle": {},
    }
    print(f"dem {params['dem']}; settings {params['settings']}", flush=True)
    grid = [(c, phi, s) for c, phi in args.soils for s in args.slopes]
    tasks = [(*t, params, args.model, args.similar_from) for t in grid]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs, mp_context=mp.get_context("spawn")) as pool:
        rows = list(pool.map(_one, tasks))
    df = pd.DataFrame(rows)
    cols = ["c_kpa", "phi_deg", "slope_deg", "status", "v_max", "mean_slip", "sinkage"]
    cols += ["sim_time", "job_wall_s", "reason"]
    with pd.option_context("display.width", 200, "display.max_colwidth", 60):
        print(df[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"{len(df)} runs in {time.perf_counter() - t0:.0f} s wall with {args.jobs} jobs")
    v = df.set_index(["c_kpa", "phi_deg", "slope_deg"])["v_max"].astype(float)
    for c, phi in args.soils:
        vs = [float(v[(c, phi, s)]) for s in sorted(args.slopes)]
        if any(x != x for x in vs):  # a timeout or failure: no trend to read
            verdict = "n/a (a run without a usable speed)"
        else:
            verdict = str(all(a >= b for a, b in zip(vs, vs[1:], strict=False)))
        print(f"soil c={c} phi={phi}: v over slopes {[round(x, 3) for x in vs]}; falls: {verdict}")
    weak, strong = min(args.soils), max(args.soils)
    for s in sorted(args.slopes):
        print(f"slope {s}: weak {v[(*weak, s)]:.3f} -> strong {v[(*strong, s)]:.3f} m/s")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
