"""The calibration campaign of section III-B through the ``gspknn`` CLI, outside Snakemake, on a
pool of worker processes: seconds per shear set (three pressures), campaign wall time, the
SVM's normalised test MAE and the round-trip table.

It runs exactly the commands of the rules ``calibration_design``, ``shear_test``,
``calibrate_svm`` and ``roundtrip`` (same ``--params`` JSON, built from the config file), so
its outputs are those of ``snakemake calibration`` on a machine with many cores but no
Snakemake (the GPU machines). Before the pool starts, the Warp kernels are compiled once for
the device, so that the workers only load them from the kernel cache.

    python benchmarks/bench_calibration.py --config config/config.yaml --out /tmp/cal \\
        --workers 14 --device cpu
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gspknn.cli"]


def calibration_params(config: Path, overrides: list[Path]) -> tuple[dict, int, Path]:
    """The calibration section, the seed and the soil table, with later files on top."""
    cfg: dict = {}
    for path in [config, *overrides]:
        layer = yaml.safe_load(path.read_text()) or {}
        for key, value in layer.items():
            if isinstance(value, dict) and isinstance(cfg.get(key), dict):
                cfg[key] = {**cfg[key], **value}
            else:
                cfg[key] = value
    return cfg["calibration"], int(cfg["seed"]), ROOT / cfg["terrain"]["soil_table"]


def run(cmd: list[str], log: Path) -> float:
    t0 = time.perf_counter()
    with log.open("w") as fh:
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT).returncode
    if rc != 0:
        raise SystemExit(f"{' '.join(cmd[:4])} ... failed (exit {rc}); see {log}")
    return time.perf_counter() - t0


def warm_kernels(device: str) -> float:
    """Compile (or load) every Warp module of the DEM engine for ``device`` once."""
    code = (
        "import warp as wp; wp.config.quiet = True; wp.init()\n"
        "import gspknn.dem.contact, gspknn.dem.packing, gspknn.dem.shear, gspknn.dem.solver\n"
        f"wp.force_load(device={device!r})\n"
    )
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", type=Path, default=ROOT / "config" / "config.yaml")
    p.add_argument("--configfile", type=Path, action="append", default=[], help="overrides")
    p.add_argument("--out", type=Path, required=True, help="results directory to write")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--device", default="cpu", help="Warp device of every shear job")
    args = p.parse_args(argv)

    params, seed, soil_table = calibration_params(args.config, args.configfile)
    params = {**params, "device": args.device}
    pj = json.dumps(params)
    out = args.out
    for sub in ("shear", "curves", "logs"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores;"
        f" workers {args.workers}; device {args.device}; n_sets {params['n_sets']}",
        flush=True,
    )
    print(f"kernels ready in {warm_kernels(args.device):.1f} s", flush=True)

    t_campaign = time.perf_counter()
    design = out / "micro_sets.parquet"
    run(
        [*CLI, "calibration-design", "--params", pj, "--seed", str(seed), "--out", str(design)],
        out / "logs" / "design.log",
    )

    def shear(i: int) -> float:
        return run(
            [
                *CLI,
                "shear",
                "--design",
                str(design),
                "--set",
                str(i),
                "--params",
                pj,
                "--seed",
                str(seed),
                "--out",
                str(out / "shear" / f"set_{i}.parquet"),
                "--curves",
                str(out / "curves" / f"set_{i}.parquet"),
            ],
            out / "logs" / f"shear_{i}.log",
        )

    with ThreadPoolExecutor(args.workers) as pool:
        secs = list(pool.map(shear, range(params["n_sets"])))
    t_shear = time.perf_counter() - t_campaign
    print(
        f"shear sets: {len(secs)} in {t_shear:.1f} s wall; per set mean"
        f" {statistics.mean(secs):.1f} s, median {statistics.median(secs):.1f} s,"
        f" max {max(secs):.1f} s",
        flush=True,
    )

    records = [str(out / "shear" / f"set_{i}.parquet") for i in range(params["n_sets"])]
    t_fit = run(
        [
            *CLI,
            "calibrate",
            "--records",
            *records,
            "--params",
            pj,
            "--seed",
            str(seed),
            "--out-table",
            str(out / "table.parquet"),
            "--out-model",
            str(out / "svm.joblib"),
            "--out-metrics",
            str(out / "metrics.json"),
            "--out-figure",
            str(out / "fig3.png"),
        ],
        out / "logs" / "calibrate.log",
    )
    print(f"SVM fit {t_fit:.1f} s: {(out / 'metrics.json').read_text()}", flush=True)
    t_rt = run(
        [
            *CLI,
            "roundtrip",
            "--model",
            str(out / "svm.joblib"),
            "--soil-table",
            str(soil_table),
            "--params",
            pj,
            "--seed",
            str(seed),
            "--jobs",
            str(min(5, args.workers)),
            "--out",
            str(out / "roundtrip.csv"),
        ],
        out / "logs" / "roundtrip.log",
    )
    print(f"round trip {t_rt:.1f} s:\n{(out / 'roundtrip.csv').read_text()}", flush=True)
    print(f"campaign: {time.perf_counter() - t_campaign:.1f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
