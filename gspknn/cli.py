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
    from gspknn.config import content_hash
    from gspknn.io import InputError, read_parquet, write_parquet, write_text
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
    dataset_id = content_hash(rasters.round(10).to_dict(orient="list"))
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


# --- cosim ----------------------------------------------------------------------------------


def add_cosim(sub: argparse._SubParsersAction) -> None:
    p = _parser("cosim", sub, "Simulate the HMMWV on one terrain to its maximum attainable speed.")
    p.add_argument("--c", type=float, required=True, help="Cohesion c (kPa).")
    p.add_argument("--phi", type=float, required=True, help="Friction angle phi (deg).")
    p.add_argument("--slope", type=float, required=True, help="Slope theta (deg), uphill.")
    p.add_argument(
        "--params", type=_json_arg, default={}, help="The cosim config (JSON); defaults if empty."
    )
    p.add_argument(
        "--terrain",
        choices=("rigid", "bekker", "dem"),
        default=None,
        help="Override the params' wheel-terrain model.",
    )
    p.add_argument(
        "--terrain-id",
        default=None,
        help="Expected content id; the run refuses parameters that hash to another id.",
    )
    p.add_argument("--out", type=Path, default=None, help="Parquet record to write.")
    p.add_argument("--trajectory", type=Path, default=None, help="Trajectory Parquet to write.")
    p.add_argument("--plot", type=Path, default=None, help="Trajectory plot (PNG) to write.")
    p.set_defaults(func=run_cosim)


def run_cosim(args: argparse.Namespace) -> None:
    import pandas as pd

    from gspknn.cosim.stage import cosimulate, plot_trajectory
    from gspknn.io import save_figure, write_parquet
    from gspknn.sampling import terrain_id

    params = dict(args.params)
    if args.terrain:
        params["terrain"] = args.terrain
    params = validate_section("cosim", params)
    tid = terrain_id(args.c, args.phi, args.slope, params)
    if args.terrain_id and args.terrain_id != tid:
        raise ConfigError(
            f"--terrain-id {args.terrain_id}: the given terrain and cosim settings hash to {tid}"
        )
    want_traj = args.trajectory is not None or args.plot is not None
    record, trajectory = cosimulate(args.c, args.phi, args.slope, params, trajectory=want_traj)
    row = {"terrain_id": tid, **record}
    if args.out:
        write_parquet(pd.DataFrame([row]), args.out)
    if args.trajectory is not None and trajectory is not None:
        write_parquet(trajectory, args.trajectory)
    if args.plot is not None and trajectory is not None:
        save_figure(plot_trajectory(trajectory, row), args.plot, dpi=110)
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


# --- main ------------------------------------------------------------------------------------

COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    add_terrain,
    add_plot_terrain,
    add_sample,
    add_cosim,
    add_collect,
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
