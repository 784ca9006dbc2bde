"""Fidelity convergence of the DEM mobility oracle (issue 4): the same terrains co-simulated at
the default fidelity and at high fidelity, each with the calibration of its own grains (the
SVM's micro-parameters belong to the grain size the calibration sheared).

Prints one row per terrain (v at both fidelities, status, wall seconds) and the summary the
issue asks for: the mean |dv| / v over the terrains where both runs give a usable speed and the
default speed is positive, and the agreement of the 7 speed classes (equal-width over the
config's ``evaluation.speed_range_kmh``) over all terrains with two usable speeds. Goal: mean
|dv| / v <= 10 % and class agreement >= 90 %.

    python benchmarks/bench_convergence.py \
        --model results/calibration/svm.joblib --model-hifi hifi/results/calibration/svm.joblib \
        --device cuda:0 --out results/convergence.csv

The terrains default to the 20 of the validation design ``val_20`` (run ``snakemake -j2
samples`` first); ``--n`` takes the first n. Each fidelity's ``cosim`` section is the config's
with ``terrain: dem`` and its ``dem`` overrides (``--dem`` / ``--dem-hifi``, JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402
import yaml  # noqa: E402

from gspknn.calibration import load_calibration  # noqa: E402
from gspknn.config import validate_config  # noqa: E402
from gspknn.cosim.stage import USABLE, cosimulate  # noqa: E402
from gspknn.evaluation.metrics import class_edges, speed_classes  # noqa: E402


def _run(row: pd.Series, params: dict, cal: object) -> dict:
    t0 = time.perf_counter()
    rec, _ = cosimulate(row.c_kpa, row.phi_deg, row.slope_deg, params, calibration=cal)
    wall = time.perf_counter() - t0
    return {"v_kmh": rec["v_kmh"], "status": rec["status"], "reason": rec["reason"], "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--terrains", type=Path, default=Path("results/samples/val_20.parquet"))
    p.add_argument("--n", type=int, default=20, help="the first n terrains")
    p.add_argument("--config", type=Path, default=Path("config/config.yaml"))
    p.add_argument("--model", type=Path, required=True, help="calibration of the default grains")
    p.add_argument("--model-hifi", type=Path, required=True, help="calibration of the hifi grains")
    p.add_argument("--dem", type=json.loads, default={}, help="default cosim.dem overrides")
    p.add_argument("--dem-hifi", type=json.loads, default={"radius": 0.015})
    p.add_argument("--settings", type=json.loads, default={}, help="cosim.settings overrides")
    p.add_argument("--device", default="auto")
    p.add_argument("--out", type=Path, default=None, help="CSV of the paired runs")
    args = p.parse_args(argv)

    cfg = validate_config(yaml.safe_load(args.config.read_text()))
    cosim = cfg["cosim"]
    settings = {**cosim.get("settings", {}), **args.settings}
    base = {**cosim, "terrain": "dem", "settings": settings}
    fidelity = {
        "default": ({**base, "dem": {**args.dem, "device": args.device}}, args.model),
        "hifi": ({**base, "dem": {**args.dem_hifi, "device": args.device}}, args.model_hifi),
    }
    models = {k: load_calibration(path) for k, (_, path) in fidelity.items()}
    terrains = pd.read_parquet(args.terrains).head(args.n)
    print(f"{len(terrains)} terrains from {args.terrains}; device {args.device}")
    print(" c_kpa phi_deg slope | default v_kmh status wall_s | hifi v_kmh status wall_s")
    rows = []
    for row in terrains.itertuples(index=False):
        out = {"terrain_id": row.terrain_id, "c_kpa": row.c_kpa, "phi_deg": row.phi_deg}
        out["slope_deg"] = row.slope_deg
        for name, (params, _) in fidelity.items():
            r = _run(row, params, models[name])
            out |= {f"{k}_{name}": v for k, v in r.items()}
        rows.append(out)
        print(
            f"{row.c_kpa:6.2f} {row.phi_deg:7.2f} {row.slope_deg:5.1f} |"
            f" {out['v_kmh_default']:13.2f} {out['status_default']:>11}"
            f" {out['wall_s_default']:6.1f}"
            f" | {out['v_kmh_hifi']:10.2f} {out['status_hifi']:>11} {out['wall_s_hifi']:6.1f}",
            flush=True,
        )
        for name in fidelity:
            if out[f"status_{name}"] not in USABLE:
                print(f"    {name}: {out[f'status_{name}']}: {out[f'reason_{name}']}", flush=True)
    df = pd.DataFrame(rows)
    if args.out:
        df.to_csv(args.out, index=False, float_format="%.5g")
    both = df["status_default"].isin(USABLE) & df["status_hifi"].isin(USABLE)
    pos = both & (df["v_kmh_default"] > 0)
    rel = (df.loc[pos, "v_kmh_hifi"] - df.loc[pos, "v_kmh_default"]).abs() / df.loc[
        pos, "v_kmh_default"
    ]
    ev = cfg["evaluation"]
    edges = class_edges(*ev["speed_range_kmh"], ev["p_classes"])
    agree = speed_classes(df.loc[both, "v_kmh_default"], edges) == speed_classes(
        df.loc[both, "v_kmh_hifi"], edges
    )
    print(
        f"usable pairs {int(both.sum())} of {len(df)} ({int(pos.sum())} with v > 0 by default);"
        f" mean |dv|/v {rel.mean() if len(rel) else float('nan'):.3f} (goal <= 0.10);"
        f" {ev['p_classes']}-class agreement {agree.mean() if len(agree) else float('nan'):.3f}"
        f" (goal >= 0.90); wall s per run: default {df['wall_s_default'].median():.1f},"
        f" hifi {df['wall_s_hifi'].median():.1f} (median)"
    )
    return 0 if len(df) else 1


if __name__ == "__main__":
    raise SystemExit(main())
