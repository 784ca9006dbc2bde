"""The ``gspknn`` command line: one subcommand per stage of the method.

Each subcommand parses its arguments, validates the config subtree it receives as JSON in
``--params`` (the form Snakemake rules pass, so the params rerun trigger sees every setting),
calls the stage's pure functions, and writes its outputs atomically. Bad input ends with a
one-line error naming the field or file and exit status 2, before any output is written.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gspknn.config import ConfigError, validate_section

log = logging.getLogger("gspknn")

EXIT_BAD_INPUT = 2
# the workflow's calibration SVM (workflow/rules/calibration.smk), relative to the working
# directory: `gspknn cosim --terrain dem` takes it when no --model is given
WORKFLOW_MODEL = Path("results/calibration/svm.joblib")


def _json_arg(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON ({exc})") from exc


def _parser(name: str, sub: argparse._SubParsersAction, help_: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name, help=help_, description=help_, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )


# --- terrain ---------------------------------------------------------------------------------


def add_terrain(sub: argparse._SubParsersAction) -> None:
    p = _parser("terrain", sub, "Build the terrain map: slope, soil ID, c and phi per raster.")
    p.add_argument("--params", type=_json_arg, required=True, help="The terrain config (JSON).")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--soil-table", type=Path, required=True, help="Soil table CSV (Table I).")
    p.add_argument("--out-table", type=Path, required=True, help="rasters.parquet to write.")
    p.add_argument("--out-slope", type=Path, required=True, help="Slope GeoTIFF to write.")
    p.add_argument("--out-soil", type=Path, required=True, help="Soil-ID GeoTIFF to write.")
    p.set_defaults(func=run_terrain)


def run_terrain(args: argparse.Namespace) -> None:
    import numpy as np

    from gspknn.io import write_parquet
    from gspknn.terrain import build_terrain, grid_metadata, rasters_frame
    from gspknn.terrain.raster import SOIL_NODATA, write_geotiff
    from gspknn.terrain.soils import read_soil_table

    params = validate_section("terrain", args.params)
    table = read_soil_table(args.soil_table)
    tmap = build_terrain(params, table, args.seed)
    frame = rasters_frame(tmap)  # everything computed before the first file is written
    write_parquet(frame, args.out_table, **grid_metadata(tmap))
    slope = np.where(tmap.valid, tmap.slope_deg, np.nan).astype(np.float32)
    write_geotiff(args.out_slope, slope, tmap.geometry, nodata=float("nan"))
    soil = np.where(tmap.valid, tmap.soil_id, SOIL_NODATA).astype(np.int32)
    write_geotiff(args.out_soil, soil, tmap.geometry, nodata=SOIL_NODATA)
    s = frame["slope_deg"]
    log.info(
        "%d rasters; slope median %.1f deg, 90 %% %.1f deg, max %.1f deg; %.1f %% above 30 deg",
        len(frame),
        s.median(),
        s.quantile(0.9),
        s.max(),
        100 * (s > 30).mean(),
    )


def add_plot_terrain(sub: argparse._SubParsersAction) -> None:
    p = _parser("plot-terrain", sub, "Preview PNG of the terrain map.")
    p.add_argument("--rasters", type=Path, required=True, help="rasters.parquet of the map.")
    p.add_argument("--dpi", type=int, default=120, help="Resolution.")
    p.add_argument("--out", type=Path, required=True, help="PNG to write.")
    p.set_defaults(func=run_plot_terrain)


def run_plot_terrain(args: argparse.Namespace) -> None:
    from gspknn.io import parquet_metadata, read_parquet, save_figure
    from gspknn.terrain import terrain_from_frame
    from gspknn.terrain.plots import plot_terrain

    tmap = terrain_from_frame(read_parquet(args.rasters), parquet_metadata(args.rasters))
    save_figure(plot_terrain(tmap), args.out, dpi=args.dpi)


# --- sample ----------------------------------------------------------------------------------


def add_sample(sub: argparse._SubParsersAction) -> None:
    p = _parser("sample", sub, "Draw the GS, random and LHS designs and the validation sets.")
    p.add_argument("--rasters", type=Path, required=True, help="rasters.parquet of the map.")
    p.add_argument("--params", type=_json_arg, required=True, help="The sampling config (JSON).")
    p.add_argument(
        "--simulator",
        type=_json_arg,
        required=True,
        help="The cosim config (JSON); it enters every terrain's content id.",
    )
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument(
        "--tracking", type=_json_arg, default={"enabled": False}, help="Tracking config (JSON)."
    )
    p.add_argument(
        "--manifests",
        type=Path,
        nargs="+",
        required=True,
        help="One Parquet path per design, named <design>.parquet.",
    )
    p.add_argument("--fits", type=Path, required=True, help="CSV of the per-soil Gaussian fits.")
    p.set_defaults(func=run_sample)


def run_sample(args: argparse.Namespace) -> None:
    from gspknn.io import InputError, frame_id, read_parquet, write_parquet, write_text
    from gspknn.sampling import design_names, fit_soil_gaussians, sample_designs
    from gspknn.terrain import RASTER_COLUMNS
    from gspknn.tracking import tracked_run

    sampling = validate_section("sampling", args.params)
    simulator = validate_section("cosim", args.simulator)
    tracking = validate_section("tracking", args.tracking)
    wanted = {p.stem: p for p in args.manifests}
    expected = set(design_names(sampling))
    if set(wanted) != expected:
        raise ConfigError(
            f"--manifests: names {sorted(wanted)} do not match the designs {sorted(expected)}"
        )
    rasters = read_parquet(args.rasters)
    missing = [c for c in RASTER_COLUMNS if c not in rasters.columns]
    if missing:
        raise InputError(f"{args.rasters}: missing column(s) {missing}")
    designs = sample_designs(rasters, sampling, simulator, args.seed)
    fits = fit_soil_gaussians(rasters)
    dataset_id = frame_id(rasters)
    for name, df in designs.items():
        write_parquet(df, wanted[name], **{"gspknn.rasters_id": dataset_id})
        log.info("%s: %d terrains", name, len(df))
    write_text(fits.to_csv(index=False, float_format="%.6g"), args.fits)
    unique = len(set().union(*(set(d["terrain_id"]) for d in designs.values())))
    with tracked_run(
        tracking,
        "sample",
        params={"sampling": sampling, "seed": args.seed},
        dataset_id=dataset_id,
        tags={"gspknn.stage": "sample"},
    ) as run:
        run.log_metrics({"unique_terrains": unique, "rasters": len(rasters)})
        run.log_metrics({f"n_{name}": len(df) for name, df in designs.items()})
        run.log_artifact(args.fits)
    log.info("%d designs, %d distinct terrains to simulate", len(designs), unique)


# --- calibration (section III-B) -----------------------------------------------------------


def add_calibration_design(sub: argparse._SubParsersAction) -> None:
    p = _parser("calibration-design", sub, "Latin-hypercube sets of DEM micro-parameters.")
    p.add_argument("--params", type=_json_arg, required=True, help="The calibration config.")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--out", type=Path, required=True, help="Parquet of the sets.")
    p.set_defaults(func=run_calibration_design)


def run_calibration_design(args: argparse.Namespace) -> None:
    from gspknn.calibration.campaign import micro_design
    from gspknn.io import write_parquet

    params = validate_section("calibration", args.params)
    write_parquet(micro_design(params["ranges"], params["n_sets"], args.seed), args.out)


def _add_set_test(
    sub: argparse._SubParsersAction, name: str, help_: str
) -> argparse.ArgumentParser:
    """A subcommand that tests one micro-parameter set of the calibration design."""
    p = _parser(name, sub, help_)
    p.add_argument("--design", type=Path, required=True, help="Parquet of micro-parameter sets.")
    p.add_argument("--set", type=int, required=True, help="Row (set index) of the design.")
    p.add_argument("--params", type=_json_arg, required=True, help="The calibration config.")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--device", default=None, help="Override the config's Warp device.")
    p.add_argument("--out", type=Path, required=True, help="Parquet record (one row).")
    return p


def _design_set(args: argparse.Namespace, stream: int) -> tuple[dict[str, float], int]:
    """The micro-parameters of set ``--set`` of ``--design``, and its seed in ``stream``."""
    import numpy as np

    from gspknn.dem.params import MICRO_NAMES
    from gspknn.io import InputError, read_parquet

    design = read_parquet(args.design)
    row = design[design["set"] == args.set] if "set" in design else design.iloc[:0]
    if row.empty:
        raise InputError(f"{args.design}: no micro-parameter set {args.set}")
    micro = {k: float(row.iloc[0][k]) for k in MICRO_NAMES}
    return micro, int(np.random.default_rng([args.seed, stream, args.set]).integers(2**31))


def add_shear(sub: argparse._SubParsersAction) -> None:
    p = _add_set_test(sub, "shear", "Direct shear tests of one micro-parameter set; its (c, phi).")
    p.add_argument("--curves", type=Path, required=True, help="Parquet shear curves.")
    p.set_defaults(func=run_shear)


def run_shear(args: argparse.Namespace) -> None:
    import pandas as pd

    from gspknn.calibration.campaign import shear_record
    from gspknn.io import write_parquet

    params = validate_section("calibration", args.params)
    micro, seed = _design_set(args, 32)
    record, curves = shear_record(micro, params, seed, args.device or params["device"])
    record["set"] = args.set
    write_parquet(curves.assign(set=args.set), args.curves)
    write_parquet(pd.DataFrame([record]), args.out)
    keys = ("c_kpa", "phi_deg", "r2", "c_ultimate_kpa", "phi_ultimate_deg", "status")
    log.info("set %d: %s", args.set, {k: record[k] for k in keys})


def add_plate(sub: argparse._SubParsersAction) -> None:
    p = _add_set_test(sub, "plate", "Plate sinkage test of one micro-parameter set; its pressure.")
    p.set_defaults(func=run_plate)


def run_plate(args: argparse.Namespace) -> None:
    import pandas as pd

    from gspknn.calibration.campaign import plate_record
    from gspknn.calibration.plate import plate_settings
    from gspknn.io import write_parquet

    params = validate_section("calibration", args.params)
    plate_settings(params["plate"])  # bad settings end here, before any simulation
    micro, seed = _design_set(args, 35)
    record = plate_record(micro, params, seed, args.device or params["device"])
    record["set"] = args.set
    write_parquet(pd.DataFrame([record]), args.out)
    log.info("set %d: plate %.1f kPa, %s", args.set, record["plate_kpa"], record["plate_status"])


def add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = _parser("calibrate", sub, "Fit the SVM (c, phi) -> micro-parameters; Fig. 3.")
    p.add_argument("--records", type=Path, nargs="+", required=True, help="Shear records.")
    p.add_argument(
        "--plates", type=Path, nargs="+", default=[], help="Plate records (calibration.plate)."
    )
    p.add_argument("--params", type=_json_arg, required=True, help="The calibration config.")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--out-table", type=Path, required=True, help="Parquet of (micro, macro).")
    p.add_argument("--out-model", type=Path, required=True, help="The SVM (joblib).")
    p.add_argument("--out-metrics", type=Path, required=True, help="JSON of the test error.")
    p.add_argument("--out-figure", type=Path, required=True, help="Fig. 3 (PNG).")
    p.set_defaults(func=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> None:
    import pandas as pd

    from gspknn.calibration import save_calibration
    from gspknn.calibration.campaign import fig3, fit_svm, merge_plates, plate_target_of
    from gspknn.io import (
        InputError,
        atomic_path,
        read_parquet,
        save_figure,
        write_json,
        write_parquet,
    )

    params = validate_section("calibration", args.params)
    target = plate_target_of(params)
    if (target is None) != (not args.plates):
        raise InputError(
            "--plates: plate records are needed with calibration.plate.enabled, and only then"
        )
    table = pd.concat([read_parquet(p) for p in args.records], ignore_index=True)
    table = table.sort_values("set").reset_index(drop=True)
    if target is not None:
        plates = pd.concat([read_parquet(p) for p in args.plates], ignore_index=True)
        table = merge_plates(table, plates)
    cal, metrics = fit_svm(table, params["n_train"], params["svm"], args.seed, target)
    figure = fig3(table)
    write_parquet(table, args.out_table)
    with atomic_path(args.out_model) as tmp:
        save_calibration(cal, tmp)
    write_json(metrics, args.out_metrics)
    save_figure(figure, args.out_figure, dpi=150)
    log.info(
        "SVM normalised MAE: train %.4f, test %.4f (paper 0.013)",
        metrics["nmae_train"],
        metrics["nmae_test"],
    )


def add_refine_calibration(sub: argparse._SubParsersAction) -> None:
    p = _parser(
        "refine-calibration",
        sub,
        "Refine the SVM on shear tests of its own predictions for the soils' means.",
    )
    p.add_argument("--table", type=Path, required=True, help="The campaign's (micro, macro).")
    p.add_argument("--soil-table", type=Path, required=True, help="Soil table CSV.")
    p.add_argument("--params", type=_json_arg, required=True, help="The calibration config.")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--device", default=None, help="Override the config's Warp device.")
    p.add_argument("--jobs", type=int, default=1, help="Soils sheared in parallel processes.")
    p.add_argument("--out-model", type=Path, required=True, help="The refined SVM (joblib).")
    p.add_argument("--out-sets", type=Path, required=True, help="Parquet of the rounds' sets.")
    p.add_argument("--out-metrics", type=Path, required=True, help="JSON of the rounds.")
    p.set_defaults(func=run_refine_calibration)


def run_refine_calibration(args: argparse.Namespace) -> None:
    from gspknn.calibration import save_calibration
    from gspknn.calibration.campaign import refine_calibration
    from gspknn.io import InputError, atomic_path, read_parquet, write_json, write_parquet
    from gspknn.terrain.soils import read_soil_table

    params = validate_section("calibration", args.params)
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    table = read_parquet(args.table)
    soils = read_soil_table(args.soil_table)
    device = args.device or params["device"]
    cal, sets, metrics = refine_calibration(
        table, soils, params, args.seed, device, n_jobs=args.jobs
    )
    write_parquet(sets, args.out_sets)
    write_json(metrics, args.out_metrics)
    with atomic_path(args.out_model) as tmp:
        save_calibration(cal, tmp)
    log.info("SVM test normalised MAE %.4f (the Latin-hypercube fit's)", metrics["nmae_test"])
    for r in metrics["rounds"][1:]:
        log.info(
            "round %d: max |dc| %.2f kPa, max |dphi| %.2f deg, %d soils within the goal",
            r["round"],
            r["max_abs_dc_kpa"],
            r["max_abs_dphi_deg"],
            r["n_within_goal"],
        )
        if "max_abs_dplate_kpa" in r:
            log.info("round %d: max |dplate| %.1f kPa", r["round"], r["max_abs_dplate_kpa"])


def add_roundtrip(sub: argparse._SubParsersAction) -> None:
    p = _parser("roundtrip", sub, "Predict micro-parameters for each soil, shear them, compare.")
    p.add_argument("--model", type=Path, required=True, help="The SVM (joblib).")
    p.add_argument("--soil-table", type=Path, required=True, help="Soil table CSV.")
    p.add_argument("--params", type=_json_arg, required=True, help="The calibration config.")
    p.add_argument("--seed", type=int, required=True, help="Master seed.")
    p.add_argument("--device", default=None, help="Override the config's Warp device.")
    p.add_argument("--jobs", type=int, default=1, help="Soils sheared in parallel processes.")
    p.add_argument("--out", type=Path, required=True, help="roundtrip.csv to write.")
    p.set_defaults(func=run_roundtrip)


def run_roundtrip(args: argparse.Namespace) -> None:
    from gspknn.calibration import load_calibration
    from gspknn.calibration.campaign import roundtrip
    from gspknn.io import InputError, write_text
    from gspknn.terrain.soils import read_soil_table

    params = validate_section("calibration", args.params)
    if not args.model.is_file():
        raise InputError(f"calibration model {args.model}: file not found (run the calibration)")
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    cal = load_calibration(args.model)
    soils = read_soil_table(args.soil_table)
    device = args.device or params["device"]
    table = roundtrip(cal, soils, params, args.seed, device, n_jobs=args.jobs)
    write_text(table.to_csv(index=False, float_format="%.6g"), args.out)
    columns = ["soil_id", "dc_kpa", "dc_ci95_kpa", "dphi_deg", "dphi_ci95_deg", "within_goal"]
    columns += ["goal_verdict"] + (["plate_kpa", "plate_ratio"] if "plate_kpa" in table else [])
    log.info("round trip:\n%s", table[columns].to_string())


# --- cosim ----------------------------------------------------------------------------------


def add_cosim(sub: argparse._SubParsersAction) -> None:
    p = _parser("cosim", sub, "Simulate the HMMWV on one terrain to its maximum attainable speed.")
    p.add_argument("--c", type=float, required=True, help="Cohesion c (kPa).")
    p.add_argument("--phi", type=float, required=True, help="Friction angle phi (deg).")
    p.add_argument("--slope", type=float, required=True, help="Slope theta (deg), uphill.")
    p.add_argument(
        "--params",
        type=_json_arg,
        default={},
        help="The cosim config section (JSON); the keys left out take their defaults.",
    )
    p.add_argument(
        "--terrain",
        choices=("rigid", "bekker", "dem"),
        default=None,
        help="The wheel-terrain model (required unless --params names one; overrides it).",
    )
    p.add_argument(
        "--terrain-id",
        default=None,
        help="Expected content id; the run refuses parameters that hash to another id.",
    )
    p.add_argument(
        "--model",
        type=Path,
        default=None,
        help="Calibration SVM (joblib) for --terrain dem; default: the workflow's, if present.",
    )
    p.add_argument("--out", type=Path, default=None, help="Parquet record to write.")
    p.add_argument("--trajectory", type=Path, default=None, help="Trajectory Parquet to write.")
    p.add_argument("--plot", type=Path, default=None, help="Trajectory plot (PNG) to write.")
    p.set_defaults(func=run_cosim)


def run_cosim(args: argparse.Namespace) -> None:
    # neither pandas nor SciPy on this path: the workflow starts one process per terrain, and
    # their imports were 0.7-1.3 s of a 2.6-3.4 s Bekker-Wong job (tests/test_roots.py checks)
    from gspknn.cosim.stage import cosimulate, plot_trajectory
    from gspknn.io import save_figure, write_parquet, write_records
    from gspknn.sampling.ids import terrain_id

    params = dict(args.params)
    if args.terrain:
        params["terrain"] = args.terrain
    if "terrain" not in params:
        raise ConfigError("--terrain: give the wheel-terrain model (rigid, bekker or dem)")
    params = validate_section("cosim", params)
    tid = terrain_id(args.c, args.phi, args.slope, params)
    if args.terrain_id and args.terrain_id != tid:
        raise ConfigError(
            f"--terrain-id {args.terrain_id}: the given terrain and cosim settings hash to {tid}"
        )
    calibration = None
    if params["terrain"] == "dem":
        from gspknn.calibration import load_calibration
        from gspknn.io import InputError

        if args.model is None:
            if not WORKFLOW_MODEL.is_file():
                raise InputError(
                    "--model: the dem terrain needs the calibration model, and the workflow's "
                    f"{WORKFLOW_MODEL} is not here (`snakemake -j2 {WORKFLOW_MODEL}` makes it)"
                )
            args.model = WORKFLOW_MODEL
            print(f"gspknn cosim: calibration model {WORKFLOW_MODEL}", file=sys.stderr)
        if not args.model.is_file():
            raise InputError(
                f"calibration model {args.model}: file not found (run the calibration)"
            )
        try:
            calibration = load_calibration(args.model)
        except Exception as exc:  # a truncated or foreign pickle
            raise InputError(f"calibration model {args.model}: unreadable ({exc})") from exc
    want_traj = args.trajectory is not None or args.plot is not None

    def progress(t: float, v: float) -> None:
        print(f"\r  t = {t:6.1f} s  v = {3.6 * v:5.1f} km/h", end="", file=sys.stderr, flush=True)

    record, trajectory = cosimulate(
        args.c,
        args.phi,
        args.slope,
        params,
        trajectory=want_traj,
        calibration=calibration,
        progress=progress if params["terrain"] == "dem" and sys.stderr.isatty() else None,
    )
    row = {"terrain_id": tid, **record}
    if args.out:
        write_records([row], args.out)
    if args.trajectory is not None and trajectory is not None:
        write_parquet(trajectory, args.trajectory)
    if args.plot is not None and trajectory is not None:
        from gspknn.vehicle import HMMWVParams

        radius = HMMWVParams.from_dict(params.get("vehicle", {})).tire_radius
        save_figure(plot_trajectory(trajectory, row, tire_radius=radius), args.plot, dpi=110)
    width = max(map(len, row))
    print("\n".join(f"{k:<{width}}  {v}" for k, v in row.items()))


def add_collect(sub: argparse._SubParsersAction) -> None:
    p = _parser("collect", sub, "Join a design's manifest with its co-simulation records.")
    p.add_argument("--manifest", type=Path, required=True, help="The design's manifest.")
    p.add_argument("--runs", type=Path, nargs="*", default=[], help="Co-simulation records.")
    p.add_argument("--out", type=Path, required=True, help="Dataset Parquet to write.")
    p.set_defaults(func=run_collect)


def run_collect(args: argparse.Namespace) -> None:
    from gspknn.cosim.stage import collect_dataset
    from gspknn.io import read_parquet, write_parquet

    manifest = read_parquet(args.manifest)
    runs = [read_parquet(p) for p in args.runs]
    dataset = collect_dataset(manifest, runs)
    write_parquet(dataset, args.out)
    counts = dataset["status"].value_counts().to_dict()
    log.info("%s: %d terrains, status %s", args.out.name, len(dataset), counts)


# --- evaluation (section V) -----------------------------------------------------------------


def _dataset_arg(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"expected NAME=PATH, got {text!r}")
    return name, Path(path)


def _read_datasets(pairs: list[tuple[str, Path]]) -> dict[str, Any]:
    from gspknn.io import InputError, read_parquet

    out = {}
    for name, path in pairs:
        df = read_parquet(path)
        missing = {"c_kpa", "phi_deg", "slope_deg", "v_kmh", "status"} - set(df.columns)
        if missing:
            raise InputError(f"{path}: not a co-simulation dataset (missing {sorted(missing)})")
        out[name] = df
    return out


def _evaluation_params(args: argparse.Namespace, fits: bool = False) -> tuple[dict, dict]:
    """The validated evaluation and models sections; a command that ``fits`` models also sets
    torch's threads (the others never load torch)."""
    ev = validate_section("evaluation", args.params.get("evaluation", {}))
    models = validate_section("models", args.params.get("models", {}))
    if fits:
        import torch

        torch.set_num_threads(ev["threads"])
    return ev, models


def _add_evaluation_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params",
        type=_json_arg,
        required=True,
        help='{"evaluation": ..., "models": ...} config sections (JSON).',
    )
    p.add_argument("--seed", type=int, required=True, help="Master seed.")


def add_experiment(sub: argparse._SubParsersAction) -> None:
    p = _parser("experiment", sub, "Run one experiment of section V on co-simulation datasets.")
    p.add_argument("--kind", choices=("fig6", "table3", "table4", "table5"), required=True)
    p.add_argument(
        "--dataset",
        type=_dataset_arg,
        action="append",
        required=True,
        help="NAME=PATH of a design's dataset (repeat); validation sets are named val_*.",
    )
    _add_evaluation_args(p)
    p.add_argument("--tracking", type=_json_arg, default={"enabled": False}, help="Tracking.")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="Result (Parquet): the runs for fig6, the summary table otherwise.",
    )
    p.add_argument("--runs", type=Path, default=None, help="One row per fit (Parquet).")
    p.set_defaults(func=run_experiment)


def run_experiment(args: argparse.Namespace) -> None:
    from gspknn.evaluation import experiments as ex
    from gspknn.io import frame_id, write_parquet

    ev, models = _evaluation_params(args, fits=True)
    tracking = validate_section("tracking", args.tracking)
    data = _read_datasets(args.dataset)
    train = {k: v for k, v in data.items() if not k.startswith("val_")}
    val = sorted((k for k in data if k.startswith("val_")), key=ex.design_size)
    ids = {k: frame_id(v[["terrain_id", "v_kmh", "status"]]) for k, v in data.items()}
    on_fit = ex.mlflow_fit_logger(tracking, dataset_ids=ids)
    common = {
        "speed_range": ev["speed_range_kmh"],
        "seed": args.seed,
        "on_fit": on_fit,
        "cone_index_params": ev["cone_index"],
    }
    if args.kind == "fig6":
        result = ex.fig6_protocol(
            train,
            {m: models[m] for m in ev["fig6_models"]},
            class_counts=ev["class_counts"],
            train_fraction=ev["train_fraction"],
            repeats=ev["repeats"],
            **common,
        )
    elif args.kind in ("table3", "table4", "table5"):
        main_design = max(
            (k for k in train if k.startswith("gs_")), key=ex.design_size, default=None
        )
        if main_design is None:
            raise ConfigError("--dataset: a GS design (gs_*) is required")
        if args.kind == "table3":
            result = ex.table3(
                train[main_design],
                models["pknn"],
                design=main_design,
                p_classes=ev["p_classes"],
                cv_folds=ev["cv_folds"],
                **common,
            )
        elif args.kind == "table4":
            if not val:
                raise ConfigError("--dataset: table4 needs a validation set (val_*)")
            order = sorted(train, key=lambda k: ("random", "lhs", "gs").index(k.split("_")[0]))
            result = ex.table4(
                data,
                models["pknn"],
                designs=order,
                val_design=val[-1],
                p_classes=ev["p_classes"],
                cv_folds=ev["cv_folds"],
                **common,
            )
        else:
            result = ex.table5(
                data,
                {m: models[m] for m in ev["table5_models"]},
                train_design=main_design,
                val_designs=val,
                class_counts=ev["class_counts"],
                confidence=ev["confidence"],
                **common,
            )
    # Fig. 6's product is its runs (one row per fit and class count), summarised downstream
    write_parquet(result.runs if args.kind == "fig6" else result.table, args.out)
    if args.runs:
        write_parquet(result.runs, args.runs)
    log.info("%s:\n%s", args.kind, result.table.to_string(max_cols=12))


def add_mobility_map(sub: argparse._SubParsersAction) -> None:
    p = _parser("mobility-map", sub, "Train the map model and predict every raster (Fig. 7).")
    p.add_argument("--dataset", type=_dataset_arg, required=True, help="NAME=PATH, the GS design.")
    p.add_argument("--rasters", type=Path, required=True, help="rasters.parquet of the map.")
    _add_evaluation_args(p)
    p.add_argument("--tracking", type=_json_arg, default={"enabled": False}, help="Tracking.")
    p.add_argument("--out-model", type=Path, required=True, help="Fitted model (joblib).")
    p.add_argument("--out-predictions", type=Path, required=True, help="Per-raster Parquet.")
    p.add_argument("--out-class", type=Path, required=True, help="Class GeoTIFF.")
    p.add_argument("--out-speed", type=Path, required=True, help="Speed GeoTIFF.")
    p.add_argument("--out-timing", type=Path, required=True, help="Timing JSON.")
    p.set_defaults(func=run_mobility_map)


def run_mobility_map(args: argparse.Namespace) -> None:
    import joblib

    from gspknn.evaluation import experiments as ex
    from gspknn.evaluation.maps import write_map_geotiffs
    from gspknn.io import (
        atomic_path,
        frame_id,
        parquet_metadata,
        read_parquet,
        write_json,
        write_parquet,
    )
    from gspknn.terrain import terrain_from_frame
    from gspknn.tracking import tracked_run

    ev, models = _evaluation_params(args, fits=True)
    tracking = validate_section("tracking", args.tracking)
    name, _ = args.dataset
    dataset = _read_datasets([args.dataset])[name]
    rasters = read_parquet(args.rasters)
    geometry = terrain_from_frame(rasters, parquet_metadata(args.rasters)).geometry
    model_name = ev["map_model"]
    fit = ex.fit_final(
        dataset,
        model_name,
        models[model_name],
        design=name,
        seed=args.seed,
        cone_index_params=ev["cone_index"],
    )
    edges = ex.speed_class_edges(ev["speed_range_kmh"], [ev["map_classes"]])[ev["map_classes"]]
    predictions, seconds = ex.predict_map(
        fit.model, rasters, edges=edges, cone_index_params=ev["cone_index"]
    )
    timing = {
        "fit_seconds": fit.fit_seconds,
        "map_seconds": seconds,
        "n_rasters": len(rasters),
        "model": model_name,
        "design": name,
        "edges_kmh": [float(e) for e in edges],
    }
    with atomic_path(args.out_model) as tmp:
        joblib.dump(fit.model, tmp)
    write_parquet(predictions, args.out_predictions)
    write_map_geotiffs(predictions, geometry, args.out_class, args.out_speed)
    write_json(timing, args.out_timing)
    dataset_id = frame_id(dataset[["terrain_id", "v_kmh", "status"]])
    with tracked_run(
        tracking,
        f"map {name} {model_name}",
        params={"model_params": models[model_name]},
        dataset_id=dataset_id,
        tags={"gspknn.stage": "mobility-map"},
    ) as run:
        run.log_metrics({"fit_seconds": fit.fit_seconds, "map_seconds": seconds})
        run.log_artifact(args.out_model)
    log.info(
        "map of %d rasters predicted in %.3f s (fit %.1f s)", len(rasters), seconds, fit.fit_seconds
    )


def add_table(sub: argparse._SubParsersAction) -> None:
    p = _parser("table", sub, "Write one of the paper's tables beside its numbers (CSV, Markdown).")
    p.add_argument("--kind", choices=("II", "III", "IV", "V", "fig6"), required=True)
    p.add_argument(
        "--input",
        type=Path,
        nargs="+",
        required=True,
        help="Experiment outputs: Fig. 6 runs (II, fig6) or the experiment table.",
    )
    _add_evaluation_args(p)
    p.add_argument("--main-design", default=None, help="Table II's design (default: largest gs).")
    p.add_argument("--csv", type=Path, required=True, help="CSV to write.")
    p.add_argument("--md", type=Path, required=True, help="Markdown to write.")
    p.set_defaults(func=run_table)


def run_table(args: argparse.Namespace) -> None:
    import pandas as pd

    from gspknn.evaluation import experiments as ex
    from gspknn.evaluation.tables import write_table
    from gspknn.io import read_parquet

    ev, _ = _evaluation_params(args)
    frames = pd.concat([read_parquet(p) for p in args.input], ignore_index=True)
    if args.kind == "II":
        design = args.main_design or max(frames["design"].unique(), key=ex.design_size)
        ours = ex.table2(frames, design=design, p_classes=ev["p_classes"])
    elif args.kind == "fig6":
        ours = ex.fig6_summary(frames)
    else:
        ours = frames
    write_table(args.kind, ours, args.csv, args.md)


def add_plot(sub: argparse._SubParsersAction) -> None:
    p = _parser("plot", sub, "Draw Fig. 5, 6 or 7.")
    p.add_argument("--figure", choices=("fig5", "fig6", "fig7"), required=True)
    p.add_argument(
        "--input",
        type=Path,
        required=True,
        help="fig5: a dataset; fig6: the Fig. 6 table CSV; fig7: map predictions.",
    )
    p.add_argument("--rasters", type=Path, default=None, help="rasters.parquet (fig7).")
    p.add_argument("--timing", type=Path, default=None, help="Map timing JSON (fig7 edges).")
    _add_evaluation_args(p)
    p.add_argument("--dpi", type=int, default=150, help="Resolution.")
    p.add_argument("--out", type=Path, required=True, help="PNG to write.")
    p.set_defaults(func=run_plot)


def run_plot(args: argparse.Namespace) -> None:
    import numpy as np
    import pandas as pd

    from gspknn.evaluation import figures
    from gspknn.io import InputError, parquet_metadata, read_parquet, save_figure
    from gspknn.terrain import terrain_from_frame

    ev, _ = _evaluation_params(args)
    if args.figure == "fig5":
        fig = figures.fig5(
            read_parquet(args.input),
            class_counts=ev["class_counts"],
            speed_range=ev["speed_range_kmh"],
            title=args.input.stem,
        )
    elif args.figure == "fig6":
        fig = figures.fig6(pd.read_csv(args.input))
    else:
        if args.rasters is None or args.timing is None:
            raise InputError("fig7 needs --rasters and --timing")
        rasters = read_parquet(args.rasters)
        geometry = terrain_from_frame(rasters, parquet_metadata(args.rasters)).geometry
        edges = np.asarray(json.loads(args.timing.read_text())["edges_kmh"])
        fig = figures.fig7(read_parquet(args.input), geometry, edges=edges)
    save_figure(fig, args.out, dpi=args.dpi)


def add_report(sub: argparse._SubParsersAction) -> None:
    p = _parser("report", sub, "Write results/report.md: our tables beside the paper's.")
    p.add_argument(
        "--table",
        type=_dataset_arg,
        action="append",
        required=True,
        help="KIND=CSV of a written table (II, III, IV, V, fig6).",
    )
    p.add_argument(
        "--dataset",
        type=_dataset_arg,
        action="append",
        required=True,
        help="NAME=PATH of every design's dataset.",
    )
    p.add_argument("--rasters", type=Path, required=True, help="rasters.parquet of the map.")
    p.add_argument("--timing", type=Path, required=True, help="Map timing JSON.")
    p.add_argument(
        "--figure",
        type=_dataset_arg,
        action="append",
        default=[],
        help="NAME=PATH of a figure, linked relative to the report.",
    )
    _add_evaluation_args(p)
    p.add_argument("--simulator", type=_json_arg, required=True, help="The cosim config (JSON).")
    p.add_argument("--out", type=Path, required=True, help="Markdown to write.")
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> None:
    import os

    import pandas as pd

    from gspknn.evaluation import experiments as ex
    from gspknn.evaluation.report import write_report
    from gspknn.io import read_parquet

    ev, _ = _evaluation_params(args)
    comparisons = {kind: pd.read_csv(path) for kind, path in args.table}
    data = _read_datasets(args.dataset)
    timing = json.loads(args.timing.read_text())
    n_rasters = len(read_parquet(args.rasters))
    gs = max((k for k in data if k.startswith("gs_")), key=ex.design_size)
    others = {
        k.split("_")[0]: data[k]["wall_time"]
        for k in data
        if k.split("_")[0] in ("lhs", "random") and ex.design_size(k) == ex.design_size(gs)
    }
    time_acc = ex.time_accounting(
        data[gs]["wall_time"],
        n_rasters,
        surrogate_seconds=timing["fit_seconds"] + timing["map_seconds"],
        others=others,
    )
    base = args.out.parent
    figs = {name: os.path.relpath(path, base) for name, path in args.figure}
    sim = validate_section("cosim", args.simulator)
    write_report(
        args.out,
        comparisons=comparisons,
        settings={**ev, "seed": args.seed},
        time=time_acc,
        map_seconds=timing["map_seconds"],
        n_map_rasters=timing["n_rasters"],
        figures=figs,
        datasets=ex.dataset_summary(data),
        notes=[f"Co-simulation terrain model: {sim['terrain']} (config cosim.terrain)."],
    )


# --- main ------------------------------------------------------------------------------------

COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    add_terrain,
    add_plot_terrain,
    add_sample,
    add_calibration_design,
    add_shear,
    add_plate,
    add_calibrate,
    add_refine_calibration,
    add_roundtrip,
    add_cosim,
    add_collect,
    add_experiment,
    add_mobility_map,
    add_table,
    add_plot,
    add_report,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gspknn",
        description="GS-PKNN: ground-vehicle mobility maps for large off-road terrains.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="Debug logging.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="STAGE")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    t0 = time.perf_counter()
    try:
        args.func(args)
    except (ValueError, OSError) as exc:  # ConfigError and InputError are ValueErrors
        if os.environ.get("GSPKNN_DEBUG"):
            raise
        print(f"gspknn {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    log.info("gspknn %s finished in %.2f s", args.command, time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
