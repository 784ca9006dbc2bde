"""Seconds per co-simulation (v_max protocol) on the rigid and Bekker-Wong terrains, and the
mobility grid.

Runs the default-fidelity protocol on a small set of terrains (paper-like soils, slopes 0-30 deg)
on one CPU core and prints, per run, v_max, status, gear, simulated time, steps, wall and CPU
time and microseconds per step; then the validation figures: flat top speed against the
analytic steady state, the Chrono gearing's cap and the published 105-112 km/h, the steady
speed on grades under the traction schedule and under Chrono's turbine-speed rule,
gradeability against the published 60 %, and Bekker's closed-form sinkage and compaction
resistance errors (issue 4 target: <= 5 s per co-simulation). ``--grid`` adds the Bekker v_max
table (km/h) over c in {4, 8, 12, 16} kPa, phi in {15, 25, 35, 45} deg, slope in {0, 10, 20, 30}.

    python benchmarks/bench_cosim.py [--terrains rigid bekker] [--slopes 0 10 20 30] [--grid]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: no BLAS threads

import argparse  # noqa: E402
import itertools  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402

from gspknn.cosim import (  # noqa: E402
    BekkerSoil,
    CosimSettings,
    RunRecord,
    bekker_normal,
    rigid_gradeability,
    rigid_steady_state,
    simulate_vmax,
    static_sinkage,
)
from gspknn.vehicle import RPM, HMMWVParams  # noqa: E402

SOILS = ((6.8, 33.9), (11.2, 31.0), (7.8, 20.0))  # paper Table I means: soils 1, 2, 4
GRID_C = (4.0, 8.0, 12.0, 16.0)
GRID_PHI = (15.0, 25.0, 35.0, 45.0)
GRID_SLOPE = (0.0, 10.0, 20.0, 30.0)


def timed_run(
    c: float, phi: float, slope: float, terrain: str, st: CosimSettings
) -> tuple[RunRecord, float]:
    """One co-simulation and its CPU seconds (the record's wall time counts other load too)."""
    cpu0 = time.process_time()
    rec = simulate_vmax(c, phi, slope, terrain, st)
    return rec, time.process_time() - cpu0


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


def _grid_run(key: tuple[float, float, float], st: CosimSettings) -> tuple[RunRecord, float]:
    return timed_run(*key, "bekker", st)


def print_grid(st: CosimSettings, jobs: int) -> list[float]:
    """The Bekker v_max table in km/h (0: immobilised, nan: timeout) and the CPU seconds."""
    keys = list(itertools.product(GRID_C, GRID_PHI, GRID_SLOPE))
    with ProcessPoolExecutor(jobs) as pool:
        out = dict(zip(keys, pool.map(_grid_run, keys, [st] * len(keys)), strict=True))
    print("\n# Bekker v_max (km/h) by (c, phi) and slope; [g]: final gear, *: immobilised, "
          "?: timeout")  # fmt: skip
    print(f"| c kPa | phi deg | {' | '.join(f'{s:.0f} deg' for s in GRID_SLOPE)} |")
    print("|---|---|" + "---|" * len(GRID_SLOPE))
    for c, phi in itertools.product(GRID_C, GRID_PHI):
        cells = []
        for s in GRID_SLOPE:
            rec = out[(c, phi, s)][0]
            mark = {"ok": "", "immobilised": "*", "timeout": "?"}.get(rec.status, "!")
            cells.append(f"{3.6 * rec.v_max:.1f}{mark} [{rec.gear}]")
        print(f"| {c:.0f} | {phi:.0f} | {' | '.join(cells)} |")
    status = [r.status for r, _ in out.values()]
    print("# statuses: " + ", ".join(f"{s} {status.count(s)}" for s in sorted(set(status))))
    return [cpu for _, cpu in out.values()]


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
    p.add_argument("--grid", action="store_true", help="print the 4 x 4 x 4 Bekker v_max table")
    p.add_argument("--jobs", type=int, default=1, help="processes for the grid")
    args = p.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    st = CosimSettings(dt=args.dt)
    print(f"# {platform.processor() or platform.machine()}, 1 thread, dt = {st.dt} s")
    head = ("terrain", "c kPa", "phi", "slope", "v km/h", "status", "gear", "sim s", "steps",
            "wall s", "cpu s", "us/step")  # fmt: skip
    print(" ".join(f"{h:<11}" if h == "status" else f"{h:>7}" for h in head))
    walls: dict[str, list[float]] = {t: [] for t in args.terrains}
    cpus: dict[str, list[float]] = {t: [] for t in args.terrains}
    for terrain in args.terrains:
        soils = SOILS if terrain == "bekker" else ((0.0, 0.0),)
        for c, phi in soils:
            for slope in args.slopes:
                r, cpu = timed_run(c, phi, slope, terrain, st)
                walls[terrain].append(r.wall_time)
                cpus[terrain].append(cpu)
                print(f"{terrain:>7} {c:>7.1f} {phi:>7.1f} {slope:>7.1f} {3.6 * r.v_max:>7.2f} "
                      f"{r.status:<11} {r.gear:>7d} {r.sim_time:>7.1f} {r.steps:>7d} "
                      f"{r.wall_time:>7.2f} {cpu:>7.2f} {1e6 * cpu / r.steps:>7.1f}")  # fmt: skip
    for terrain in args.terrains:
        w, c = walls[terrain], cpus[terrain]
        print(f"# {terrain}: {len(w)} runs, s/co-simulation: wall mean {statistics.mean(w):.2f} "
              f"max {max(w):.2f}; cpu mean {statistics.mean(c):.2f} max {max(c):.2f}")  # fmt: skip

    p_v = HMMWVParams()
    pp = p_v.powertrain
    flat = simulate_vmax(0.0, 0.0, 0.0, "rigid", st)
    ss = rigid_steady_state(0.0, p_v)
    cap = pp.torque_map[-1][0] * RPM * pp.gear_ratios[-1] * pp.bevel_ratio * p_v.tire_radius
    print(f"# flat rigid top speed {3.6 * flat.v_max:.1f} km/h (analytic {3.6 * ss.speed:.1f} km/h,"
          f" error {100 * (flat.v_max / ss.speed - 1):+.2f} %; gear {flat.gear}, lock-up "
          f"{ss.locked}, engine {flat.engine_rpm:.0f} rpm); Chrono gearing cap "
          f"{3.6 * cap:.0f} km/h (2700 rpm in 3rd, no slip); published 105-112 km/h; "
          f"Cd {p_v.drag_coefficient}, A {p_v.frontal_area} m^2")  # fmt: skip
    chrono = HMMWVParams.from_dict({"powertrain": {"shift_strategy": "chrono"}})
    for slope in (0.0, 5.0, 10.0, 20.0, 30.0):
        new, old = rigid_steady_state(slope), rigid_steady_state(slope, chrono)
        print(f"# rigid {slope:4.1f} deg: traction schedule {3.6 * new.speed:5.1f} km/h (gear "
              f"{new.gear}{', locked' if new.locked else ''}), Chrono's turbine rule "
              f"{3.6 * old.speed:5.1f} km/h (gear {old.gear})")  # fmt: skip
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
    if args.grid:
        grid_cpu = print_grid(st, args.jobs)
        print(f"# grid: {len(grid_cpu)} runs, cpu s/co-simulation mean "
              f"{statistics.mean(grid_cpu):.2f} max {max(grid_cpu):.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
