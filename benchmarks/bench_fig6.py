"""Wall time of the whole Fig. 6 protocol: 3 nested GS designs (220/440/660) x 5 models x 10
repeats x 3 class counts, PKNN with PSO 40 x 100 plus refinement (the model defaults).

Synthetic data: a smooth v(c, phi, theta) in km/h over the paper's input ranges (Gaussian soils,
uniform slopes up to 30 deg) with 1.5 km/h noise; terrains too weak or steep to climb are
immobilised (v = 0). Issue 5 target: the whole protocol <= 10 minutes on a 2-core CPU.
Class counts cost nothing extra: classes are bins of one regression per fit (150 fits).

    python benchmarks/bench_fig6.py [--repeats 10] [--threads 1] [--models pknn bpnn ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import pandas as pd
import torch

from gspknn.evaluation.experiments import fig6_protocol
from gspknn.models import MODEL_NAMES

SIZES = (220, 440, 660)


def synthetic_designs(sizes: tuple[int, ...], seed: int) -> dict[str, pd.DataFrame]:
    """Nested GS-like designs ``gs_<n>`` (the first n terrains of one sequence)."""
    rng = np.random.default_rng(seed)
    n = max(sizes)
    c = np.clip(rng.normal(10.0, 2.5, n), 3.0, 17.0)
    phi = np.clip(rng.normal(30.0, 6.0, n), 10.0, 50.0)
    theta = rng.uniform(0.0, 30.0, n)
    raw = (
        100.0
        * (1.0 - theta / 35.0)
        * (0.5 + 0.5 * np.tanh((phi - 15.0) / 10.0))
        * (0.7 + 0.3 * np.tanh((c - 6.0) / 4.0))
    )
    v = np.maximum(raw + rng.normal(0.0, 1.5, n) - 8.0, 0.0)
    full = pd.DataFrame(
        {
            "terrain_id": [f"t{i:05d}" for i in range(n)],
            "method": "gaussian",
            "rank": np.arange(n),
            "c_kpa": c,
            "phi_deg": phi,
            "slope_deg": theta,
            "soil_id": pd.array([pd.NA] * n, dtype="Int64"),
            "raster_id": pd.array([pd.NA] * n, dtype="Int64"),
            "v_kmh": v,
            "status": np.where(v == 0.0, "immobilised", "ok"),
        }
    )
    return {f"gs_{k}": full.iloc[:k].assign(design=f"gs_{k}") for k in sizes}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument("--models", nargs="+", default=list(MODEL_NAMES), choices=MODEL_NAMES)
    p.add_argument("--sizes", nargs="+", type=int, default=list(SIZES))
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    datasets = synthetic_designs(tuple(args.sizes), args.seed)
    models = {m: {} for m in args.models}
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs visible, "
        f"torch threads {args.threads}, repeats {args.repeats}, sizes {args.sizes}"
    )
    t0 = time.perf_counter()
    exp = fig6_protocol(
        datasets,
        models,
        class_counts=(2, 5, 7),
        speed_range=(0.0, 110.0),
        repeats=args.repeats,
        seed=args.seed,
    )
    total = time.perf_counter() - t0
    fits = exp.runs.drop_duplicates(["design", "model", "repeat"])
    per = fits.pivot_table(index="model", columns="size", values="fit_seconds", aggfunc="mean")
    per = per.reindex(args.models)
    per["all (s/fit)"] = fits.groupby("model")["fit_seconds"].mean()
    per["sum (s)"] = fits.groupby("model")["fit_seconds"].sum()
    print("\nseconds per fit (mean over repeats), by design size:")
    print(per.round(3).to_string())
    acc = exp.table.pivot_table(
        index="model", columns=["n_classes", "size"], values="accuracy_mean"
    ).reindex(args.models)
    print("\nmean test accuracy (sanity check):")
    print((100 * acc).round(1).to_string())
    print(f"\nfits: {len(fits)}; sum of fit times {fits['fit_seconds'].sum():.1f} s")
    print(f"total wall time of the protocol: {total:.1f} s (target <= 600 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
