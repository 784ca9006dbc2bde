"""Fidelity convergence of the DEM mobility oracle (issue 4): the same terrains co-simulated at
the default fidelity and at high fidelity, each with the calibration of its own grains (the
SVM's micro-parameters belong to the grain size the calibration sheared).

Prints one row per run (v, status, wall seconds) and the summary the issue asks for: the mean
|dv| / v over the terrains where both runs give a usable speed and the default speed is
positive, and the agreement of the 7 speed classes (equal-width over the config's
``evaluation.speed_range_kmh``) over all terrains with two usable speeds. Goal: mean |dv| / v
<= 10 % and class agreement >= 90 %.

    python benchmarks/bench_convergence.py \
        --model results/calibration/svm.joblib --model-hifi hifi/results/calibration/svm.joblib \
        --device cuda:0 --out results/convergence.csv

The hifi calibration is either its own (``--model-hifi``, from shearing the hifi grains) or
the default one made similar (``--similar-from R0``: the default model's grains of radius R0
scaled to the hifi radius, ``gspknn.calibration.similar_calibration``), which saves the hifi
shear campaign at the cost of the size effect ``bench_shear.py --similar`` measures.

The legs can run apart (on different machines, or a slice of the terrains per call: ``--legs``,
``--start``, ``--n``, ``--jobs`` processes at once, or threads with ``--threads``, which on
CUDA share the card from one process, though with no gain in throughput over runs one after
another (measured on an H100, README), ``--skip`` an earlier call's rows), each writing its
rows to ``--out``; then ``--merge a.csv b.csv ...`` pairs the rows by terrain and prints the
summary. ``--queue FILE`` runs several calls' terrains in one pool: each
line of FILE holds one call's terrain, calibration and leg arguments, over this call's options
(its JSON overrides merged over the call's; with ``--threads`` on CUDA, every run of the queue
shares the card from one process).

Where the calibration's soils immobilise the vehicle at both fidelities, ``--micro`` runs a
fixed micro-parameter set instead (the hifi leg's made similar to its grains) over
``--slopes``, so that there is a speed to compare:

    python benchmarks/bench_convergence.py --soil 8.1:36.3 --slopes 0 3 --device cuda:0 \
        --micro '{"kn": 5e6, "ks": 2.5e6, "bn": 150, "bs": 50, "mu": 0.15, "mu_r": 0.3,
                  "cohesion": 2e4}' --jobs 4 \
        --settings '{"t_max": 6, "t_min": 3, "steady_window": 1.5}'

``--trajectories DIR --full-length`` runs each leg to ``t_max`` with the steady test put off
and keeps its trajectory, over which ``bench_steady.py`` reruns the test for other steady
windows and bounds at no simulated cost.

The terrains default to the 20 of the validation design ``val_20`` (run ``snakemake -j2
samples`` first). Each fidelity's ``cosim`` section is the config's with ``terrain: dem`` and
its ``dem`` overrides (``--dem`` / ``--dem-hifi``, JSON), and ``--settings`` over its protocol.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shlex
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402
import yaml  # noqa: E402
from reference_micro import soil_c_phi  # noqa: E402

from gspknn.calibration import load_calibration, similar_calibration  # noqa: E402
from gspknn.config import validate_config  # noqa: E402
from gspknn.cosim.dem_terrain import DemTerrainSettings  # noqa: E402
from gspknn.cosim.run import CosimSettings  # noqa: E402
from gspknn.cosim.stage import USABLE, cosimulate  # noqa: E402
from gspknn.dem import MicroParams, scale_to_radius  # noqa: E402
from gspknn.evaluation.metrics import class_edges, speed_classes  # noqa: E402

KEEP = ("v_kmh", "status", "reason", "mean_slip", "sinkage", "sim_time", "particles", "v_final")
KEEP += ("bed_depth",)
KEEP += ("micro_kn", "micro_mu", "micro_mu_r", "micro_cohesion")  # the set the run used


def _progress(leg: str, terrain_id: str) -> Callable[[float, float], None]:
    """A line per simulated second of one run: where a long run stands (``--progress``)."""
    t0 = time.perf_counter()

    def report(t: float, v: float) -> None:
        wall = time.perf_counter() - t0
        print(f"    {leg} {terrain_id}: t {t:.1f} s, v {v:.2f} m/s, wall {wall:.0f} s", flush=True)

    return report


def _run(task: tuple) -> dict:
    leg, terrain, params, model, similar_from, micro, progress, traj_dir = task
    radius = DemTerrainSettings.from_dict(params["dem"]).radius
    cal = None
    if micro is not None:  # a fixed set of the default grains, made similar to this leg's
        micro = scale_to_radius(MicroParams.from_dict(micro), similar_from, radius)
    else:
        cal = load_calibration(model)
        if similar_from is not None:
            cal = similar_calibration(cal, similar_from, radius)
    t0 = time.perf_counter()
    rec, traj = cosimulate(
        terrain["c_kpa"],
        terrain["phi_deg"],
        terrain["slope_deg"],
        params,
        calibration=cal,
        micro=micro,
        progress=_progress(leg, terrain["terrain_id"]) if progress else None,
        trajectory=traj_dir is not None,
    )
    if traj_dir is not None:  # atomically: a call cut short leaves no half-written file
        path = traj_dir / f"{terrain['terrain_id']}_{leg}.csv"
        traj.to_csv(path.with_suffix(".tmp"), index=False, float_format="%.9g")
        path.with_suffix(".tmp").replace(path)
    out = {**terrain, "leg": leg, **{k: rec.get(k) for k in KEEP}}
    out["wall_s"] = time.perf_counter() - t0
    out["device"] = rec.get("device")
    out["vehicle"] = json.dumps(params.get("vehicle", {}), sort_keys=True)  # its overrides
    dem = {k: v for k, v in params["dem"].items() if k != "device"}  # e.g. a bed's depth
    out["dem"] = json.dumps(dem, sort_keys=True)
    return out


def paired(df: pd.DataFrame, ev: dict) -> dict | None:
    """The legs paired by terrain (None if a leg is missing): the terrains run at both
    fidelities, the usable runs, the mean |dv| / v over the pairs with v > 0 by default, the
    class agreement over the usable pairs, and the share with the same status."""
    df = df.drop_duplicates(["terrain_id", "leg"], keep="last")  # a rerun replaces a run
    status = df.pivot(index="terrain_id", columns="leg", values="status")
    if not {"default", "hifi"} <= set(status.columns):
        return None
    ran = status[["default", "hifi"]].notna().all(axis=1)  # terrains with both legs run
    status = status[ran]
    v = df.pivot(index="terrain_id", columns="leg", values="v_kmh")[ran]
    both = status["default"].isin(USABLE) & status["hifi"].isin(USABLE)
    pos = both & (v["default"] > 0)
    rel = ((v["hifi"] - v["default"]).abs() / v["default"])[pos]
    edges = class_edges(*ev["speed_range_kmh"], ev["p_classes"])
    agree = speed_classes(v.loc[both, "default"], edges) == speed_classes(
        v.loc[both, "hifi"], edges
    )
    nan = float("nan")
    return {
        "terrains": list(status.index),
        "failed": {leg: int((~status[leg].isin(USABLE)).sum()) for leg in ("default", "hifi")},
        "usable": int(both.sum()),
        "positive": int(pos.sum()),
        "same_status": float((status["default"] == status["hifi"]).mean()),
        "mean_rel": float(rel.mean()) if len(rel) else nan,
        "agreement": float(agree.mean()) if len(agree) else nan,
    }


def summary(df: pd.DataFrame, ev: dict) -> str:
    """The paired legs' figures: usable pairs, mean |dv| / v, class agreement, wall s."""
    f = paired(df, ev)
    if f is None:
        return f"only the legs {sorted(set(df['leg']))}: nothing to pair"
    df = df.drop_duplicates(["terrain_id", "leg"], keep="last")
    wall = df[df["terrain_id"].isin(f["terrains"])].groupby("leg")["wall_s"].median()
    return (
        f"{len(f['terrains'])} terrains run at both fidelities (not usable:"
        f" {f['failed']['default']} default, {f['failed']['hifi']} hifi); usable pairs"
        f" {f['usable']} ({f['positive']} with v > 0 by default); same status"
        f" {f['same_status']:.2f}; mean |dv|/v {f['mean_rel']:.3f} (goal <= 0.10);"
        f" {ev['p_classes']}-class agreement {f['agreement']:.3f} (goal >= 0.90); wall s per"
        f" run (median): default {wall['default']:.1f}, hifi {wall['hifi']:.1f}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "--terrains",
        type=Path,
        default=Path("results/samples/val_20.parquet"),
        help="the design's manifest (Parquet, or CSV where pyarrow is missing)",
    )
    p.add_argument("--start", type=int, default=0, help="the first terrain's row")
    p.add_argument("--n", type=int, default=20, help="terrains from --start on")
    p.add_argument("--config", type=Path, default=Path("config/config.yaml"))
    p.add_argument("--model", type=Path, help="calibration of the default grains")
    p.add_argument("--model-hifi", type=Path, help="calibration of the hifi grains")
    p.add_argument(
        "--similar-from",
        type=float,
        default=None,
        help="m: the hifi calibration is --model made similar from grains of this radius",
    )
    p.add_argument(
        "--micro",
        type=json.loads,
        default=None,
        help="a fixed micro-parameter set of the default grains instead of the calibration"
        " (JSON over gspknn.dem.MicroParams' defaults); the hifi leg gets it made similar",
    )
    p.add_argument(
        "--slopes",
        type=float,
        nargs="+",
        help="with --micro: terrains of these slopes (deg) instead of --terrains",
    )
    p.add_argument(
        "--soil",
        type=soil_c_phi,
        default=None,
        help="with --slopes (required): c_kpa:phi_deg, the set's soil label (its shear test's)",
    )
    p.add_argument("--legs", nargs="+", choices=("default", "hifi"), default=["default", "hifi"])
    p.add_argument("--dem", type=json.loads, default={}, help="default cosim.dem overrides")
    p.add_argument("--dem-hifi", type=json.loads, default={"radius": 0.015})
    p.add_argument("--settings", type=json.loads, default={}, help="cosim.settings overrides")
    p.add_argument(
        "--vehicle",
        type=json.loads,
        default={},
        help="cosim.vehicle overrides (JSON, its powertrain section merged key by key), e.g."
        ' \'{"powertrain": {"centre_lock_torque": 100}}\' for Chrono\'s centre clutch locked',
    )
    p.add_argument("--device", default="auto")
    p.add_argument("--jobs", type=int, default=1, help="runs at once (processes)")
    p.add_argument(
        "--threads",
        action="store_true",
        help="the --jobs runs as threads of this process (on CUDA each DEM solver has its own"
        " stream, and the runs share the card; processes take turns on it; on CPU the threads'"
        " DEM steps take turns, Warp's CPU kernels not being safe side by side)",
    )
    p.add_argument("--out", type=Path, default=None, help="CSV of the runs")
    p.add_argument("--progress", action="store_true", help="a line per simulated second of a run")
    p.add_argument(
        "--trajectories",
        type=Path,
        default=None,
        help="write each run's trajectory, sampled as the steady test samples, to"
        " DIR/{terrain_id}_{leg}.csv (for bench_steady.py's replay of the protocol)",
    )
    p.add_argument(
        "--full-length",
        action="store_true",
        help="run every leg to t_max with the protocol's tests put off (t_min = t_max), so"
        " that --trajectories holds what any steady window or bound would need",
    )
    p.add_argument("--merge", type=Path, nargs="+", help="summarise these CSVs of runs instead")
    p.add_argument(
        "--skip",
        type=Path,
        nargs="+",
        default=[],
        help="CSVs of runs already made (an earlier call's --out): their terrain and leg pairs"
        " are not run again",
    )
    p.add_argument(
        "--queue",
        type=Path,
        default=None,
        help="a file of argument lines, each a call's terrains, calibration and legs over this"
        " call's options (a line's --settings, --dem, --dem-hifi, --vehicle merged over the"
        " call's): all"
        " their runs in the one pool of --jobs (with --threads, one process sharing the card)",
    )
    args = p.parse_args(argv)

    cfg = validate_config(yaml.safe_load(args.config.read_text()))
    if args.merge:
        df = pd.concat([pd.read_csv(f) for f in args.merge], ignore_index=True)
        print(summary(df, cfg["evaluation"]))
        return 0
    if args.queue is None:
        tasks, source = _tasks(p, args)
    else:
        tasks, sources = [], []
        for line in args.queue.read_text().splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                t, src = _tasks(p, _queue_line(p, args, line))
                tasks += t
                sources.append(src)
        source = "; ".join(sources)
    if not tasks:
        print("nothing to run")
        return 0
    print(
        f"{len(tasks)} runs: {source}; device {args.device};"
        f" {args.jobs} at once ({'threads' if args.threads else 'processes'})",
        flush=True,
    )
    print("  leg     c_kpa phi_deg slope |  v_kmh      status wall_s slip sinkage_mm", flush=True)
    rows = []
    executor = ThreadPoolExecutor if args.threads else ProcessPoolExecutor
    with executor(args.jobs) as pool:
        for done in as_completed([pool.submit(_run, t) for t in tasks]):
            out = done.result()
            rows.append(out)
            print(
                f"  {out['leg']:7} {out['c_kpa']:5.2f} {out['phi_deg']:7.2f}"
                f" {out['slope_deg']:5.1f} | {out['v_kmh']:6.2f} {out['status']:>11}"
                f" {out['wall_s']:6.1f} {out['mean_slip']:.2f} {1e3 * out['sinkage']:6.1f}",
                flush=True,
            )
            if out["status"] not in USABLE:
                print(f"    {out['reason']}", flush=True)
            if args.out:  # after every run: a call cut short keeps what it finished
                pd.DataFrame(rows).to_csv(args.out, index=False, float_format="%.6g")
    print(summary(pd.DataFrame(rows), cfg["evaluation"]))
    return 0 if rows else 1


def _queue_line(
    p: argparse.ArgumentParser, args: argparse.Namespace, line: str
) -> argparse.Namespace:
    """A ``--queue`` line's options over the call's (argparse keeps what a namespace holds);
    the JSON overrides (``--settings``, ``--dem``, ``--dem-hifi``, ``--vehicle``) a line gives
    are merged over the call's, key by key, not put in their place."""
    ns = p.parse_args(shlex.split(line), copy.copy(args))
    for key in ("settings", "dem", "dem_hifi", "vehicle"):
        if getattr(ns, key) is not getattr(args, key):
            setattr(ns, key, {**getattr(args, key), **getattr(ns, key)})
    return ns


def _merged_vehicle(base: dict, over: dict) -> dict:
    """Vehicle overrides ``over`` on the config's ``base``, their ``powertrain`` sections
    merged key by key."""
    out = {**base, **over}
    if "powertrain" in base and "powertrain" in over:
        out["powertrain"] = {**base["powertrain"], **over["powertrain"]}
    return out


def _tasks(p: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[list[tuple], str]:
    """One call's runs (a leg of a terrain each) and what they are, from its arguments."""
    cosim = validate_config(yaml.safe_load(args.config.read_text()))["cosim"]
    settings = {**cosim.get("settings", {}), **args.settings}
    if args.trajectories is not None:
        args.trajectories.mkdir(parents=True, exist_ok=True)
        sample = settings.get("sample_interval", CosimSettings().sample_interval)
        settings["trajectory_interval"] = sample  # the replay's samples are the test's
    if args.full_length:
        settings["t_min"] = settings.get("t_max", CosimSettings().t_max)
    vehicle = _merged_vehicle(cosim.get("vehicle", {}), args.vehicle)
    base = {**cosim, "terrain": "dem", "settings": settings, "vehicle": vehicle}
    default_dem = {**args.dem, "device": args.device}
    hifi_dem = {**args.dem_hifi, "device": args.device}
    if args.micro is not None:
        if args.model or args.model_hifi or args.similar_from:
            p.error("--micro replaces the calibration: no --model, --model-hifi, --similar-from")
        try:
            MicroParams.from_dict(args.micro)
        except ValueError as exc:
            p.error(f"--micro: {exc}")
        r0 = DemTerrainSettings.from_dict(default_dem).radius  # the set's grains
        fidelity = {
            "default": ({**base, "dem": default_dem}, None, r0, args.micro),
            "hifi": ({**base, "dem": hifi_dem}, None, r0, args.micro),
        }
    else:
        if args.model is None:
            p.error("--model (or --micro) is required")
        if "hifi" in args.legs and (args.model_hifi is None) == (args.similar_from is None):
            p.error("the hifi leg needs either --model-hifi or --similar-from")
        fidelity = {
            "default": ({**base, "dem": default_dem}, args.model, None, None),
            "hifi": (
                {**base, "dem": hifi_dem},
                args.model_hifi or args.model,
                args.similar_from,
                None,
            ),
        }
    cols = ["terrain_id", "c_kpa", "phi_deg", "slope_deg"]
    if args.slopes is not None:
        if args.micro is None:
            p.error("--slopes needs --micro (the calibration's terrains come from --terrains)")
        if args.soil is None:
            p.error("--slopes needs --soil c_kpa:phi_deg, the set's sheared soil")
        c, phi = args.soil
        # the soil in the id, so that --merge pairs the runs of several soils' sets apart
        rows = [(f"c{c:g}_phi{phi:g}_slope{s:g}", c, phi, s) for s in args.slopes]
        terrains = pd.DataFrame(rows, columns=cols)
        source = f"soil {c:g} kPa, {phi:g} deg at slopes {args.slopes}"
    else:
        read = pd.read_csv if args.terrains.suffix == ".csv" else pd.read_parquet  # no pyarrow
        terrains = read(args.terrains)[cols].iloc[args.start : args.start + args.n]
        source = f"{args.terrains} (rows {args.start}-{args.start + len(terrains) - 1})"
    done = set()
    for f in args.skip:
        if f.is_file():
            done |= set(pd.read_csv(f)[["terrain_id", "leg"]].itertuples(index=False, name=None))
    tasks = [
        (leg, row, *fidelity[leg], args.progress, args.trajectories)
        for row in terrains.to_dict("records")
        for leg in args.legs
        if (row["terrain_id"], leg) not in done
    ]
    if done:
        print(f"{len(done)} runs of --skip left out", flush=True)
    source = f"{len(terrains)} terrains: {source}, legs {' '.join(args.legs)}"
    return tasks, source


if __name__ == "__main__":
    raise SystemExit(main())
