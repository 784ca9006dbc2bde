"""Seconds per direct-shear campaign (settle, then consolidate and shear at 25/50/100 kPa) on
one Warp device, with the fitted (c, phi), for the default and quick presets and for larger
boxes (``--scale k`` multiplies the box's length and width by k, the grain count by k^2).

    python benchmarks/bench_shear.py --device cuda:0 --preset default --scale 1 2 4
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import warp as wp  # noqa: E402

from gspknn.dem import MicroParams  # noqa: E402
from gspknn.dem.shear import ShearSettings, shear_campaign  # noqa: E402
from gspknn.dem.solver import resolve_device  # noqa: E402

MICRO = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=2.0e4)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--preset", default="default", choices=["default", "quick"])
    p.add_argument("--scale", type=float, nargs="+", default=[1.0])
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    device = resolve_device(args.device)
    base = ShearSettings.quick() if args.preset == "quick" else ShearSettings()
    print(f"device {device} ({wp.get_device(device).name}); preset {args.preset}; micro {MICRO}")
    print("scale  n_particles  c_kpa   phi_deg  r2      wall_s  per_pressure_s")
    for k in args.scale:
        s = dataclasses.replace(
            base,
            length=base.length * k,
            width=base.width * k,
            n_particles=round(base.n_particles * k * k),
        )
        t0 = time.perf_counter()
        res = shear_campaign(MICRO, s, seed=args.seed, device=device)
        wall = time.perf_counter() - t0
        per = [r.wall_time_s for r in res.results]
        print(
            f"{k:5.2f}  {res.results[0].n_particles:11d}  {res.c_kpa:6.2f}  {res.phi_deg:7.2f}"
            f"  {res.r2:.4f}  {wall:6.1f}  {' '.join(f'{t:.1f}' for t in per)}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
