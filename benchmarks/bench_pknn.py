"""Seconds per fit of PKNN (PSO 40 x 100 + refinement), BPNN and the baselines on 660 samples.

Synthetic data: a smooth non-linear v(c, phi, theta) over the paper's input ranges with 3 %
noise, the size of the paper's largest design (issue 5 target: PKNN <= 30 s on a 2-core CPU).

    python benchmarks/bench_pknn.py [--n-samples 660] [--repeats 1] [--threads 2]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch
from sklearn.metrics import r2_score

from gspknn.models.baselines import MODEL_NAMES, make_model


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    c, phi, th = rng.uniform(4, 16, n), rng.uniform(15, 45, n), rng.uniform(0, 30, n)
    v = (
        12
        + 4 * np.tanh((c - 10) / 4)
        + 6 * np.sin(2 * np.deg2rad(phi))
        - 0.015 * th**2 * (1.2 - np.sin(np.deg2rad(phi)))
    )
    return np.column_stack([c, phi, th]), v * (1 + 0.03 * rng.standard_normal(n))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument("--n-samples", type=int, default=660)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (2 oversubscribe a busy 2-core CPU)",
    )
    p.add_argument("--models", nargs="+", default=list(MODEL_NAMES), choices=MODEL_NAMES)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    X, y = synthetic(args.n_samples, 0)
    Xt, yt = synthetic(2000, 1)
    print(
        f"# {platform.processor() or platform.machine()}, torch threads {args.threads}, "
        f"n = {args.n_samples}"
    )
    print(f"{'model':<14} {'s/fit':>8} {'s/predict(2000)':>16} {'R2 test':>8}")
    for name in args.models:
        times, model = [], None
        for r in range(args.repeats):
            model = make_model(name, random_state=r)
            t0 = time.perf_counter()
            model.fit(X, y)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pred = model.predict(Xt)
        t_pred = time.perf_counter() - t0
        print(f"{name:<14} {np.mean(times):8.2f} {t_pred:16.4f} {r2_score(yt, pred):8.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
