"""Seconds of wall time per co-simulation (v_max protocol) on the rigid and Bekker-Wong terrains.

Runs the default-fidelity protocol on a small set of terrains (paper-like soils, slopes 0-30 deg)
on one CPU core and prints, per run, v_max, status, simulated time, steps, wall time and
microseconds per step; then the validation figures: flat top speed against the analytic steady
state and the published 105-112 km/h, gradeability against the published 60 %, and Bekker's
closed-form sinkage and compaction resistance errors (issue 4 target: <= 5 s per co-simulation).

    python benchmarks/bench_cosim.py [--terrains rigid bekker] [--slopes 0 10 20 30] [--dt 0.002]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: no BLAS threads

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402

from gspknn.cosim import (  # noqa: E402
    BekkerSoil,
    CosimSettings,
    bekker_normal,
    rigid_gradeability,
    rigid_steady_state,
    simulate_vmax,
    static_sinkage,
)
from gspknn.vehicle import HMMWVParams  # noqa: E402

SOILS = ((6.8, 33.9), (11.2, 31.0), (7.8, 20.0))  # paper Table I means: soils 1, 2, 4


def bisect_gradeability(terrain: str, c: float, phi: float, st: CosimSettings, tol: float) -> float:
    """Largest slope with v_max > 0 in the simulation, by bisection on [0, 45] deg."""
    lo, hi = 0.0, 45.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        rec = simulate_vmax(c, phi, mid, terrain, st)
        if rec.status == "ok" and rec.v_max > 0:
            lo = mid
        else:
            hi = mid
    return lo


def bekker_errors() -> list[tuple[float, float, float]]:
    """(load, sinkage error, Rc error) of the model against Bekker's closed form, dry sand."""
    n, kc, kphi, r, b = 1.1, 0.99e3, 1528.43e3, 0.467, 0.254
    soil = BekkerSoil(n=n, kc=kc, kphi=kphi)
    rows = []
    for w in (2500.0, 4000.0, 5000.0, 6300.0):
        z0 = (3 * w / ((3 - n) * (kc + b * kphi) * math.sqrt(2 * r))) ** (2 / (2 * n + 1))
        rc0 = b * (kc / b + kphi) * z0 ** (n + 1) / (n + 1)
        z = static_sinkage(w, r, b, soil)
        rc = bekker_normal(z, r, b, soil)[1]
        rows.append((w, z / z0 - 1, rc / rc0 - 1))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument(
        "--terrains", nargs="+", default=["rigid", "bekker"], choices=["rigid", "bekker"]
    )
    p.add_argument("--slopes", nargs="+", type=float, default=[0.0, 10.0, 20.0, 30.0])
    p.add_argument("--dt", type=float, default=CosimSettings().dt)
    p.add_argument("--cpu", type=int, default=None, help="pin the process to this CPU core")
    p.add_argument("--no-gradeability", action="store_true", help="skip the bisections")
    args = p.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    st = CosimSettings(dt=args.dt)
    print(f"# {platform.processor() or platform.machine()}, 1 thread, dt = {st.dt} s")
    print(f"{'terrain':<7} {'c kPa':>6} {'phi':>5} {'slope':>5} {'v_max m/s':>9} {'status':<11} "
          f"{'sim s':>6} {'steps':>6} {'wall s':>7} {'us/step':>8}")  # fmt: skip
    walls: dict[str, list[float]] = {t: [] for t in args.terrains}
    for terrain in args.terrains:
        soils = SOILS if terrain == "bekker" else ((0.0, 0.0),)
        for c, phi in soils:
            for slope in args.slopes:
                r = simulate_vmax(c, phi, slope, terrain, st)
                walls[terrain].append(r.wall_time)
                print(f"{terrain:<7} {c:>6.1f} {phi:>5.1f} {slope:>5.1f} {r.v_max:>9.3f} "
                      f"{r.status:<11} {r.sim_time:>6.1f} {r.steps:>6d} {r.wall_time:>7.2f} "
                      f"{1e6 * r.wall_time / r.steps:>8.1f}")  # fmt: skip
    for terrain, w in walls.items():
        print(f"# {terrain}: {len(w)} runs, wall s/co-simulation mean {statistics.mean(w):.2f}, "
              f"max {max(w):.2f}")  # fmt: skip

    p_v = HMMWVParams()
    flat = simulate_vmax(0.0, 0.0, 0.0, "rigid", st)
    ss = rigid_steady_state(0.0, p_v)
    print(f"# flat rigid top speed {3.6 * flat.v_max:.1f} km/h (analytic {3.6 * ss.speed:.1f} km/h,"
          f" error {100 * (flat.v_max / ss.speed - 1):+.2f} %; gear {flat.gear}, engine "
          f"{flat.engine_rpm:.0f} rpm); published 105-112 km/h; Cd {p_v.drag_coefficient}, "
          f"A {p_v.frontal_area} m^2")  # fmt: skip
    g_an = rigid_gradeability()
    pct = 100 * math.tan(math.radians(g_an))
    line = f"# rigid gradeability: analytic {g_an:.2f} deg ({pct:.0f} %)"
    if not args.no_gradeability:
        g_sim = bisect_gradeability("rigid", 0.0, 0.0, st, 0.25)
        line += f", simulated {g_sim:.2f} deg ({100 * math.tan(math.radians(g_sim)):.0f} %)"
        if "bekker" in args.terrains:
            for c, phi in SOILS:
                g_b = bisect_gradeability("bekker", c, phi, st, 0.5)
                line += f"; bekker ({c}, {phi}) {g_b:.1f} deg"
    print(line + "; published 60 % (31 deg)")
    for w, ez, erc in bekker_errors():
        print(f"# Bekker dry sand W = {w:.0f} N: sinkage {100 * ez:+.2f} %, Rc {100 * erc:+.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
